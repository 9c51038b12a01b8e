"""The paper's experiment end to end (slow, about 5 to 10 minutes on 2 cores): ``khepera-s2r
evolve`` with its defaults (100 programs, 100 generations, 2000-step lives, seed 0), then
``khepera-s2r assess`` of its champion beside the hand-written light seeker and 100 random
programs on the 20 held-out trials: the README's table "Does it find the lamps?".

The expected figures are the constants below, the README's. The champion depends on the committed
perceptrons (calibration/default.json) and on every random stream of a run: whoever changes
either re-runs ``pytest tests/test_paper_run.py -m slow`` and updates these constants and the
README's table together."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from khepera_s2r.evolve.loop import Settings

LIGHT_SEEKER = (Path(__file__).resolve().parent.parent / "khepera_s2r" / "control" / "programs"
                / "light_seeker.sexp")

# README, "Does it find the lamps?" (assess, seed 0): mean hits over the 20 held-out trials
EXPECTED_CHAMPION_HELD_OUT_HITS = 10.05
EXPECTED_LIGHT_SEEKER_HITS = 0.90
EXPECTED_RANDOM_HITS = 0.33      # 100 random programs x 20 trials
RANDOM_TOLERANCE = 0.10          # 2000 lives, most without a hit: a mean that moves little
# README, Benchmark: rays a robot-step of the final population casts (batch of 100, 1000 steps)
EXPECTED_IR_RAYS, EXPECTED_IR_HIT, EXPECTED_OCCLUSION_RAYS = 2.03, 0.97, 0.02


def tolerance(per_trial) -> float:
    """Three standard errors of a 20-trial mean, from the trials' own spread, and never under
    0.25 hits."""
    h = np.asarray(per_trial, float)
    return max(3 * h.std(ddof=1) / np.sqrt(len(h)), 0.25)


def run_cli(*args, timeout: float):
    r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    return r


def evolve_and_assess(out: Path, evolve_args=(), assess_args=()) -> tuple[dict, list[dict]]:
    """champion.json of ``evolve`` into ``out``, and the rows of ``assess`` (champion, light
    seeker, random programs)."""
    run_cli("evolve", "--out", out, "--quiet", *evolve_args, timeout=4 * 3600)
    champion = json.loads((out / "champion.json").read_text())
    r = run_cli("assess", out / "champion.json", LIGHT_SEEKER, "--json", *assess_args,
                timeout=3600)
    return champion, json.loads(r.stdout)["rows"]


@pytest.mark.slow
def test_the_papers_evolution_end_to_end(tmp_path):
    champion, (champ, seeker, rand) = evolve_and_assess(tmp_path / "run")
    assert champion["settings"] == asdict(Settings())           # the paper's parameters
    assert champion["held_out"]["trials"] == len(champ["hits"]) == 20
    # champion.json's held-out score is assess's, on the same trials
    assert champ["mean_hits"] == pytest.approx(champion["held_out"]["mean_hits"], abs=1e-12)
    assert abs(champ["mean_hits"] - EXPECTED_CHAMPION_HELD_OUT_HITS) <= tolerance(champ["hits"])
    assert abs(seeker["mean_hits"] - EXPECTED_LIGHT_SEEKER_HITS) <= tolerance(seeker["hits"])
    assert abs(rand["mean_hits"] - EXPECTED_RANDOM_HITS) <= RANDOM_TOLERANCE
    assert champ["mean_hits"] >= 5 * seeker["mean_hits"]        # "beats ... tenfold", loosely
    # the README's ray counts of ``bench --programs .../checkpoint.json --profile``: counts, not
    # timings, so they hold on any machine (within rounding of the README's two decimals)
    from khepera_s2r.bench import load_programs, ray_counts
    from khepera_s2r.control.perceptron import load_detectors
    from khepera_s2r.evolve.loop import start_pose
    from khepera_s2r.seeding import child
    from khepera_s2r.sim.arena import load_arena

    arena = load_arena("paper")
    pose = start_pose(arena, child(np.random.SeedSequence(0), 1))   # bench's
    rays = ray_counts(load_programs(tmp_path / "run" / "checkpoint.json"), load_detectors(), arena,
                      pose, 1000, 100)
    (ir, ir_hit), (occlusion, _) = rays["IR"], rays["occlusion"]
    assert ir / 100_000 == pytest.approx(EXPECTED_IR_RAYS, abs=0.01)
    assert ir_hit / ir == pytest.approx(EXPECTED_IR_HIT, abs=0.01)
    assert occlusion / 100_000 == pytest.approx(EXPECTED_OCCLUSION_RAYS, abs=0.01)
