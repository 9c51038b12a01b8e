"""The tasks, apart from the physics: the lamp task's hits and re-arming, the avoid task's cells
and fitness, both through the batched evaluator and the single robot, and ``evolve --task avoid``
end to end."""

import json
from pathlib import Path

import numpy as np
import pytest

import khepera_s2r

from kernel_inputs import RNG, hypot
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.control.runner import Runner
from khepera_s2r.control.variation import ramped_half_and_half
from khepera_s2r.evolve.fitness import Life, evaluate
from khepera_s2r.sim.arena import Lamp, load_arena
from khepera_s2r.sim.world import SimRobot
from khepera_s2r.tasks import (CELL_M, HIT_RADIUS_M, REARM_RADIUS_M, AvoidTask, LampTask,
                               lamp_fitness, make_task, nearest_lamp)

PAPER = load_arena("paper")


def test_a_lamp_counts_on_entry_and_again_only_after_leaving_the_rearm_radius():
    task = LampTask([[0.5, 0.5]])
    task.reset(np.array([0.8]), np.array([0.5]))
    path = [0.65, 0.59, 0.55, 0.62, 0.69, 0.71, 0.55]   # in, out to 19 cm, back, out to 21 cm, in
    events = [int(task.step(np.array([x]), np.array([0.5]), np.array([False]))[0]) for x in path]
    assert events == [-1, 0, -1, -1, -1, -1, 0] and task.score.tolist() == [2]
    assert (HIT_RADIUS_M, REARM_RADIUS_M) == (0.10, 0.20)


def test_a_robot_placed_at_a_lamp_has_not_reached_it():
    task = LampTask([[0.5, 0.5]])
    task.reset(np.array([0.52]), np.array([0.5]))
    assert task.step(np.array([0.51]), np.array([0.5]), np.array([False]))[0] == -1


def test_lamp_events_name_the_arenas_lamp_even_with_one_off():
    arena = load_arena("paper")
    arena = type(arena)(**{**arena.__dict__, "lamps": (Lamp(0.15, 0.85, on=False), Lamp(0.85, 0.15))})
    task = LampTask.for_arena(arena)
    task.reset(np.array([0.5]), np.array([0.5]))
    assert task.step(np.array([0.85]), np.array([0.2]), np.array([False]))[0] == 1
    assert nearest_lamp(arena, (0.8, 0.2, 0)) == (1, pytest.approx(np.hypot(0.05, 0.05)))


def test_the_avoid_task_counts_each_cell_once_and_charges_collisions():
    task = AvoidTask(1.0, 1.0)
    task.reset(np.array([0.05, 0.05]), np.array([0.05, 0.05]))
    for x in (0.05, 0.15, 0.12, 0.25):
        task.step(np.array([x, 0.05]), np.array([0.05, 0.05]), np.array([False, False]))
    assert task.score.tolist() == [3, 1] and CELL_M == 0.10
    f = task.fitness(np.array([0, 2]), 2000)
    assert f[0] == pytest.approx(1 - 3 / 100)
    assert f[1] == pytest.approx((2 * 2 + 100 - 1) / 100)   # a collision costs two cells
    assert lamp_fitness(4, 10, 2000) == pytest.approx(4 / 2000)


def test_a_collision_price_is_hits_at_any_life_length():
    """With a price P, F = 1 - (H - P C)/10 whatever the steps; without, the paper's bits."""
    for steps in (200, 1333, 2000):
        assert lamp_fitness(4, 10, steps, 0.1) == pytest.approx(1 - (10 - 0.1 * 4) / 10)
        assert lamp_fitness(5, 3, steps, 0.1) == pytest.approx(lamp_fitness(0, 2.5, steps, 0.1))
    c, h = np.array([0, 3, 17]), np.array([2, 0, 11])
    assert (lamp_fitness(c, h, 2000, None) == c / 2000 + (2000 - 200 * h) / 2000).all()
    task = make_task("lamps", PAPER, 0.1)
    task.reset(np.array([0.5]), np.array([0.5]))
    assert task.fitness(np.array([10]), 2000)[0] == pytest.approx(1.1)


@pytest.mark.parametrize("task", ["lamps", "avoid"])
def test_the_batched_evaluator_scores_a_task_as_the_single_robot_does(task):
    det = load_detectors()
    programs = ramped_half_and_half(np.random.default_rng(8), 4) + [
        Program.parse("(IOF (IOL TR TL) (IOL TR (IOR TL MF)))")]
    seeds = [np.random.SeedSequence(5, spawn_key=(i,)) for i in range(len(programs))]
    life = Life(PAPER, steps=300, task=task)
    batch = evaluate(programs, det, life, (0.4, 0.6, 30.0), seeds)
    for i, prog in enumerate(programs):
        with SimRobot(PAPER, (0.4, 0.6, 30.0), seeds[i], task=task) as robot:
            runner = Runner(prog, det, seeds[i])
            for _ in range(life.steps):
                runner.step(robot)
                robot.wait(life.period_s)
            truth = robot.truth()
            assert (truth.hits, truth.collisions) == (batch.score[i], batch.collisions[i])
            assert robot.task.fitness([truth.collisions], life.steps)[0] == batch.fitness[i]
    assert make_task(task, PAPER).name == task


def test_lamp_layouts_are_for_the_lamp_task(cli, tmp_path):
    r = cli("evolve", "--task", "avoid", "--vary", "lamps", "--out", tmp_path / "x")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--vary" in r.stderr
    assert not (tmp_path / "x").exists()


def test_evolve_task_avoid_end_to_end(cli, tmp_path):
    out = tmp_path / "avoid"
    r = cli("evolve", "--task", "avoid", "--population", 8, "--generations", 2, "--steps", 150,
            "--workers", 1, "--quiet", "--out", out, timeout=300)
    assert r.returncode == 0, r.stderr
    champ = json.loads((out / "champion.json").read_text())
    assert champ["task"] == "avoid" and champ["settings"]["task"] == "avoid"
    assert champ["fitness"] == pytest.approx((2 * champ["collisions"] + 100 - champ["cells"]) / 100)
    assert "mean_cells" in champ["held_out"] and "cells" in r.stdout
    s = cli("simulate", out / "champion.json", "--task", "avoid", "--steps", 150, "--json")
    assert s.returncode == 0 and "cells" in json.loads(s.stdout)


# The README's avoid figures (Workflow 1, "Another task"): (mean cells, mean collisions, fitness)
# from the documented commands, held as printed (`Figures`; the run is deterministic).
AVOID_README = {"champion": (79.40, 0.20, 0.210), "avoider": (80.55, 1.95, 0.234),
                "random": (8.76, 10.75, 1.127)}


@pytest.mark.slow
def test_the_evolved_avoider_beats_the_hand_written_one_and_random_programs(cli, avoid_run, figures):
    avoider = Path(khepera_s2r.__file__).parent / "control" / "programs" / "avoider.sexp"
    a = cli("assess", avoid_run / "champion.json", avoider, "--task", "avoid", "--json",
            timeout=3600)
    assert a.returncode == 0, a.stderr
    rows = json.loads(a.stdout)["rows"]
    got = {"champion": rows[0], "avoider": rows[1], "random": rows[2]}
    fitness = {k: (2 * v["mean_collisions"] + 100 - v["mean_cells"]) / 100 for k, v in got.items()}
    for name, (cells, collisions, f) in AVOID_README.items():
        figures.check(f"{name}, mean cells", got[name]["mean_cells"], cells, 1.0)
        figures.check(f"{name}, mean collisions", got[name]["mean_collisions"], collisions, 0.5)
        figures.check(f"{name}, fitness", fitness[name], f, 0.02, ".3f")
    assert fitness["champion"] < fitness["avoider"] < fitness["random"]
    assert got["champion"]["mean_cells"] >= 5 * got["random"]["mean_cells"]
    figures.done()


# ---- the lamp task's kernel, bit for bit with numpy ----------------------------------------------

def test_lamp_hits_are_the_numpy_formula():
    """The lamp task's hits (``tasks._lamp_events``) against the array formula they replaced:
    a robot hits the first armed lamp within the hit radius, which re-arms beyond the re-arm one;
    the distances are libm's hypot (``tasks._distances``)."""
    from khepera_s2r.tasks import HIT_RADIUS_M, REARM_RADIUS_M, _distances, _lamp_events

    armed, score = RNG.random((300, 3)) < 0.7, np.zeros(300, int)
    want_armed, want_score, index = armed.copy(), score.copy(), np.array([4, 0, 2])
    lx, ly = np.array([0.2, 0.5, 0.8]), np.array([0.8, 0.5, 0.2])
    event = np.empty(300, np.int64)
    for _ in range(20):
        x, y = RNG.uniform(0.0, 1.0, 300), RNG.uniform(0.0, 1.0, 300)
        x[:100], y[:100] = lx[1] + RNG.uniform(-0.25, 0.25, 100), 0.5   # near the middle lamp
        dist = hypot(lx - x[:, None], ly - y[:, None])
        assert np.array_equal(_distances(x, y, lx, ly), dist)
        new = want_armed & (dist < HIT_RADIUS_M)
        want_armed = (want_armed & ~new) | (dist > REARM_RADIUS_M)
        want = np.where(new.any(axis=1), index[new.argmax(axis=1)], -1)
        want_score += new.any(axis=1)
        _lamp_events(x, y, lx, ly, armed, score, index, HIT_RADIUS_M, REARM_RADIUS_M, event)
        assert np.array_equal(event, want) and np.array_equal(armed, want_armed)
        assert np.array_equal(score, want_score)
