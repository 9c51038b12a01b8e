"""``khepera-s2r train-perceptrons``: training the condition detectors (``control.perceptron``) on
frames the simulator makes: sampled poses, ground-truth labels, the delta rule, fitted thresholds
and the report of how well each detector sees; ``run`` trains and saves them, ``text`` reports.

Ground-truth labels (robot frame, bearing 0 = forward, CCW positive; sectors of 90 degrees):
front |b| <= 45, left 45 < b <= 135, right -135 <= b < -45, back |b| > 135.
- IOx: some solid lies within OBSTACLE_RANGE_M of the robot's body in that sector.
- ITx: the nearest lit lamp lies within TARGET_RANGE_M of the robot's centre, bearing in that sector.

After the delta rule each threshold is set to the output that minimises MISS_COST x miss rate +
false-firing rate on the training frames: a lamp within range is a rare positive, and the delta
rule's least-squares fit with threshold 0 misses most lamps farther than 20 cm.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.perceptron import SECTORS, Detectors, inputs
from ..control.program import CONDITIONS, Program
from ..errors import InputError
from ..evolve.assess import assessment
from ..files import claim
from ..robot import profile
from ..sim.arena import load_arena
from ..sim.sensors import cast_rays
from ..sim.world import World
from ..tasks import LampTask

# train-perceptrons --choose-by: the lives the choice is made on, those `assess --seed 1` lives (a
# program judged with `assess`'s default seed 0 afterwards meets other lives)
CHOICE_TRIALS, CHOICE_SEED = 20, 1
OBSTACLE_RANGE_M = 0.03
TARGET_RANGE_M = 0.4
LEARNING_RATE = 0.1
MISS_COST = 0.5
DISTANCE_BINS_M = (0.0, 0.1, 0.2, 0.3, 0.4)   # recall of ITx by distance to the lamp

# The C library's cosine and sine for the sampled poses and the label rays, so that a file comes
# back bit for bit with any numpy: numpy 1.24's own SIMD ones differ from it in the last bit for
# about two angles in three (numpy 2 calls the C library), and a pose a bit apart can move a reading
# by one count.
_cos = np.vectorize(math.cos, otypes=[float])
_sin = np.vectorize(math.sin, otypes=[float])


def sector_of(bearing_rad: np.ndarray) -> np.ndarray:
    """Index into SECTORS for bearings relative to the heading."""
    b = np.degrees(np.arctan2(np.sin(bearing_rad), np.cos(bearing_rad)))
    return np.select([(b > 45) & (b <= 135), (b >= -135) & (b < -45), np.abs(b) <= 45], [0, 1, 2], 3)


def labels(world, fan_deg: float = 5.0) -> np.ndarray:
    """Ground-truth targets (N, 8) in {-1, +1} for the robots of a reset world."""
    pr = world.pr
    n = world.n
    out = -np.ones((n, 8))
    ang = np.radians(np.arange(-180, 180, fan_deg))
    reach = pr.radius_m + OBSTACLE_RANGE_M
    z = pr.prox_height_m
    a = world.th[:, None] + ang
    frm = np.stack(np.broadcast_arrays(world.x[:, None], world.y[:, None], z, a)[:3], -1).reshape(-1, 3)
    to = np.stack(np.broadcast_arrays(world.x[:, None] + reach * _cos(a),
                                      world.y[:, None] + reach * _sin(a), z), -1).reshape(-1, 3)
    hit = (cast_rays(world.client, frm, to) < 1.0).reshape(n, len(ang))
    sec = sector_of(ang)
    for s in range(4):
        out[:, s] = np.where(hit[:, sec == s].any(axis=1), 1, -1)
    lamps = LampTask.for_arena(world.arena).lamps
    if len(lamps):
        d = np.hypot(lamps[:, 0] - world.x[:, None], lamps[:, 1] - world.y[:, None])
        k = d.argmin(axis=1)
        near = d[np.arange(n), k] <= TARGET_RANGE_M
        lx, ly = lamps[k, 0], lamps[k, 1]
        s = sector_of(np.arctan2(ly - world.y, lx - world.x) - world.th)
        out[np.arange(n)[near], 4 + s[near]] = 1
    return out


FRAME_KINDS = ("uniform", "near-solid", "near-lamp", "lamps-off")


def sample_poses(arena, n: int, kind: str, rng: np.random.Generator) -> np.ndarray:
    """Poses uniform over the arena, near a wall or obstacle, or near a lamp."""
    r = profile().radius_m
    geo = arena.geometry()
    lamps = list(arena.lamps)
    poses = []
    while len(poses) < n:
        if kind == "near-lamp" and lamps:
            lp = lamps[rng.integers(len(lamps))]
            d, a = rng.uniform(0.03, TARGET_RANGE_M * 1.2), rng.uniform(-np.pi, np.pi)
            x, y = lp.x_m + d * math.cos(a), lp.y_m + d * math.sin(a)
        else:
            x, y = rng.uniform(r, arena.width_m - r), rng.uniform(r, arena.height_m - r)
        clearance = geo.signed_distance(np.array([x]), np.array([y]))[0].min()
        if clearance < r or (kind == "near-solid" and clearance > r + OBSTACLE_RANGE_M * 1.5):
            continue
        poses.append((x, y, rng.uniform(-180, 180)))
    return np.array(poses)


def sample_frames(arena, samples: int, seed: np.random.SeedSequence):
    """Labelled inputs (samples, 16), targets (samples, 8) and the distance to the nearest lit
    lamp (samples,), inf with none: a quarter of the frames of each kind in FRAME_KINDS, so that every
    detector sees positives and frames with no lamp lit at all."""
    pose_seed, noise_seed = seed.spawn(2)
    rng = np.random.default_rng(pose_seed)
    noise = iter(noise_seed.spawn(samples))
    x, t, dist = [], [], []
    for i, kind in enumerate(FRAME_KINDS):
        k = samples * (i + 1) // len(FRAME_KINDS) - samples * i // len(FRAME_KINDS)
        if k == 0:
            continue
        room = arena.with_lamps(False) if kind == "lamps-off" else arena
        world = World(room, k)
        world.reset(sample_poses(arena, k, kind, rng), [next(noise) for _ in range(k)])
        prox, light = world.read()
        x.append(inputs(prox, light))
        t.append(labels(world))
        lamps = LampTask.for_arena(room)
        dist.append(lamps.distances(world.x, world.y).min(axis=1) if len(lamps.lamps)
                    else np.full(k, np.inf))
        world.close()
    x, t, dist = np.concatenate(x), np.concatenate(t), np.concatenate(dist)
    perm = rng.permutation(samples)   # interleave kinds before the held-out split
    return x[perm], t[perm], dist[perm]


def fit_thresholds(outputs: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Per detector, the midpoint between two sorted outputs that minimises
    MISS_COST x miss rate + false-firing rate (the lowest such on ties)."""
    th = np.zeros(outputs.shape[1])
    for k in range(outputs.shape[1]):
        o, pos = outputs[:, k], targets[:, k] > 0
        order = np.argsort(o, kind="stable")
        o, pos = o[order], pos[order]
        n_pos, n_neg = max(pos.sum(), 1), max((~pos).sum(), 1)
        # threshold just above o[j]: frames 0..j are decided negative
        missed = np.cumsum(pos) / n_pos
        false = ((~pos).sum() - np.cumsum(~pos)) / n_neg
        cost = MISS_COST * missed + false
        cost[:-1][o[1:] == o[:-1]] = np.inf      # cannot split equal outputs
        j = int(np.argmin(cost))
        below = (~pos).sum() / n_neg             # threshold below every output: nothing missed
        th[k] = o[0] - 1e-6 if below <= cost[j] else (o[j] + o[min(j + 1, len(o) - 1)]) / 2
    return th


def detection_report(det: "Detectors", x: np.ndarray, t: np.ndarray, dist: np.ndarray) -> dict:
    """Per detector accuracy, precision and recall, and the ITx recall by distance to the lamp
    (positives only, bins DISTANCE_BINS_M), on labelled frames."""
    dec = det.outputs(x) > det.thresholds
    pos = t > 0

    def ratio(a, b):
        return round(float(a) / b, 4) if b else None

    rep = {"frames": int(len(x)), "accuracy": {}, "precision": {}, "recall": {},
           "recall_by_distance_m": {}}
    edges = DISTANCE_BINS_M
    for k, name in enumerate(CONDITIONS):
        tp = int((dec[:, k] & pos[:, k]).sum())
        rep["accuracy"][name] = ratio((dec[:, k] == pos[:, k]).sum(), len(x))
        rep["precision"][name] = ratio(tp, dec[:, k].sum())
        rep["recall"][name] = ratio(tp, pos[:, k].sum())
        if name.startswith("IT"):
            rep["recall_by_distance_m"][name] = {
                f"{lo:.1f}-{hi:.1f}": ratio((dec[:, k] & pos[:, k] & (dist >= lo) & (dist < hi)).sum(),
                                            (pos[:, k] & (dist >= lo) & (dist < hi)).sum())
                for lo, hi in zip(edges[:-1], edges[1:])}
    return rep


def delta_rule(x: np.ndarray, t: np.ndarray, epochs: int, order: np.random.Generator,
               rate: float = LEARNING_RATE, start: np.ndarray | None = None) -> np.ndarray:
    """Widrow-Hoff: per frame, in a new random order every epoch, w += rate (t - w.x) x, from
    the weights ``start`` (else zeros)."""
    w = np.zeros((t.shape[1], x.shape[1])) if start is None else start.astype(float).copy()
    for _ in range(epochs):
        for i in order.permutation(len(x)):
            w += rate * (t[i] - w @ x[i])[:, None] * x[i]
    return w


def train(arena, samples: int, seed: int, epochs: int = 100, held_out: float = 0.2,
          start: Detectors | None = None, start_from: str = "") -> tuple[Detectors, dict]:
    """Sample labelled frames, train by the delta rule w += 0.1 (t - o) x, targets +-1, from
    zero weights or those of ``start`` (retraining in a new room the perceptrons a champion was
    evolved with), fit the thresholds (``fit_thresholds``); returns the detectors and their
    held-out report (``detection_report``). The file holds nothing that differs between two runs
    with the same arguments, except its ``provenance`` (when it was made)."""
    if samples < 10 or epochs < 1 or not 0 < held_out < 1:
        raise InputError("train-perceptrons", "needs at least 10 samples and 1 epoch")
    frames_seed, order_seed, ambient_seed = np.random.SeedSequence(seed).spawn(3)
    x, t, dist = sample_frames(arena, samples, frames_seed)
    n_train = int(round(samples * (1 - held_out)))
    w = delta_rule(x[:n_train], t[:n_train], epochs, np.random.default_rng(order_seed),
                   start=None if start is None else start.weights)
    if not np.isfinite(w).all() or math.isclose(float(np.abs(w).max()), 0.0):
        raise InputError("train-perceptrons", "the delta rule diverged or learnt nothing")
    thresholds = fit_thresholds(Detectors(w, np.zeros(8)).outputs(x[:n_train]), t[:n_train])
    report = detection_report(Detectors(w, thresholds), x[n_train:], t[n_train:], dist[n_train:])
    accuracy = report["accuracy"]
    positives = {name: int(v) for name, v in zip(CONDITIONS, (t > 0).sum(axis=0))}
    meta = {
        "training": {"arena": arena.name, "samples": samples, "seed": seed, "epochs": epochs,
                     "learning_rate": LEARNING_RATE, "held_out_fraction": held_out,
                     "thresholds": f"fitted: min {MISS_COST} x miss rate + false-firing rate",
                     "held_out_accuracy": accuracy, "held_out": report, "positives": positives,
                     "frame_kinds": list(FRAME_KINDS),
                     "labels": {"sectors_deg": {"front": "|b|<=45", "left": "45<b<=135",
                                                "right": "-135<=b<-45", "back": "|b|>135"},
                                "obstacle_range_m": OBSTACLE_RANGE_M,
                                "target_range_m": TARGET_RANGE_M}},
        # the delta rule's 100 sequential epochs amplify a numpy's last-bit differences in its dot
        # products: the same file comes back bit for bit from the same numpy
        "provenance": {"created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                       "numpy": np.__version__},
    }
    if start is not None:   # absent otherwise, so that the committed files read as they were
        meta["training"]["start"] = start_from or "given"
    det = Detectors(w, thresholds, meta)
    meta["reference"] = ambient_reference(det, arena, ambient_seed)
    meta["calibration"] = None
    return det, report


def ambient_reference(det: Detectors, arena, seed: np.random.SeedSequence, n: int = 400) -> dict:
    """Statistics of the training room with its lamps off, away from walls: what a calibration
    compares a new room's ambient recordings with."""
    dark = arena.with_lamps(False)
    rng = np.random.default_rng(seed)
    geo = arena.geometry()
    poses = []
    while len(poses) < n:
        x, y = rng.uniform(0, arena.width_m), rng.uniform(0, arena.height_m)
        if geo.signed_distance(np.array([x]), np.array([y]))[0].min() > 0.1:
            poses.append((x, y, rng.uniform(-180, 180)))
    world = World(dark, n)
    world.reset(np.array(poses), seed.spawn(n))
    prox, light = world.read()
    world.close()
    o, dec = det.decide(prox, light)
    return {"arena": arena.name, "lamps": "off", "frames": n,
            "light_mean": light.mean(axis=0).round(3).tolist(),
            "output_mean": o.mean(axis=0).round(6).tolist(),
            "output_p99": np.quantile(o, 0.99, axis=0).round(6).tolist(),
            "firing_rate": dec.mean(axis=0).round(4).tolist()}


def report_text(report: dict) -> str:
    """The held-out report as a table: accuracy, precision, recall, ITx recall by distance."""
    bins = next(iter(report["recall_by_distance_m"].values()), {})

    def pct(v):
        return "   -" if v is None else f"{100 * v:4.0f}"

    lines = [f"held-out frames: {report['frames']}   (%; recall by distance to the lamp in m)",
             "detector  accuracy  precision  recall   " + "  ".join(f"{b:>7}" for b in bins)]
    for name in CONDITIONS:
        by = report["recall_by_distance_m"].get(name, {})
        lines.append(f"{name:<8}  {pct(report['accuracy'][name]):>8}  {pct(report['precision'][name]):>9}  "
                     f"{pct(report['recall'][name]):>6}   " + "  ".join(f"{pct(by[b]):>7}" for b in by))
    return "\n".join(lines)


@dataclass(frozen=True)
class Trained:
    arena: str
    samples: int
    seed: int                    # the one kept
    report: dict
    out: str
    choice: dict | None = None   # seed -> the chosen-by program's mean hits


def choose(program, det: Detectors, arena) -> float:
    """The program's mean hits with these detectors over the choice's lives in the arena."""
    rows = assessment([program], ["chosen by"], det, arena, 2000, CHOICE_SEED, CHOICE_TRIALS, 0)
    return rows["rows"][0]["mean_hits"]


def run(arena_name: str = "paper", samples: int = 2000, seed: int = 0, epochs: int = 100,
        out=None, overwrite: bool = False, start=None, seeds: int = 1,
        choose_by=None) -> Trained:
    """Train in the arena (a built-in name or an arena file, e.g. one ``fit-room`` wrote), from
    the weights of ``start`` (a perceptron file or a champion.json) if given. With ``seeds`` K
    and ``choose_by`` (a program or champion.json), train with seeds seed..seed+K-1 and keep
    the detectors under which that program finds the most lamps in the arena (``choose``; the
    first on ties): a champion leans on its detectors' quirks, so retrained ones can fail it."""
    if seeds < 1 or (seeds > 1) != (choose_by is not None):
        raise InputError("--seeds", "takes a number of seeds above 1 together with --choose-by")
    stem = Path(arena_name).stem
    path = claim(out or f"calibration/trained-{stem}-seed{seed}.json", overwrite)
    arena = load_arena(arena_name)
    program = Program.load(choose_by) if choose_by is not None else None
    first = None if start is None else Detectors.carried(start)
    tried = []
    for s in range(seed, seed + seeds):
        det, report = train(arena, samples, s, epochs, start=first, start_from=str(start or ""))
        tried.append((choose(program, det, arena) if program else 0.0, s, det, report))
    hits, chosen, det, report = max(tried, key=lambda t: (t[0], -t[1]))
    if program:
        det.meta["training"]["chosen"] = {
            "by": str(choose_by), "lives": CHOICE_TRIALS, "assess_seed": CHOICE_SEED,
            "mean_hits": {str(s): h for h, s, _, _ in tried}, "seed": chosen}
    det.meta["training"]["arena_source"] = str(arena_name)
    det.save(path)
    return Trained(arena.name, samples, chosen, report, str(path),
                   {s: h for h, s, _, _ in tried} if program else None)


def text(t: Trained) -> str:
    lines = [f"trained 8 detectors on {t.samples} frames in arena {t.arena} (seed {t.seed})"]
    if t.choice:
        lines.append(f"chosen of {len(t.choice)} seeds by the program's mean hits over "
                     f"{CHOICE_TRIALS} lives: " + ", ".join(f"seed {s} {h:.2f}"
                                                            for s, h in t.choice.items()))
    return "\n".join(lines + [report_text(t.report), f"wrote {t.out}"])
