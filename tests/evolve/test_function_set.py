"""The co-evolved function set (``evolve --function-set coevolve``): per-robot detectors decide as
each set alone, the sets' operators, determinism over workers and resume, and a champion whose
own perceptrons every command uses."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from evolutions import three_ways
from khepera_s2r.control.perceptron import PerRobot, default_path, load_detectors, program_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.control.variation import ramped_half_and_half
from khepera_s2r.errors import InputError
from khepera_s2r.evolve.fitness import Life, evaluate
from khepera_s2r.evolve.function_set import DIGITS, breed_sets, mutate_set
from khepera_s2r.evolve.lives import assess
from khepera_s2r.evolve.loop import Evolution
from khepera_s2r.evolve.settings import Settings
from khepera_s2r.jobs.evolution import run
from khepera_s2r.paths import ROOT
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.world import World

ARENA = load_arena("paper")
DET = load_detectors()
CO = Settings(population=16, generations=4, steps=300, seed=3, function_set="coevolve")


def _varied(k: int, seed: int = 0):
    r = np.random.default_rng(seed)
    return [mutate_set(DET, r) for _ in range(k)]


def test_per_robot_detectors_decide_as_each_set_alone():
    sets = _varied(5) + [DET]
    world = World(ARENA, 6)
    world.reset(np.array([[0.2 + 0.1 * i, 0.3, 40.0 * i] for i in range(6)]),
                [np.random.SeedSequence(i) for i in range(6)])
    prox, light = world.read()
    world.close()
    each = PerRobot.of(sets).masks(prox, light)
    alone = [d.masks(prox[i:i + 1], light[i:i + 1])[0] for i, d in enumerate(sets)]
    assert each.tolist() == alone
    assert PerRobot.of([DET, replace(DET)]) is DET   # the same decisions: the shared hot path
    assert PerRobot.of(sets).take([5]) is DET and PerRobot.of(sets).take([1, 2]).sets == tuple(sets[1:3])


def test_a_batch_of_sets_lives_as_each_set_alone():
    programs = ramped_half_and_half(np.random.default_rng(4), 4)
    sets = _varied(4, seed=1)
    seeds = [np.random.SeedSequence(5, spawn_key=(i,)) for i in range(4)]
    life = Life(ARENA, steps=200)
    batch = evaluate(programs, PerRobot.of(sets), life, (0.3, 0.4, 60.0), seeds)
    for i in range(4):
        one = evaluate([programs[i]], sets[i], life, (0.3, 0.4, 60.0), [seeds[i]])
        assert (one.score[0], one.collisions[0], one.fitness[0]) == \
            (batch.score[i], batch.collisions[i], batch.fitness[i])


def test_the_sets_operators():
    a, b = _varied(2, seed=2)
    m = mutate_set(DET, np.random.default_rng(9))
    changed = [j for j in range(8) if not np.array_equal(m.weights[j], DET.weights[j])]
    assert len(changed) == 1 and m.meta == DET.meta
    assert np.array_equal(m.weights, m.weights.round(DIGITS))   # what champion.json keeps
    assert sum(m.thresholds != DET.thresholds) == 1
    # the elite as it is; a crossover child's perceptrons each one parent's; the same draws again
    ranked = [a, b, DET]
    lineage = [(0, -1)] + [(0, 1), (1, 0)] * 20
    kids = breed_sets(ranked, lineage, seed=0, g=0)
    keys = [k.key() for k in kids]
    assert kids[0] is a and keys == [k.key() for k in breed_sets(ranked, lineage, seed=0, g=0)]
    mixed = 0
    for kid, (first, other) in zip(kids[1:], lineage[1:]):
        rows = [next((p for p in (first, other)
                      if np.array_equal(kid.weights[j], ranked[p].weights[j])), None)
                for j in range(8)]
        mutated = rows.count(None)
        assert mutated <= 1
        mixed += len({r for r in rows if r is not None}) == 2
    assert mixed > 10
    assert [k.key() for k in breed_sets(ranked, lineage, seed=1, g=0)] != keys


def test_coevolution_is_the_same_with_any_workers_and_after_a_resume(tmp_path):
    a = three_ways(CO, ARENA, DET, tmp_path)
    saved = [json.loads((tmp_path / k / "checkpoint.json").read_text()) for k in "abc"]
    assert saved[0]["function_sets"] == saved[1]["function_sets"] == saved[2]["function_sets"]
    sets = saved[0]["function_sets"]
    assert len(sets) == CO.population and len(saved[0]["elite_sets"]) == CO.generations
    assert any(s["weights"] != DET.weights.tolist() for s in sets)   # they did vary


def test_the_fixed_set_is_generation_zero_and_the_programs_draws(tmp_path):
    fixed = Evolution(replace(CO, function_set="fixed"), ARENA, DET, tmp_path / "f")
    co = Evolution(CO, ARENA, DET, tmp_path / "c")
    for evo in (fixed, co):
        (tmp_path / evo.out.name).mkdir()
        evo.start()
        evo.step()
    assert fixed.history[0].best_fitness == co.history[0].best_fitness
    assert fixed.population == co.population   # the sets draw from a stream of their own


def test_a_coevolved_champion_carries_its_perceptrons_to_every_command(tmp_path):
    champ = run(CO, ARENA, DET, tmp_path / "a", workers=1, progress=False)
    path = tmp_path / "a" / "champion.json"
    own = program_detectors(path)
    assert own.meta["coevolved"]["generations"] == CO.generations
    assert set(own.meta["reference"]) >= {"light_mean", "output_mean", "output_p99"}
    # assess lives the held-out lives the run measured its champion on, with its own set
    cli = [sys.executable, "-m", "khepera_s2r.cli"]
    r = subprocess.run([*cli, "assess", str(path), "--steps", str(CO.steps), "--seed", str(CO.seed),
                        "--random", "0", "--workers", "1", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rows"][0]["mean_hits"] == champ["held_out"]["mean_hits"]
    again = assess([Program.load(path)], own, ARENA, CO.steps, CO.seed)
    assert again["score"].mean() == champ["held_out"]["mean_hits"]
    # --perceptrons wins; a calibration of other weights is refused in one line
    assert program_detectors(path, perceptrons=default_path()).key() == DET.key()
    other = tmp_path / "other.json"
    replace(DET, weights=DET.weights + 0.5).save(other)
    with pytest.raises(InputError, match="calibrated for other perceptrons"):
        program_detectors(path, calibration=other)
    bad = subprocess.run([*cli, "simulate", str(path), "--calibration", str(other), "--steps", "10"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    # calibrate refits the champion's own, and the champion runs with that refit
    cal = tmp_path / "office.json"
    r = subprocess.run([*cli, "calibrate", str(ROOT / "tests/data/rooms/office-ambient.mcap"),
                        "--perceptrons", str(path), "--out", str(cal)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert program_detectors(path, calibration=cal).key()[0] == own.key()[0]
    r = subprocess.run([*cli, "simulate", str(path), "--calibration", str(cal), "--steps", "10"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_a_coevolution_checkpoint_with_bad_sets_is_one_line(tmp_path):
    run(replace(CO, generations=1), ARENA, DET, tmp_path / "a", workers=1, progress=False)
    ck = tmp_path / "a" / "checkpoint.json"
    data = json.loads(ck.read_text())
    data["function_sets"][3]["weights"][2] = [1.0] * 15
    ck.write_text(json.dumps(data))
    r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "evolve", "--resume",
                        str(tmp_path / "a"), "--generations", "2", "--quiet", "--workers", "1"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "function_sets" in r.stderr
    r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "evolve", "--resume",
                        str(tmp_path / "a"), "--function-set", "fixed", "--quiet"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--function-set fixed" in r.stderr, r.stderr


@pytest.mark.slow
def test_the_pages_coevolved_champion_and_its_perceptrons(coevolve_run, cli):
    """docs/coevolve.md: the co-evolved champion of the paper's run (seed 0) moved all eight of its
    detectors, by 10 to 29 % of their weights' norm, and with the trained perceptrons its program
    gets 7.20 hits and 4.20 collisions (15.85 and 0.00 with its own: the page's assess block)."""
    champ = json.loads((coevolve_run / "champion.json").read_text())
    assert champ["held_out"]["mean_hits"] == 15.85 and champ["held_out"]["mean_collisions"] == 0.0
    own = program_detectors(coevolve_run / "champion.json")
    moved = np.linalg.norm(own.weights - DET.weights, axis=1) / np.linalg.norm(DET.weights, axis=1)
    assert own.meta["coevolved"]["changed"] == ["IOL", "IOR", "IOF", "IOB", "ITL", "ITR", "ITF", "ITB"]
    assert (moved.min().round(2), moved.max().round(2)) == (0.10, 0.29)
    r = cli("assess", coevolve_run / "champion.json", "--random", 0, "--perceptrons",
            default_path(), "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout)["rows"][0]
    assert (row["mean_hits"], row["mean_collisions"]) == (7.20, 4.20)
