"""The paper's experiment end to end (slow): ``khepera-s2r evolve --vary none`` (the paper's
setting: 100 programs, 100 generations, 2000-step lives, seed 0; the session's ``paper_run``), then
``khepera-s2r assess`` of its champion beside the hand-written light shuttle and light seeker and
100 random programs on the 20 held-out trials, as docs/phototaxis.md runs it: the table "Does it find the
lamps?", and the ray counts of the Benchmark.

The run is deterministic: its champion, its scores and the table are held exactly as the README
prints them (``Figures``). They depend on the committed perceptrons (calibration/default.json) and
on every random stream of a run: whoever changes either re-runs ``pytest tests/end_to_end/test_paper_run.py
-m slow`` and updates these constants and the README together (a failure lists every figure that
moved, with its new value)."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from khepera_s2r.evolve.settings import Settings

PROGRAMS = Path(__file__).resolve().parents[2] / "khepera_s2r" / "control" / "programs"

# README, "Does it find the lamps?": the champion, then per program (mean hits, with the target
# detectors silenced, with the obstacle detectors silenced, mean collisions), seed 0
EXPECTED_CHAMPION = ("(ITF (PROG2 (ITB (PROG2 MF TR) (ITB RM MF)) (ITB (PROG2 MF TR) MF)) (PROG2 "
                     "(PROG2 (ITB (ITR (PROG2 MF TR) TR) MF) (PROG2 (PROG2 MF TR) (ITB (ITB (ITR "
                     "(PROG2 MF TR) TR) MF) MF))) (PROG2 (PROG2 MF TR) (ITB MF MF))))")
EXPECTED_TABLE = {"champion": (10.05, 2.75, 10.05, 3.00), "light shuttle": (3.10, 0.75, 1.00, 0.00),
                  "light seeker": (0.90, 0.75, 1.00, 0.05)}
EXPECTED_RANDOM = (0.33, 8.05, 10.75)   # 100 random programs: mean hits, the best's, collisions
# README, Benchmark: rays a robot-step of the final population casts (batch of 100, 1000 steps)
EXPECTED_IR_RAYS, EXPECTED_IR_HIT, EXPECTED_OCCLUSION_RAYS = 2.03, 0.97, 0.02


def tolerance(per_trial) -> float:
    """Off the README's kind of machine: three standard errors of a 20-trial mean, from the
    trials' own spread, and never under 0.25 hits."""
    h = np.asarray(per_trial, float)
    return max(3 * h.std(ddof=1) / np.sqrt(len(h)), 0.25)


@pytest.mark.slow
def test_the_papers_evolution_end_to_end(paper_run, figures):
    champion = json.loads((paper_run / "champion.json").read_text())
    r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "assess",
                        paper_run / "champion.json", PROGRAMS / "light_shuttle.sexp",
                        PROGRAMS / "light_seeker.sexp", "--silence", "target", "--silence",
                        "obstacle", "--json"], capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    rows = json.loads(r.stdout)["rows"]
    assert champion["settings"] == asdict(Settings())           # the paper's parameters
    champ, rand = rows[0], rows[-1]
    assert champion["held_out"]["trials"] == len(champ["hits"]) == 20
    # champion.json's held-out score is assess's, on the same trials
    assert champ["mean_hits"] == pytest.approx(champion["held_out"]["mean_hits"], abs=1e-12)
    figures.check("champion", champion["program"], EXPECTED_CHAMPION)
    figures.check("champion's training hits", champion["hits"], 14, 2, "d")
    figures.check("champion's training collisions", champion["collisions"], 2, 2, "d")
    n = len(EXPECTED_TABLE)   # the programs, then them silenced, then the random programs
    for k, name in enumerate(EXPECTED_TABLE):
        plain, target, obstacle = rows[k], rows[n + k], rows[2 * n + k]
        assert (target["silenced"], obstacle["silenced"]) == ("target", "obstacle")
        for what, row, printed in zip(("mean hits", "target silenced", "obstacle silenced"),
                                      (plain, target, obstacle), EXPECTED_TABLE[name]):
            figures.check(f"{name}, {what}", row["mean_hits"], printed, tolerance(row["hits"]))
        figures.check(f"{name}, mean collisions", plain["mean_collisions"],
                      EXPECTED_TABLE[name][3], tolerance(plain["collisions"]))
    for what, got, printed, tol in zip(("mean hits", "the best's mean hits", "mean collisions"),
                                       (rand["mean_hits"], rand["best_random_mean_hits"],
                                        rand["mean_collisions"]), EXPECTED_RANDOM, (0.1, 1.0, 0.5)):
        figures.check(f"100 random programs, {what}", got, printed, tol)
    assert champ["mean_hits"] >= 5 * rows[2]["mean_hits"]       # "beats ... tenfold", loosely
    # the README's ray counts of ``bench --programs .../checkpoint.json --profile``: counts, not
    # timings, so they hold on any machine (within rounding of the README's two decimals)
    from khepera_s2r.jobs.bench_lives import load_programs, ray_counts
    from khepera_s2r.control.perceptron import load_detectors
    from khepera_s2r.evolve.lives import start_pose
    from khepera_s2r.seeding import child
    from khepera_s2r.sim.arena import load_arena

    arena = load_arena("paper")
    pose = start_pose(arena, child(np.random.SeedSequence(0), 1))   # bench's
    rays = ray_counts(load_programs(paper_run / "checkpoint.json"), load_detectors(), arena,
                      pose, 1000, 100)
    (ir, ir_hit), (occlusion, occlusion_hit) = rays["IR"], rays["occlusion"]
    figures.check("IR rays a robot-step", ir / 100_000, EXPECTED_IR_RAYS, 0.01)
    figures.check("IR rays that hit", ir_hit / ir, EXPECTED_IR_HIT, 0.01)
    figures.check("occlusion rays a robot-step", occlusion / 100_000, EXPECTED_OCCLUSION_RAYS, 0.01)
    figures.check("occlusion rays that hit", occlusion_hit / occlusion, 0.28, 0.05)
    figures.done()
