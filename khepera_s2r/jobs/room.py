"""``khepera-s2r fit-room``: identify a room's light from ``record`` logs, in the simulator's
own terms (``sim.light``): a uniform ambient, windows (a heading and an intensity, no fall-off) and
point lights (a position, a height and an intensity, inverse-square), each seen through the sensors'
cone; then write the arena file of that room (``arena_toml``: the base arena's walls and lamps with
the fitted ``[room]``), so that the simulator, ``train-perceptrons`` and ``evolve`` can live in it.

The data are the ambient frames of recordings made with ``record --pose X,Y,DEG`` (where the robot
was put) and ``--motion spin``: each frame's odometry places the eight sensors in the arena, and
the prediction of a frame is the simulator's noise-free value of each sensor there
(``light.unshaded_values``). The fit is least squares in counts (Levenberg-Marquardt), the model
grown one source at a time (forward selection): from the ambient alone, each round fits a window
(from eight headings) and a point light (from a grid of places and heights), takes the window
unless the point light is clearly better, keeps it if it lowers the RMS error on the held-out
frames by ``1 - GAIN``, and stops after ``MAX_SOURCES``.

Held out: every third block of ``BLOCK`` frames of each recording is not fitted on; the report's
errors (median and 95th percentile per sensor, in counts) are on those, beside what the sensor's
own noise (``light.noise`` of the profile, multiplicative) would give a perfect model on the same
frames. A room the model does not explain (errors well beyond the noise) is said in one line.

What the sensors cannot see: they face sideways in the floor plane, so a window's elevation and
intensity act only as intensity x cos(elevation), which the file writes at elevation 0. From one
place a point light cannot be told from a window at its bearing: record at three or more places.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import InputError
from ..files import save_figures, write_atomic
from ..logbook.reader import read_log
from ..robot import profile
from ..sim.arena import Arena, Light, arena_toml, load_arena
from ..sim.light import light_model, unshaded_values

BLOCK = 10             # frames per block; every third block is held out
MAX_SOURCES = 3        # windows and point lights together
GAIN = 0.98            # a source is kept if it brings the held-out RMS error below this share
WINDOW_STARTS = 8      # headings a window's fit starts from
POINT_STARTS = (-0.3, 0.2, 0.5, 0.8, 1.3)   # x and y a point light's fit starts from (arena sizes)
POINT_HEIGHTS = (0.3, 2.0)                  # and its heights: a desk lamp, a ceiling light (m)
# Explained: every sensor's held-out median and 95th-percentile errors within these of its noise's
EXPLAINED_FACTOR, EXPLAINED_COUNTS = 1.5, 3.0


@dataclass(frozen=True)
class Spin:
    """The ambient frames of one recording: light (N, 8) and the robot's pose per frame."""

    path: str
    light: np.ndarray        # (N, 8) counts
    pose: np.ndarray         # (N, 3) x_m, y_m, heading_rad (the turn unwrapped)


def read_spin(path: str | Path) -> Spin:
    """A recording's ambient frames and poses; one line if it has no pose in the arena."""
    log = read_log(path)
    if log.kind != "record":
        raise InputError(path, f"a {log.kind or 'unknown'} log, not a record log "
                               "(make one with 'khepera-s2r record')")
    if "pose" not in log.metadata:
        raise InputError(path, "recorded without --pose: fit-room needs where the robot stood "
                               "(record again with --pose X,Y,DEG)")
    amb = [f for f in log.frames if f["label"] == "ambient" and f.get("odometry") is not None]
    if len(amb) < 3 * BLOCK:
        raise InputError(path, f"{len(amb)} ambient frames with a pose; fit-room needs at least "
                               f"{3 * BLOCK} (record the lamps off for longer)")
    top = profile().light_max
    light = np.array([f["light"] for f in amb], float)
    if not ((light >= 0) & (light <= top)).all():
        raise InputError(path, f"light values outside 0..{top}")
    pose = np.array([[f["odometry"]["x_m"], f["odometry"]["y_m"],
                      np.radians(f["odometry"]["heading_deg"])] for f in amb])
    if not np.isfinite(pose).all():
        raise InputError(path, "a frame's odometry is not finite")
    pose[:, 2] = np.unwrap(pose[:, 2])   # the turn so far, for its scale (``fit``)
    return Spin(str(path), light, pose)


# ---- the model ----------------------------------------------------------------------------------

class Model:
    """A room's light as a parameter vector: log ambient, then per window (heading, log
    intensity), per point light (x, y, log height, log intensity); ``kinds`` says which."""

    def __init__(self, kinds: tuple[str, ...]):
        self.kinds = kinds

    def room(self, p: np.ndarray) -> tuple[float, tuple[Light, ...]]:
        lights, i = [], 1
        e = np.exp(np.clip(p, -30, 10))   # the logs' values, kept finite
        for kind in self.kinds:
            if kind == "window":
                h = float(np.degrees(np.arctan2(np.sin(p[i]), np.cos(p[i]))))
                lights.append(Light("window", float(e[i + 1]), heading_deg=h))
                i += 2
            else:
                lights.append(Light("point", float(e[i + 3]), x_m=float(np.clip(p[i], -50, 50)),
                                    y_m=float(np.clip(p[i + 1], -50, 50)), z_m=float(e[i + 2])))
                i += 4
        return float(e[0]), tuple(lights)

    def values(self, p: np.ndarray, sensors: tuple) -> np.ndarray:
        ambient, lights = self.room(p)
        return unshaded_values(light_model(profile(), [], lights, ambient), *sensors)


def sensors_at(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sensors' positions and headings (N, 8) of robots at poses (N, 3)."""
    pr = profile()
    x, y, th = pose[:, :1], pose[:, 1:2], pose[:, 2:]
    ox, oy = pr.sensor_xy_m[:, 0], pr.sensor_xy_m[:, 1]
    c, s = np.cos(th), np.sin(th)
    return x + c * ox - s * oy, y + s * ox + c * oy, th + pr.sensor_heading_rad


def _lm(fun, p: np.ndarray, iterations: int) -> tuple[np.ndarray, float]:
    """Levenberg-Marquardt on residuals ``fun(p)``, forward-difference Jacobian."""
    r = fun(p)
    cost, lam = float(r @ r), 1e-3
    for _ in range(iterations):
        jac = np.empty((len(r), len(p)))
        for j in range(len(p)):
            q = p.copy()
            q[j] += 1e-6
            jac[:, j] = (fun(q) - r) / 1e-6
        a, g = jac.T @ jac, jac.T @ r
        while lam < 1e10:
            step = np.linalg.solve(a + lam * (np.diag(np.diag(a)) + 1e-9 * np.eye(len(p))), -g)
            rn = fun(p + step)
            cn = float(rn @ rn)
            if cn < cost:
                done = cost - cn < 1e-9 * cost
                p, r, cost, lam = p + step, rn, cn, max(lam / 4, 1e-9)
                break
            lam *= 4
        else:
            break
        if done:
            break
    return p, cost


def _starts(kind: str, p: np.ndarray, arena: Arena) -> list[np.ndarray]:
    if kind == "window":
        return [np.r_[p, 2 * np.pi * k / WINDOW_STARTS, np.log(0.5)] for k in range(WINDOW_STARTS)]
    return [np.r_[p, fx * arena.width_m, fy * arena.height_m, np.log(z), np.log(0.5 * z / 0.3)]
            for fx in POINT_STARTS for fy in POINT_STARTS for z in POINT_HEIGHTS
            if (fx, fy) != (0.5, 0.5)]


@dataclass(frozen=True)
class RoomFit:
    arena: Arena                   # the base arena with the fitted room
    model: Model
    params: np.ndarray
    errors: dict                   # per sensor: held-out median and p95, and the noise's
    explained: bool
    spins: list[Spin]
    frames: tuple[int, int]        # fitted, held out
    places: int                    # distinct places recorded at
    out: str | None = None

    def summary(self) -> dict:
        d = self.arena.describe()
        return {"room": {"ambient": d["ambient"], "lights": d["lights"]}, "errors": self.errors,
                "explained": self.explained, "frames": {"fitted": self.frames[0],
                                                        "held_out": self.frames[1]},
                "places": self.places, "recordings": [s.path for s in self.spins],
                "out": self.out}


def _held_out(n: int) -> np.ndarray:
    return (np.arange(n) // BLOCK) % 3 == 2


class Sample:
    """The frames fitted on (or held out), with each recording's turn scale: odometry's turn
    is off by the wheels' true base (a few per cent, a quarter turn over three), so the heading
    is the start's plus the turn so far times a scale of the recording's own, fitted too."""

    def __init__(self, spins: Sequence[Spin], held: bool):
        keep = [_held_out(len(s.light)) == held for s in spins]
        self.light = np.concatenate([s.light[k] for s, k in zip(spins, keep)])
        self.pose = np.concatenate([s.pose[k] for s, k in zip(spins, keep)])
        self.rec = np.concatenate([np.full(k.sum(), i) for i, k in enumerate(keep)])
        self.h0 = np.array([s.pose[0, 2] for s in spins])[self.rec]

    def sensors(self, scales: np.ndarray):
        pose = self.pose.copy()
        pose[:, 2] = self.h0 + np.exp(scales[self.rec]) * (pose[:, 2] - self.h0)
        return sensors_at(pose)


def fit(spins: Sequence[Spin], base: Arena) -> RoomFit:
    """The room that best explains the recordings' ambient frames (module docstring). The
    parameters: each recording's log turn scale, then the model's (``Model``)."""
    if not spins:
        raise InputError("fit-room", "no recordings given")
    r = len(spins)
    fitted, held = Sample(spins, False), Sample(spins, True)

    def values(model, p, frames):
        return model.values(p[r:], frames.sensors(p[:r]))

    def residuals(model):
        return lambda p: (values(model, p, fitted) - fitted.light).ravel()

    def held_rms(model, p):
        return float(np.sqrt(np.mean((values(model, p, held) - held.light) ** 2)))

    model = Model(())
    pr = profile()
    mean = float(np.clip(fitted.light.mean(), pr.light_bright + 1, pr.light_dark - 1))
    e0 = (pr.light_dark - mean) / (mean - pr.light_bright)   # the ambient that reads the mean
    with np.errstate(all="ignore"):
        p, _ = _lm(residuals(model), np.r_[np.zeros(r), np.log(max(e0, 1e-4))], 50)
        rms = held_rms(model, p)
        for _ in range(MAX_SOURCES):
            best = {}
            for kind in ("window", "point"):
                grown = Model(model.kinds + (kind,))
                q = min((_lm(residuals(grown), start, 6) for start in _starts(kind, p, base)),
                        key=lambda t: t[1])[0]
                q, _ = _lm(residuals(grown), q, 60)
                best[kind] = (held_rms(grown, q), grown, q)
            # a far point light can stand in for a window, not the other way round: the window
            # (two numbers, not four) unless the point light is better by what a source must be
            pick = best["point"] if best["point"][0] < GAIN * best["window"][0] else best["window"]
            if not pick[0] < GAIN * rms:
                break
            rms, model, p = pick
        pred = values(model, p, held)
    ambient, lights = model.room(p[r:])
    errors, explained = _errors(pred, held.light)
    places = len({tuple(np.round(s.pose[0, :2], 2)) for s in spins})
    arena = replace(base, ambient=round(ambient, 6), lights=tuple(_rounded(li) for li in lights))
    return RoomFit(arena, model, p, errors, explained, list(spins),
                   (len(fitted.light), len(held.light)), places)


def _rounded(li: Light) -> Light:
    return replace(li, intensity=round(li.intensity, 6), x_m=round(li.x_m, 4),
                   y_m=round(li.y_m, 4), z_m=round(li.z_m, 4), heading_deg=round(li.heading_deg, 2))


def _errors(pred: np.ndarray, meas: np.ndarray) -> tuple[dict, bool]:
    """Per sensor, the held-out errors and what the sensor's noise alone would give (the same
    frames, the profile's multiplicative noise drawn from a fixed stream, then rounded)."""
    band = profile().light_noise
    u = np.random.default_rng(0).random(pred.shape)
    noise = np.abs(np.rint(pred * (1 + band * (2 * u - 1))) - pred)
    err = np.abs(pred - meas)
    rows, explained = {}, True
    for s in range(8):
        row = {"median": float(np.median(err[:, s])), "p95": float(np.quantile(err[:, s], 0.95)),
               "noise_median": float(np.median(noise[:, s])),
               "noise_p95": float(np.quantile(noise[:, s], 0.95))}
        rows[f"S{s}"] = {k: round(v, 2) for k, v in row.items()}
        explained &= all(row[k] <= EXPLAINED_FACTOR * row[f"noise_{k}"] + EXPLAINED_COUNTS
                         for k in ("median", "p95"))
    all_err, all_noise = err.ravel(), noise.ravel()
    rows["all"] = {"median": round(float(np.median(all_err)), 2),
                   "p95": round(float(np.quantile(all_err, 0.95)), 2),
                   "noise_median": round(float(np.median(all_noise)), 2),
                   "noise_p95": round(float(np.quantile(all_noise, 0.95)), 2)}
    return rows, bool(explained)


# ---- the command --------------------------------------------------------------------------------

def run(recordings: Sequence[str | Path], out: str | Path, arena: str = "paper",
        plot: str | Path | None = None, created: str | None = None) -> RoomFit:
    """Read every recording, fit, then write the arena file (and the picture) atomically."""
    base = load_arena(arena)
    spins = [read_spin(p) for p in recordings]
    result = fit(spins, base)
    created = created or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    name = Path(out).stem
    fitted = replace(result.arena, name=name, description=(
        f"{base.name}'s walls and lamps in the room fitted from {len(spins)} recording(s)"))
    e = result.errors["all"]
    header = [f"Fitted by 'khepera-s2r fit-room' on {created} from "
              + ", ".join(Path(s.path).name for s in spins) + ".",
              f"Held-out frames ({result.frames[1]}): median error {e['median']:g} counts, 95th "
              f"percentile {e['p95']:g} (the sensors' noise alone: {e['noise_median']:g}, "
              f"{e['noise_p95']:g}).",
              "A window's elevation is not seen by sensors in the floor plane: its intensity "
              "here is intensity x cos(elevation), at elevation 0."]
    if not result.explained:
        header.append("NOT EXPLAINED: the errors are well beyond the sensors' noise.")
    write_atomic(out, arena_toml(fitted, header))
    if plot:
        save_figures([(_figure(result), Path(plot))], force=True)   # the command claimed it
    return replace(result, arena=fitted, out=str(out))


def _figure(result: RoomFit):
    """Measured against predicted readings by the sensor's heading in the arena, a panel per
    recording: the held-out frames' readings, and the model's for the same sensors."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(result.spins)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False,
                             sharey=True)
    r = len(result.spins)
    for i, (ax, spin) in enumerate(zip(axes.ravel(), result.spins)):
        held = Sample([spin], True)
        sens = held.sensors(result.params[i:i + 1])
        pred = result.model.values(result.params[r:], sens)
        h = np.degrees(sens[2]) % 360
        ax.scatter(h.ravel(), held.light.ravel(), s=4, color="tab:blue", alpha=0.5,
                   label="measured (held out)")
        order = np.argsort(h.ravel())
        ax.plot(h.ravel()[order], pred.ravel()[order], ".", ms=2, color="tab:orange",
                label="fitted room")
        x, y = spin.pose[0, :2]
        ax.set(title=f"{Path(spin.path).name} at ({x:.2f}, {y:.2f}) m", xlabel="sensor heading "
               "in the arena (deg)", xlim=(0, 360), xticks=range(0, 361, 90))
        ax.set_title(ax.get_title(), fontsize=9)
    for ax in axes[:, 0]:
        ax.set_ylabel("light reading (lower is brighter)")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    e = result.errors["all"]
    fig.suptitle(f"fit-room: held-out median error {e['median']:.1f} counts "
                 f"(the sensors' noise alone {e['noise_median']:.1f})", fontsize=10)
    fig.tight_layout()
    return fig


def text(result: RoomFit) -> str:
    lines = [f"{len(result.spins)} recording(s) at {result.places} place(s): "
             f"{result.frames[0]} frames fitted, {result.frames[1]} held out"]
    a = result.arena
    lines.append(f"room      ambient {a.ambient:g}")
    for li in a.lights:
        where = (f"at ({li.x_m:g}, {li.y_m:g}, {li.z_m:g}) m" if li.kind == "point"
                 else f"from {li.heading_deg:g} deg")
        lines.append(f"light     {li.kind} {where} intensity {li.intensity:g}")
    lines.append(f"{'sensor':<8}{'median':>8}{'p95':>8}   noise alone: median, p95 (counts)")
    for k, row in result.errors.items():
        lines.append(f"{k:<8}{row['median']:>8.1f}{row['p95']:>8.1f}   "
                     f"{row['noise_median']:>5.1f} {row['noise_p95']:>5.1f}")
    if result.places < 2:
        lines.append("note: recorded at one place, where a point light looks like a window at "
                     "its bearing; record at three or more places")
    if not result.explained:
        worst = max((k for k in result.errors if k != "all"),
                    key=lambda k: result.errors[k]["median"] - result.errors[k]["noise_median"])
        r = result.errors[worst]
        lines.append(f"warning: ambient, windows and point lights do not explain this room: "
                     f"{worst}'s held-out median error is {r['median']:g} counts against "
                     f"{r['noise_median']:g} for its noise alone")
    if result.out:
        lines.append(f"wrote {result.out}")
    return "\n".join(lines)

