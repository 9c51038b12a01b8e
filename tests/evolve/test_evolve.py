"""Fitness, the batched evaluator against the single-robot runner, and the evolution loop:
determinism over workers and Dask, resume, outputs."""

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from evolutions import history, resumed_after_one_generation
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.control.runner import Runner
from khepera_s2r.control.variation import ramped_half_and_half
from khepera_s2r.errors import InputError
from khepera_s2r.evolve.executors import evaluate_population, expected_costs, local_pool, parts
from khepera_s2r.evolve.fitness import Life, evaluate, fitness, kept_world
from khepera_s2r.evolve.lives import assess, start_pose, validation_lives
from khepera_s2r.evolve.loop import SHORTLIST, Evolution, next_generation
from khepera_s2r.evolve.settings import Settings, vary_option
from khepera_s2r.jobs.evolution import run
from khepera_s2r.paths import HARDWARE, ROOT
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.envelope import load_envelope
from khepera_s2r.sim.sensors import OCCLUSION_RAY_COST
from khepera_s2r.sim.world import SimRobot

ARENA = load_arena("paper")
DET = load_detectors()
SMALL = Settings(population=12, generations=3, steps=120, seed=7)
PROGRAMS = ROOT / "khepera_s2r" / "control" / "programs"


def test_fitness_is_the_papers():
    s = 2000
    assert fitness(0, 0, s) == pytest.approx(1.0)
    assert fitness(20, 0, s) == pytest.approx(20 / s + 1.0)
    assert fitness(0, 3, s) == pytest.approx((s - 200 * 3) / s)
    assert fitness(4, 10, s) == pytest.approx(4 / s)   # ten hits cancel the second term


def test_batched_evaluator_equals_runner_on_single_robots():
    programs = ramped_half_and_half(np.random.default_rng(3), 6) + [
        Program.parse("(ITF MF (ITL TL (ITR TR (IOF TL RM))))")]
    seeds = [np.random.SeedSequence(11, spawn_key=(i,)) for i in range(len(programs))]
    pose = (0.3, 0.4, 60.0)
    life = Life(ARENA, steps=250)
    batch = evaluate(programs, DET, life, pose, seeds, record=tuple(range(len(programs))))
    for i, prog in enumerate(programs):
        robot = SimRobot(ARENA, pose, seeds[i])
        runner = Runner(prog, DET, seeds[i])
        path = [robot.pose]
        for _ in range(life.steps):
            runner.step(robot)
            robot.wait(life.period_s)
            path.append(robot.pose)
        assert (robot.hits, robot.collisions) == (batch.score[i], batch.collisions[i])
        assert np.array_equal(np.array(path), batch.paths[i])


def test_split_over_workers_changes_nothing():
    programs = ramped_half_and_half(np.random.default_rng(5), 10)
    seeds = [np.random.SeedSequence(2, spawn_key=(i,)) for i in range(10)]
    life = Life(ARENA, steps=150)
    one = evaluate_population(programs, DET, life, (0.5, 0.5, 0), seeds)
    costs = expected_costs(one.ray_cost, life.steps)
    with local_pool(2) as pool:
        two = evaluate_population(programs, DET, life, (0.5, 0.5, 0), seeds, pool, 3)
        by_cost = evaluate_population(programs, DET, life, (0.5, 0.5, 0), seeds, pool, 2, costs=costs)
    for r in (two, by_cost):
        assert np.array_equal(one.fitness, r.fitness) and np.array_equal(one.score, r.score)
        assert np.array_equal(one.ray_cost, r.ray_cost) and np.array_equal(one.collisions, r.collisions)


def test_parts_spread_the_costly_robots():
    """Robots by cost (``parts``): each robot in one part, the costliest first to the cheapest
    part, so that a few robots that cast many rays do not all go to one worker."""
    costs = np.array([1.0] * 8 + [9.0, 9.0, 8.0, 1.0])
    split = parts(len(costs), 2, costs)
    assert sorted(np.concatenate(split).tolist()) == list(range(12))
    loads = sorted(costs[p].sum() for p in split)
    assert loads == [17.0, 18.0]   # interleaved, the even robots would cost 21 against 14
    assert [costs[p].sum() for p in parts(len(costs), 2)] == [21.0, 14.0]
    assert [p.tolist() for p in parts(5, 2)] == [[0, 2, 4], [1, 3]]


def test_each_robot_counts_what_its_rays_cost():
    """A world's per-robot ray costs (the split's) add up to the rays its sensors cast, an
    occlusion ray counted as ``OCCLUSION_RAY_COST`` IR rays."""
    programs = ramped_half_and_half(np.random.default_rng(5), 12)
    seeds = [np.random.SeedSequence(4, spawn_key=(i,)) for i in range(12)]
    life = Life(load_arena("open"), steps=200)   # a start where some cast occlusion rays
    cast = kept_world(life.arena, 12, True).sensors.ray_hits
    before = cast["IR"][0], cast["occlusion"][0]
    res = evaluate(programs, DET, life, (0.3, 0.3, 45), seeds)
    ir, occlusion = cast["IR"][0] - before[0], cast["occlusion"][0] - before[1]
    assert ir > 0 and occlusion > 0
    assert res.ray_cost.sum() == ir + OCCLUSION_RAY_COST * occlusion
    for i in range(12):   # each robot's own, whoever shares its world
        alone = evaluate(programs[i:i + 1], DET, life, (0.3, 0.3, 45), seeds[i:i + 1])
        assert alone.ray_cost[0] == res.ray_cost[i]


def test_start_poses_are_free_and_seeded():
    a = start_pose(ARENA, np.random.SeedSequence(1))
    assert np.array_equal(a, start_pose(ARENA, np.random.SeedSequence(1)))
    for k in range(50):
        x, y, _ = start_pose(ARENA, np.random.SeedSequence(k))
        assert 0.1 <= x <= 0.9 and 0.1 <= y <= 0.9


def test_next_generation_keeps_the_elite_and_the_size():
    ranked = ramped_half_and_half(np.random.default_rng(0), 20)
    s = Settings(population=20, generations=2, steps=10)
    nxt = next_generation(ranked, s, 0)
    assert len(nxt) == 20 and nxt[0] == ranked[0]
    assert all(p.depth <= s.max_depth for p in nxt)
    lineage: list[tuple[int, int]] = []
    assert nxt == next_generation(ranked, s, 0, lineage)
    assert nxt != next_generation(ranked, s, 1)
    # each child's first parent, in ranked: a copy (or a failed crossover's) is that parent;
    # a crossover's two children name each other's parents
    origins = [a for a, _ in lineage]
    assert len(lineage) == 20 and lineage[0] == (0, -1)
    mates = [(k, a, b) for k, (a, b) in enumerate(lineage) if b >= 0]
    assert mates and all(lineage[k + 1] == (b, a) for k, a, b in mates[::2] if k + 1 < 20)
    parents = ranked[:int(round(s.keep * 20))]
    assert all(0 <= o < len(parents) for o in origins)
    copies = [(c, o) for c, o in zip(nxt[1:], origins[1:]) if any(c is p for p in parents)]
    assert copies and all(c is parents[o] for c, o in copies)


def test_same_seed_same_champion_with_one_or_two_workers(tmp_path):
    a = run(SMALL, ARENA, DET, tmp_path / "a", workers=1, progress=False)
    b = run(SMALL, ARENA, DET, tmp_path / "b", workers=2, progress=False)
    assert a["program"] == b["program"] and a["fitness"] == b["fitness"]
    assert history(tmp_path / "a") == history(tmp_path / "b")
    for name in ("champion.json", "history.csv", "fitness.png", "hits_collisions.png",
                 "trajectory.png", "evolution.mcap", "checkpoint.json"):
        assert (tmp_path / "a" / name).stat().st_size > 0, name
    champ = json.loads((tmp_path / "a" / "champion.json").read_text())
    assert Program.parse(champ["program"]) == Program.load(tmp_path / "a" / "champion.json")
    assert {"perceptrons", "arena", "settings", "fitness", "hits", "collisions"} <= set(champ)
    assert len(history(tmp_path / "a")) == SMALL.generations


def test_dask_local_cluster_gives_the_same_champion(tmp_path):
    distributed = pytest.importorskip("distributed")
    ref = run(SMALL, ARENA, DET, tmp_path / "ref", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        got = run(SMALL, ARENA, DET, tmp_path / "dask", scheduler=cluster.scheduler_address,
                  progress=False)
    assert got["program"] == ref["program"] and got["fitness"] == ref["fitness"]
    assert history(tmp_path / "ref") == history(tmp_path / "dask")


def test_resume_ends_where_an_uninterrupted_run_ends(tmp_path):
    full = run(SMALL, ARENA, DET, tmp_path / "full", workers=1, progress=False)
    resumed = resumed_after_one_generation(SMALL, ARENA, DET, tmp_path / "cut")
    assert resumed["program"] == full["program"] and resumed["fitness"] == full["fitness"]
    assert history(tmp_path / "full") == history(tmp_path / "cut")


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                          capture_output=True, text=True, **kw)


def _one_line_error(proc, *words):
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    for w in words:
        assert w in proc.stderr, proc.stderr


TINY = Settings(population=6, generations=3, steps=60, seed=4)
# the paper's setting (the CLI's default varies lamps and robots: tests/evolve/test_transfer.py)
TINY_ARGS = ["--population", 6, "--steps", 60, "--seed", 4, "--workers", 1, "--quiet",
             "--vary", "none"]


def test_resume_takes_its_settings_from_the_checkpoint_and_extends(tmp_path):
    d = tmp_path / "quick"
    assert _cli("evolve", *TINY_ARGS, "--generations", 2, "--out", d).returncode == 0
    # options that agree with the checkpoint are no contradiction
    longer = _cli("evolve", "--resume", d, "--quiet", "--generations", 3, "--seed", 4,
                  "--arena", "paper")
    assert longer.returncode == 0, longer.stderr
    ref = run(TINY, ARENA, DET, tmp_path / "ref", progress=False)
    assert _outputs(d) == _outputs(tmp_path / "ref")   # the outputs are those of the longer run
    assert json.loads((d / "champion.json").read_text())["program"] == ref["program"]


@pytest.fixture(scope="module")
def two_generations(tmp_path_factory):
    d = tmp_path_factory.mktemp("evolve") / "two"
    run(replace(TINY, generations=2), ARENA, DET, d, progress=False)
    return d


def test_resume_refuses_contradicting_options_in_one_line(tmp_path, two_generations):
    d = tmp_path / "r"
    shutil.copytree(two_generations, d)
    _one_line_error(_cli("evolve", "--resume", d, "--seed", 5, "--steps", 60), "--seed 5", "has 4")
    _one_line_error(_cli("evolve", "--resume", d, "--arena", "office"), "--arena office")
    _one_line_error(_cli("evolve", "--resume", d, "--generations", 1), "--generations 1",
                    "already done 2")
    _one_line_error(_cli("evolve", "--resume", d, "--out", tmp_path / "x"), "--out")
    _one_line_error(_cli("evolve", "--resume", tmp_path / "none"), "No such file")
    early = tmp_path / "early"     # killed before its first checkpoint: only a temporary
    early.mkdir()
    (early / ".checkpoint.tmp99.json").write_text('{"form')
    _one_line_error(_cli("evolve", "--resume", early), "nothing to resume", "--out")
    run(replace(TINY, generations=1), ARENA, DET, early, progress=False)   # ... so it starts again
    assert not list(early.glob(".*"))
    _one_line_error(_cli("evolve", *TINY_ARGS, "--out", d), "--resume")   # never overwritten
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    _one_line_error(_cli("evolve", *TINY_ARGS, "--out", tmp_path / "full"), "not empty")
    with pytest.raises(InputError, match="seed"):
        Evolution(replace(TINY, seed=8), ARENA, DET, d).resume()


@pytest.mark.parametrize("edit, words", [
    (lambda text: text[: len(text) // 2], ["not valid JSON"]),
    (lambda text: text.replace('"population": 6', '"population": "6"'),
     ["settings.population", "integer"]),
    (lambda text: text.replace('"population": 6', '"population": 1'), ["settings.population"]),
    (lambda text: text.replace('"best_score": ', '"best_scorz": ', 1), ["history[0].best_score"]),
    (lambda text: text.replace('"next_generation": 2', '"next_generation": 5'), ["next_generation"]),
    (lambda text: text.replace('"history": [', '"history": 5, "was": [', 1), ["history"]),
    (lambda text: text.replace('"settings": {', '"settings": {"colour": 1, ', 1), ["settings.colour"]),
    (lambda text: re.sub(r'("population": \[\s*")', r"\1(XX) ", text, count=1), ["XX"]),
])
def test_a_torn_or_edited_checkpoint_is_one_line(tmp_path, two_generations, edit, words):
    d = tmp_path / "r"
    shutil.copytree(two_generations, d)
    path = d / "checkpoint.json"
    text = json.dumps(json.loads(path.read_text()), indent=1).replace('":', '": ')
    text = text.replace('":  ', '": ')
    edited = edit(text)
    assert edited != text
    path.write_text(edited)
    _one_line_error(_cli("evolve", "--resume", d, "--quiet"), "checkpoint.json", *words)


def _outputs(d):
    """Everything a run leaves in its folder, without wall-clock fields (a generation's seconds,
    and the log times of evolution.mcap derived from them)."""
    from khepera_s2r.logbook.reader import read_log

    def untimed(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
    ckpt = json.loads((d / "checkpoint.json").read_text())
    ckpt["history"] = untimed(ckpt["history"])
    log = read_log(d / "evolution.mcap")
    steps = [{k: v for k, v in s.items() if k != "t_ns"} for s in log.steps]
    pictures = {p: (d / p).read_bytes() for p in ("fitness.png", "hits_collisions.png",
                                                  "trajectory.png")}
    return {"files": sorted(p.name for p in d.iterdir()), "checkpoint": ckpt, "history": history(d),
            "champion": (d / "champion.json").read_bytes(), "pictures": pictures,
            "log": (log.truncated, untimed(log.generations), steps, log.message_counts)}


# A CLI process that SIGKILLs itself at the nth rename onto a given file: "torn" first cuts the
# temporary in half (a kill in mid-write), "whole" kills with the temporary complete (before the
# rename). The file system sees exactly what a kill -9 at that moment leaves.
KILLER = """
import os, signal, sys
from pathlib import Path
target, nth, how = sys.argv[1], int(sys.argv[2]), sys.argv[3]
real, seen = os.replace, [0]
def replace(src, dst):
    if Path(dst).name == target:
        seen[0] += 1
        if seen[0] == nth:
            if how == "torn":
                os.truncate(src, os.path.getsize(src) // 2)
            os.kill(os.getpid(), signal.SIGKILL)
    return real(src, dst)
os.replace = replace
from khepera_s2r.cli import main
sys.exit(main(sys.argv[4:]))
"""


def test_kill_9_at_any_write_resumes_to_the_same_end(tmp_path):
    ref = tmp_path / "ref"
    run(TINY, ARENA, DET, ref, progress=False)
    d = tmp_path / "killed"
    first = ["evolve", *TINY_ARGS, "--generations", 3, "--out", d]
    again = ["evolve", "--resume", d, "--quiet", "--workers", 1]
    # one run killed again and again, each time at another moment, each time resumed
    for argv, target, nth, how in [
            (first, "checkpoint.json", 2, "torn"),     # writing generation 0's checkpoint
            (again, "checkpoint.json", 2, "whole"),    # generation 1's, before the rename
            (again, "history.csv", 2, "whole"),        # checkpoint ahead of history.csv
            (again, "champion.json", 1, "torn"),       # the evolution is done: the outputs
            (again, "trajectory.png", 1, "whole"),
            (again, "evolution.mcap", 1, "torn")]:
        proc = subprocess.run([sys.executable, "-c", KILLER, target, str(nth), how, *map(str, argv)],
                              capture_output=True, text=True)
        assert proc.returncode == -signal.SIGKILL, proc.stderr
        assert list(d.glob(".*.tmp*")), "the kill should leave its temporary behind"
    last = _cli(*again)
    assert last.returncode == 0, last.stderr
    assert _outputs(d) == _outputs(ref)


def _done(d) -> int:
    """Generations in the checkpoint, -1 before there is one (it is replaced whole, so never
    read half-written)."""
    try:
        return json.loads((d / "checkpoint.json").read_text())["next_generation"]
    except FileNotFoundError:
        return -1


def test_kill_9_from_outside_at_several_moments(tmp_path):
    ref = tmp_path / "ref"
    run(TINY, ARENA, DET, ref, progress=False)
    d = tmp_path / "killed"
    argv = ["evolve", *TINY_ARGS, "--generations", 3, "--out", d, "--workers", 2]
    for wait_for, delay in ((1, 0.0), (0, 0.0), (0, 0.15), (0, 0.3)):
        proc = subprocess.Popen([sys.executable, "-m", "khepera_s2r.cli", *map(str, argv)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        while proc.poll() is None and _done(d) < wait_for:   # 1: the workers are busy
            time.sleep(0.005)
        time.sleep(delay)
        proc.kill()
        # the kill ended it, in the middle of the run
        assert proc.wait() == -signal.SIGKILL
        assert _done(d) < 3 and not (d / "champion.json").exists()
        # its pool's workers end with it (they would otherwise wait for work forever)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("worker processes outlived the killed run")
        argv = ["evolve", "--resume", d, "--quiet", "--workers", 1]
    last = _cli(*argv)
    assert last.returncode == 0, last.stderr
    assert _outputs(d) == _outputs(ref)


def test_evolve_cli_runs_and_simulate_replays_the_champion(tmp_path):
    out = tmp_path / "cli"
    proc = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "evolve", "--population", "8",
                           "--generations", "2", "--steps", "100", "--workers", "1", "--quiet",
                           "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    sim = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "simulate", str(out / "champion.json"),
                          "--steps", "100", "--json"], capture_output=True, text=True)
    assert sim.returncode == 0, sim.stderr
    assert {"fitness", "hits", "collisions"} <= set(json.loads(sim.stdout))


def test_an_extended_run_names_whose_life_its_champion_line_scores(tmp_path):
    """README Workflow 1's quick run in the paper's setting (``--vary none``), extended to 25
    generations: generation 24's one start is one from which no program finds a lamp, so its best
    (the elite kept from generation 19) scores 0 hits there; the line says so, and the held-out
    trials, the champion's measure, are unchanged."""
    out = tmp_path / "quick"
    first = _cli("evolve", "--population", 10, "--steps", 200, "--generations", 20, "--seed", 4,
                 "--workers", 1, "--quiet", "--vary", "none", "--out", out)
    assert first.returncode == 0, first.stderr
    more = _cli("evolve", "--resume", out, "--generations", 25, "--quiet")
    assert more.returncode == 0, more.stderr
    line = more.stdout.splitlines()[0]
    assert line == ("champion (the best of generation 24; in that generation's life: fitness "
                    "1.0000, 0 hits, 0 collisions):")
    last = list(csv.DictReader(open(out / "history.csv")))[-1]
    assert last["generation"] == "24" and float(last["mean_hits"]) == 0   # nobody hit there
    assert more.stdout.splitlines()[1:3] == first.stdout.splitlines()[1:3]   # same program, held-out


def test_a_checkpoint_from_before_the_score_was_named_resumes_the_same(tmp_path, two_generations):
    # Until 2026-12-22 the history's score was written as mean_hits and best_hits.
    old, new = tmp_path / "old", tmp_path / "new"
    for d in (old, new):
        shutil.copytree(two_generations, d)
    ck = old / "checkpoint.json"
    assert '"mean_score"' in ck.read_text()
    ck.write_text(ck.read_text().replace('"mean_score"', '"mean_hits"').replace('"best_score"', '"best_hits"'))
    got = [run(replace(TINY, generations=3), ARENA, DET, d, resume=True, progress=False)["program"]
           for d in (old, new)]
    assert got[0] == got[1]

    def timeless(d):   # the history and the population, but for the seconds each generation took
        data = json.loads((d / "checkpoint.json").read_text())
        drop = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
        return drop(csv.DictReader(open(d / "history.csv"))), data["population"], drop(data["history"])

    assert timeless(old) == timeless(new) and "mean_hits" in timeless(old)[0][0]


# ---- --vary robot: every life a robot of its own from the envelope ----------------------------

ROBOT_WIDTHS = {f"envelope_{k}": v for k, v in load_envelope()._asdict().items()}
ROBOT = replace(SMALL, vary="robot", **ROBOT_WIDTHS)


def test_varied_robots_give_the_same_champion_with_any_workers_and_after_a_resume(tmp_path):
    a = run(ROBOT, ARENA, DET, tmp_path / "a", workers=1, progress=False)
    b = run(ROBOT, ARENA, DET, tmp_path / "b", workers=2, progress=False)
    c = resumed_after_one_generation(ROBOT, ARENA, DET, tmp_path / "c")
    assert a["program"] == b["program"] == c["program"] and a["fitness"] == b["fitness"] == c["fitness"]
    assert history(tmp_path / "a") == history(tmp_path / "b") == history(tmp_path / "c")
    plain = run(SMALL, ARENA, DET, tmp_path / "plain", workers=1, progress=False)
    assert history(tmp_path / "a") != history(tmp_path / "plain")   # the robots did differ
    # what it was evolved and chosen under is in champion.json
    assert a["settings"]["vary"] == "robot" and a["settings"]["envelope_proximity_gain"] == 0.3
    assert a["validation"]["trials"] == 20 and "robots" in a["held_out"]
    assert "layouts" not in a["held_out"] and plain.get("validation") is None


def test_vary_robot_mistakes_are_one_line(tmp_path):
    out = tmp_path / "run"
    _one_line_error(_cli("evolve", "--vary", "robots", "--out", out), "--vary", "'robots'")
    _one_line_error(_cli("evolve", "--vary", "lamps", "--envelope", HARDWARE / "envelope.toml",
                         "--out", out), "--envelope", "--vary robot")
    _one_line_error(_cli("assess", PROGRAMS / "avoider.sexp", "--vary",
                         "lamps,robot", "--task", "avoid"), "--vary", "lamp task")
    assert not out.exists()
    with pytest.raises(InputError, match="varies something"):
        replace(SMALL, vary="robot")
    with pytest.raises(InputError, match="only with --vary robot"):
        replace(ROBOT, vary="lamps")
    assert vary_option("robot, lamps") == "lamps,robot" and vary_option("none") == "none"


def test_resume_keeps_its_envelope_and_refuses_another(tmp_path):
    d = tmp_path / "r"
    assert _cli("evolve", *TINY_ARGS, "--vary", "robot", "--generations", 2, "--out", d).returncode == 0
    wider = tmp_path / "wider.toml"
    wider.write_text((HARDWARE / "envelope.toml").read_text().replace("speed = 0.08", "speed = 0.2"))
    _one_line_error(_cli("evolve", "--resume", d, "--envelope", wider), "--envelope-speed 0.2",
                    "has 0.08")
    done = _cli("evolve", "--resume", d, "--generations", 3, "--quiet")
    assert done.returncode == 0, done.stderr
    ref = run(replace(TINY, vary="robot", **ROBOT_WIDTHS), ARENA, DET, tmp_path / "ref", progress=False)
    assert json.loads((d / "champion.json").read_text())["program"] == ref["program"]
    assert history(d) == history(tmp_path / "ref")


def test_assess_lives_each_held_out_life_on_a_robot_of_its_own(cli):
    shuttle = PROGRAMS / "light_shuttle.sexp"
    args = (shuttle, "--trials", 4, "--steps", 300, "--random", 3, "--workers", 1, "--json")
    varied, plain = (json.loads(cli("assess", *args, *more).stdout) for more in
                     (("--vary", "robot"), ()))
    assert varied["robots"].startswith("each life's own") and plain["robots"] == "the profile's"
    got = assess([Program.load(shuttle)], DET, ARENA, 300, 0, 4, envelope=load_envelope())
    assert varied["rows"][0]["hits"] == got["score"][0].tolist()
    assert varied["rows"][0]["collisions"] == got["collisions"][0].tolist()
    assert (varied["rows"][0]["hits"], varied["rows"][0]["collisions"]) != \
        (plain["rows"][0]["hits"], plain["rows"][0]["collisions"])


def test_dynamic_validation_lives_join_the_champions_choice(tmp_path):
    s = replace(SMALL, validate_dynamic=2)
    champ = run(s, ARENA, DET, tmp_path / "a", workers=1, progress=False)
    evo = Evolution(s, ARENA, DET, tmp_path / "a")
    evo.resume()
    cands = [p for p, _ in evo.candidates()]
    lives = validation_lives(s.seed, ARENA, layouts=False)
    kin = assess(cands, DET, ARENA, s.steps, s.seed, lives=lives)
    f_kin = fitness(kin["collisions"], kin["score"], s.steps)
    short = np.argsort(f_kin.mean(axis=1), kind="stable")[:SHORTLIST]   # the best three
    assert len(cands) > SHORTLIST
    dyn = assess([cands[k] for k in short], DET, ARENA, s.steps, s.seed, lives=lives[:2],
                 mode="dynamic")
    f = np.concatenate([f_kin[short], fitness(dyn["collisions"], dyn["score"], s.steps)],
                       axis=1).mean(axis=1)
    assert champ["program"] == str(cands[short[int(np.argmin(f))]])
    v = champ["validation"]
    assert v["dynamic_trials"] == 2 and v["shortlist"] == short.tolist()
    assert v["shortlist_dynamic_mean_hits"] == dyn["score"].mean(axis=1).round(3).tolist()
    assert v["fitness"] == pytest.approx(f.min())
    with pytest.raises(InputError, match="validate-dynamic"):
        replace(SMALL, validate_dynamic=21)


def test_an_avoid_run_on_varied_robots_is_chosen_by_its_own_fitness(tmp_path):
    r = _cli("evolve", *TINY_ARGS, "--generations", 3, "--task", "avoid", "--vary", "robot",
             "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    champ = json.loads((tmp_path / "a" / "champion.json").read_text())
    v = champ["validation"]
    assert "mean cells" in r.stdout and champ["cells"] == v["mean_cells"]
    evo = Evolution(replace(TINY, task="avoid", vary="robot", **ROBOT_WIDTHS), ARENA, DET, tmp_path / "a")
    evo.resume()
    got = assess([p for p, _ in evo.candidates()], DET, ARENA, TINY.steps, TINY.seed, task="avoid",
                 lives=validation_lives(TINY.seed, ARENA, layouts=False), envelope=load_envelope())
    cells = 100   # the avoid task's grid on the paper arena: 10 cm cells (tasks.CELL_M)
    f = ((2 * got["collisions"] + cells - got["score"]) / cells).mean(axis=1)
    assert v["fitness"] == pytest.approx(f.min())
