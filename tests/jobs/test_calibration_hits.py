"""What a room calibration does to hits: the wall follower with its own perceptrons gets clearly
more hits in the window room once calibrated, and docs/calibration.md's tables (slow): held-out
hits in each room uncalibrated and calibrated, target detection with the lamps off and near a
lamp, and the default evolve's champion calibrated from the fake robot's recordings
(`pytest tests/jobs/test_calibration_hits.py -m slow -s` prints them)."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_s2r.control.perceptron import Detectors
from khepera_s2r.control.program import Program
from khepera_s2r.evolve.lives import assess
from khepera_s2r.jobs import calibration
from khepera_s2r.jobs.train import sample_poses
from khepera_s2r.paths import ROOT
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.world import World
from simulated_recordings import (BEARING_DEG, BRIGHT_ROOMS, CHAMPION_PERCEPTRONS, SPOTS,
                                  WALL_FOLLOWER, _default, ambient_recording, labelled_recording)


# ---- what it does to hits -------------------------------------------------------------------------

def _hits(program, det, room, steps, trials):
    return assess([program], det, room, steps, seed=0, trials=trials)["score"].mean()


def test_calibrated_champion_gets_clearly_more_hits_in_the_window_room(rec, tmp_path):
    champion = Program.load(WALL_FOLLOWER)
    room = load_arena("window")
    cal = calibration.run([rec["window"]], tmp_path / "window.json",
                          perceptrons=CHAMPION_PERCEPTRONS).detectors
    before = _hits(champion, Detectors.load(CHAMPION_PERCEPTRONS), room, 1000, 4)   # 1.0 when measured
    after = _hits(champion, cal, room, 1000, 4)           # 4.0, as in paper
    assert after >= before + 2.0


# ---- the README's table (slow) --------------------------------------------------------------------

# The README's calibration table (Workflow 2, "Measured"): the champion's held-out mean hits.
README_CALIBRATION_HITS = {("paper", "paper"): 8.85,
                           ("office", "uncalibrated"): 4.25, ("office", "calibrated"): 7.60,
                           ("window", "uncalibrated"): 1.85, ("window", "calibrated"): 8.50}
# The README's target recall figures (Workflow 2, "What it cannot fix"), docs/calibration.md's table.
README_RECALL = {("desklamp", "training (uncalibrated)"): 0.95,
                 ("desklamp", "ambient 40 s, a 4th spot by the desk lamp"): 0.50,
                 ("office", "training (uncalibrated)"): 0.91, ("office", "ambient 30 s"): 0.91,
                 ("office", "ambient 30 s + labelled 4 x 6 s"): 0.91}


def hits_tolerance(per_trial: np.ndarray) -> float:
    """Off the README's kind of machine, a mean of 20 trials against a printed figure: three standard errors of the mean (from the
    trials' own spread), and never under 0.25 hits (a steady program hits alike every trial)."""
    return max(3 * per_trial.std(ddof=1) / np.sqrt(len(per_trial)), 0.25)


def rate_tolerance(p: float, n: int) -> float:
    """Off the README's kind of machine, a rate over n independent frames against a figure printed to the per cent: three binomial
    standard errors plus the rounding."""
    return 3 * np.sqrt(p * (1 - p) / n) + 0.005

@pytest.mark.slow
def test_table_of_hits_paper_uncalibrated_calibrated(rec, tmp_path, figures):
    """The table in docs/calibration.md: held-out mean hits (20 trials of 2000 steps, the
    evolution's seed 0) of the wall follower with its own perceptrons in paper, and in each room without and with a calibration from 30 s of
    ambient recording. Run with `pytest tests/jobs/test_calibration_hits.py -m slow -s`."""
    programs = {"champion": Program.load(WALL_FOLLOWER),
                "light_seeker": Program.load(ROOT / "khepera_s2r/control/programs/light_seeker.sexp")}
    rooms = ("paper",) + BRIGHT_ROOMS + ("desklamp",)
    recs = dict(rec)
    recs["desklamp"] = ambient_recording(load_arena("desklamp"), tmp_path / "desklamp.mcap")
    names = list(programs)

    trials = {}

    def hits(det, room, key):
        trials[key] = assess([programs[n] for n in names], det, load_arena(room), 2000, 0, 20)["score"]
        return trials[key].mean(axis=1)

    own = Detectors.load(CHAMPION_PERCEPTRONS)   # the perceptrons the champion was evolved with
    paper = hits(own, "paper", ("paper", "paper"))
    lines = ["| room | program | paper | uncalibrated | calibrated | calibrated / paper |",
             "|---|---|---|---|---|---|"]
    results = {}
    for room in rooms[1:]:
        cal = calibration.run([recs[room]], tmp_path / f"{room}.json",
                              perceptrons=CHAMPION_PERCEPTRONS).detectors
        results[room] = (hits(own, room, (room, "uncalibrated")), hits(cal, room, (room, "calibrated")))
        for i, n in enumerate(names):
            un, ca = results[room][0][i], results[room][1][i]
            lines.append(f"| {room} | {n} | {paper[i]:.2f} | {un:.2f} | {ca:.2f} | "
                         f"{ca / paper[i]:.0%} |")
    print("\n" + "\n".join(lines))
    c = names.index("champion")
    lost = [room for room in rooms[1:] if results[room][0][c] < paper[c] / 2]
    assert lost, "no room costs the uncalibrated champion half its hits"
    for room in lost:
        assert results[room][1][c] >= 0.8 * paper[c], room
    # the README's figures for the champion (off its kind of machine within the noise of its 20
    # trials)
    for key, figure in README_CALIBRATION_HITS.items():
        got = trials[key][c]
        figures.check(f"{key}: mean hits", got.mean(), figure, hits_tolerance(got))
    figures.done()


@pytest.mark.slow
def test_table_of_target_detection(rec, tmp_path, figures):
    """The detector table in docs/calibration.md: how often a target detector fires with the
    lamps off (all over the arena, and in the quarter by the +x wall where the desk lamp is),
    and how often the detector of a lamp's sector fires with a lamp within 40 cm (the training
    label), for each room and calibration. Run with
    `pytest tests/jobs/test_calibration_hits.py -m slow -s`."""
    from khepera_s2r.jobs.train import labels

    paper = load_arena("paper")
    rng = np.random.default_rng(11)
    east = np.stack([rng.uniform(0.75, 0.97, 1000), rng.uniform(0.3, 0.7, 1000),
                     rng.uniform(-180, 180, 1000)], axis=1)
    poses = {"off": sample_poses(paper, 2000, "uniform", rng), "east": east,
             "lamp": sample_poses(paper, 2000, "near-lamp", rng)}

    def frames(room, which):
        w = World(room.with_lamps(which == "lamp"), len(poses[which]))
        w.reset(poses[which], np.random.SeedSequence([12, len(which)]).spawn(len(poses[which])))
        f, t = w.read(), labels(w)
        w.close()
        return f, t[:, 4:] > 0

    lines = ["| room | thresholds from | lamps off: a target detector fires | ... by the +x wall "
             "| lamp within 40 cm: its detector fires |", "|---|---|---|---|---|"]
    seen = {}
    for name in ("paper",) + BRIGHT_ROOMS + ("desklamp",):
        room = load_arena(name)
        amb = rec.get(name) or ambient_recording(room, tmp_path / f"{name}.mcap")
        labelled = [labelled_recording(room, tmp_path / f"{name}-{lab}.mcap", lab)
                    for lab in BEARING_DEG]
        cals = {"training (uncalibrated)": _default(),
                "ambient 30 s": calibration.run([amb], tmp_path / "a.json").detectors,
                "ambient 30 s + labelled 4 x 6 s": calibration.run([amb] + labelled,
                                                             tmp_path / "b.json").detectors}
        if name == "desklamp":
            near = ambient_recording(room, tmp_path / "near.mcap", frames=400,
                                     spots=SPOTS + ((0.88, 0.5),))
            cals["ambient 40 s, a 4th spot by the desk lamp"] = calibration.run(
                [near], tmp_path / "c.json").detectors
        data = {k: frames(room, k) for k in poses}
        for label, det in cals.items():
            off = det.decide(*data["off"][0])[1][:, 4:].any(axis=1).mean()
            east_ = det.decide(*data["east"][0])[1][:, 4:].any(axis=1).mean()
            (f, truth) = data["lamp"]
            recall = det.decide(*f)[1][:, 4:][truth].mean()
            seen[name, label] = (off, east_, recall, int(truth.sum()))
            lines.append(f"| {name} | {label} | {off:.1%} | {east_:.1%} | {recall:.1%} |")
    print("\n" + "\n".join(lines))
    # ambient-only calibrations keep room light from firing a target detector where a threshold
    # can: under 1 % of the poses in paper and window (docs/calibration.md: 0.5-0.7 %); in the
    # office the contrast rule's narrow margin buys the range back (recall 91 %) for firing by the
    # walls (5.9 %), as the labelled frames did before it; not by a bulb that looks like a lamp
    # (desklamp, 4.2 %)
    assert all(v[0] < 0.01 for (room, label), v in seen.items()
               if label == "ambient 30 s" and room in ("paper", "window"))
    assert seen["office", "ambient 30 s"][0] < 0.07 and seen["office", "ambient 30 s"][2] > 0.85
    assert seen["desklamp", "ambient 40 s, a 4th spot by the desk lamp"][0] < 0.01
    for key, figure in README_RECALL.items():   # the figures docs/calibration.md prints
        recall, n = seen[key][2], seen[key][3]
        figures.check(f"{key}: target recall", recall, figure, rate_tolerance(figure, n))
    figures.done()


# ---- a light seeker (issue 24; docs/calibration.md, "Measured: a light seeker") -----------------

ROOM_RECORDINGS = ROOT / "tests" / "data" / "rooms"   # `record --label ambient --motion spin
# --seconds 30` through `fake-robot --arena ROOM --lamps off` at its default pose, one per room
# The page's table: mean hits of the default evolve's champion over `simulate --seed 71..75`.
LIGHT_SEEKER_HITS = {"paper": 12.6,
                     ("office", "uncalibrated"): 1.8, ("office", "calibrated"): 10.8,
                     ("window", "uncalibrated"): 0.4, ("window", "calibrated"): 0.0,
                     ("desklamp", "uncalibrated"): 13.2, ("desklamp", "calibrated"): 13.2}


@pytest.mark.slow
def test_light_seeker_calibrated_from_the_fake_robots_recordings(paper_run, tmp_path, figures):
    from khepera_s2r.evolve.lives import start_pose
    from khepera_s2r.seeding import START, child
    from khepera_s2r.jobs.simulate import simulate

    champion = Program.load(paper_run / "champion.json")

    def hits(det, room):   # as `simulate --seed S --arena ROOM` for S in 71..75
        arena, got = load_arena(room), []
        for s in range(71, 76):
            root = np.random.SeedSequence(s)
            got.append(simulate(champion, det, arena, start_pose(arena, child(root, START)),
                                root, 2000)["hits"])
        return np.array(got, float)

    seen = {"paper": hits(_default(), "paper")}
    for room in ("office", "window", "desklamp"):
        cal = calibration.run([ROOM_RECORDINGS / f"{room}-ambient.mcap"], tmp_path / f"{room}.json")
        assert not cal.warnings
        seen[room, "uncalibrated"] = hits(_default(), room)
        seen[room, "calibrated"] = hits(cal.detectors, room)
    assert seen["office", "calibrated"].mean() >= 0.8 * seen["paper"].mean()
    for key, figure in LIGHT_SEEKER_HITS.items():
        figures.check(f"{key}: mean hits", seen[key].mean(), figure, hits_tolerance(seen[key]),
                      fmt=".1f")
    figures.done()
