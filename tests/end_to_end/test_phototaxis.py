"""Phototaxis: evolution over random lamp layouts (--vary lamps, --trials), champion selection on
validation layouts, and the tools that tell a light seeker from a wall follower (--silence, first
hit, distance over time)."""

import json
from pathlib import Path

import numpy as np
import pytest

from evolutions import three_ways
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.evolve.assess import assessment, distance_plot
from khepera_s2r.evolve.fitness import Life, evaluate, fitness
from khepera_s2r.evolve.lives import (LAYOUT_APART_M, LAYOUT_WALL_M, OPEN_START_M, OPEN_WALL_M,
                                      VALIDATION_TRIALS, assess, generation_lives, held_out_lives,
                                      lamp_layout, validation_lives)
from khepera_s2r.evolve.loop import Evolution
from khepera_s2r.evolve.settings import Settings
from khepera_s2r.jobs.evolution import run
from khepera_s2r.seeding import child
from khepera_s2r.sim.arena import load_arena

ARENA = load_arena("paper")
PROGRAMS = Path(__file__).resolve().parents[2] / "khepera_s2r" / "control" / "programs"
DET = load_detectors()
VARY = Settings(population=10, generations=3, steps=100, seed=5, vary="lamps", trials=2)


def _wall_gap(arena, x, y):
    return min(x, y, arena.width_m - x, arena.height_m - y)


def test_layouts_keep_their_distances_and_come_from_their_stream():
    root = np.random.SeedSequence(3)
    xs = []
    for k in range(200):
        room = lamp_layout(ARENA, child(root, k))
        (a, b) = [(lp.x_m, lp.y_m) for lp in room.lamps]
        assert min(_wall_gap(room, *a), _wall_gap(room, *b)) >= LAYOUT_WALL_M
        assert np.hypot(a[0] - b[0], a[1] - b[1]) >= LAYOUT_APART_M
        assert [(lp.intensity, lp.radius_m, lp.on) for lp in room.lamps] == \
            [(lp.intensity, lp.radius_m, lp.on) for lp in ARENA.lamps]
        xs += [a[0], b[0]]
        assert room == lamp_layout(ARENA, child(root, k))   # same stream, same layout
    # spread over the whole arena, the open middle included
    assert min(xs) < 0.2 and max(xs) > 0.8 and sum(0.4 < x < 0.6 for x in xs) > 40


def test_generation_lives_share_a_layout_per_trial_and_vary_between_generations():
    lives = generation_lives(VARY, ARENA, 0)
    assert len(lives) == 2 and len(lives[0][2]) == VARY.population
    assert lives[0][0].lamps != lives[1][0].lamps
    assert generation_lives(VARY, ARENA, 1)[0][0].lamps != lives[0][0].lamps
    # a fixed-arena run keeps the paper's streams and arena
    fixed = generation_lives(Settings(population=10, seed=5), ARENA, 4)
    assert len(fixed) == 1 and fixed[0][0] == ARENA
    # three disjoint sets: evolution, validation, held-out test in the open
    val = {r.lamps for r, _, _ in validation_lives(5, ARENA)}
    test = held_out_lives(5, ARENA, 20, "lamps")
    evo = {generation_lives(VARY, ARENA, g)[k][0].lamps for g in range(20) for k in range(2)}
    assert not (val & evo) and not ({r.lamps for r, _, _ in test} & (val | evo))
    for room, pose, _ in test:
        for lp in room.lamps:
            assert _wall_gap(room, lp.x_m, lp.y_m) >= OPEN_WALL_M
            assert np.hypot(lp.x_m - pose[0], lp.y_m - pose[1]) >= OPEN_START_M


def test_vary_lamps_same_with_one_or_two_workers_and_after_resume(tmp_path):
    a = three_ways(VARY, ARENA, DET, tmp_path)
    # the champion was chosen on validation layouts and tested on a third set
    assert a["validation"]["trials"] == 20 and 1 <= a["validation"]["candidates"] <= 10
    assert a["hits"] == a["validation"]["mean_hits"]
    assert a["held_out"]["trials"] == 20 and "layouts" in a["held_out"]
    assert a["settings"]["vary"] == "lamps" and a["settings"]["trials"] == 2
    for name in ("fitness.png", "hits_collisions.png", "trajectory.png", "evolution.mcap"):
        assert (tmp_path / "a" / name).stat().st_size > 0


def test_the_validation_score_is_the_best_candidates(tmp_path):
    evo = Evolution(VARY, ARENA, DET, tmp_path)
    evo.start()
    while not evo.done():
        evo.step()
    cands = [p for p, _ in evo.candidates()]
    assert len(set(cands)) == len(cands) and str(cands[0]) == evo.history[-1].best_program
    champ, det, val = evo.select()
    assert det is DET
    # the champion is the candidate of the lowest mean fitness on the validation layouts
    s = evo.settings
    again = assess(cands, DET, ARENA, s.steps, s.seed, VALIDATION_TRIALS, s.period_s,
                   lives=validation_lives(s.seed, ARENA))
    f = fitness(again["collisions"], again["score"], s.steps).mean(axis=1)
    best = int(np.argmin(f))
    assert champ == cands[best] and val["fitness"] == f[best] == f.min()
    assert val["mean_hits"] == again["score"][best].mean()
    assert val["candidate_mean_hits"] == again["score"].mean(axis=1).round(3).tolist()


def test_silenced_targets_make_an_itx_program_its_else_leaf():
    """A program of only ITx nodes with its target detectors silenced lives exactly the life of
    its else-leaf; unsilenced it lives another one."""
    itx = Program.parse("(ITF MF (ITL TL (ITB RM (ITR ST TR))))")
    leaf = Program.parse("TR")
    life = Life(ARENA, 400)
    pose = np.array([0.3, 0.7, -30.0])   # facing the lamp at (0.15, 0.85)
    seeds = [np.random.SeedSequence(1)] * 2
    quiet = evaluate([itx, leaf], DET.silenced("target"), life, pose, seeds, record=(0, 1))
    loud = evaluate([itx, leaf], DET, life, pose, seeds, record=(0, 1))
    assert np.array_equal(quiet.paths[0], loud.paths[1])
    assert not np.array_equal(loud.paths[0], loud.paths[1])
    obstacle = DET.silenced("obstacle")
    assert np.isinf(obstacle.thresholds[:4]).all() and np.isfinite(obstacle.thresholds[4:]).all()


def test_assess_rows_first_hit_and_distance_plot(tmp_path):
    shuttle = Program.load(PROGRAMS / "light_shuttle.sexp")
    res = assessment([shuttle], ["shuttle"], DET, ARENA, 600, 0, trials=3, n_random=2,
                     vary="lamps", silence=("target", "obstacle"))
    names = [r["name"] for r in res["rows"]]
    assert names == ["shuttle", "shuttle (target silenced)", "shuttle (obstacle silenced)",
                     "2 random programs"]
    row = res["rows"][0]
    assert res["far_starts"] == 3 and row["mean_hits"] > 0
    first = row["median_first_hit_s"]
    assert 0 < first < 60
    curve = np.array(res["distance_curves"]["shuttle"])
    assert len(curve) == 601 and curve[0] >= OPEN_START_M and curve.min() < 0.1
    assert res["rows"][1]["mean_hits"] < row["mean_hits"]
    (png,) = distance_plot(res, tmp_path)
    assert Path(png) == tmp_path / "distance.png" and Path(png).stat().st_size > 0


@pytest.mark.parametrize("args", [("evolve", "--vary", "walls"), ("evolve", "--trials", "0"),
                                  ("assess", "PROG", "--silence", "nothing"),
                                  ("assess", "PROG", "--vary", "walls"),
                                  ("assess", "PROG", "--trials", "0")])
def test_bad_values_get_one_line_and_exit_2(args, cli, tmp_path):
    prog = tmp_path / "p.sexp"
    prog.write_text("MF\n")
    args = [str(prog) if a == "PROG" else a for a in args]
    proc = cli(*args, "--out" if args[0] == "evolve" else "--random", tmp_path / "o" if args[0] == "evolve" else 0)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


# ---- paper scale (slow): the README's phototaxis tables ------------------------------------------
# `khepera-s2r evolve --vary lamps --seed 0` and `khepera-s2r evolve --seed 0` (defaults: 100 x 100 x
# 2000; the session's `lamps_run` and `paper_run`), then `assess` as in the README. The runs are
# deterministic: the figures are held as the README prints them (`Figures`; off its kind of
# machine within TOL hits and 5 s to the first hit).
TOL = 0.5
WALL_FOLLOWER = Path(__file__).resolve().parents[1] / "data" / "wall-follower.sexp"
OWN_PERCEPTRONS = Path(__file__).resolve().parents[1] / "data" / "champion-perceptrons.json"
# README "Measured": per program, on the 20 held-out layouts in the open (mean hits, target
# detectors silenced, obstacle detectors silenced, mean collisions, median first hit in s)
README_OPEN = {"vary": (15.15, 0.10, 0.55, 5.75, 11.3), "shuttle": (12.75, 0.80, 1.00, 0.00, 6.7),
               "seeker": (1.00, 0.80, 1.00, 0.00, 6.7), "fixed": (15.10, 0.00, 15.10, 5.15, 10.5),
               "wall follower": (1.15, 1.05, 0.10, 18.40, 110.8)}
README_RANDOM_OPEN = (0.10, 2.80, 11.56)   # mean hits, the best's, mean collisions
README_PAPER = {"vary": 7.20, "vary (target silenced)": 8.05, "fixed": 10.05}
README_VARY = {"depth": 10, "size": 101, "validation candidates": 10, "validation mean hits": 14.00}


@pytest.mark.slow
def test_paper_scale_vary_lamps_champion_seeks_the_light(lamps_run, paper_run, figures):
    champs = {name: json.loads((run_dir / "champion.json").read_text())
              for name, run_dir in (("vary", lamps_run), ("fixed", paper_run))}
    assert champs["vary"]["settings"]["vary"] == "lamps" and champs["fixed"]["settings"]["vary"] == "none"
    progs = [Program.parse(champs["vary"]["program"]), Program.parse(champs["fixed"]["program"]),
             Program.load(PROGRAMS / "light_shuttle.sexp"), Program.load(PROGRAMS / "light_seeker.sexp")]
    names = ["vary", "fixed", "shuttle", "seeker"]
    opened = assessment(progs, names, DET, ARENA, 2000, 0, 20, 100, 2, vary="lamps",
                        silence=("target", "obstacle"))
    own = assessment([Program.load(WALL_FOLLOWER)], ["wall follower"], load_detectors(OWN_PERCEPTRONS),
                     ARENA, 2000, 0, 20, 0, 2, vary="lamps", silence=("target", "obstacle"))
    paper = assessment(progs[:2], names[:2], DET, ARENA, 2000, 0, 20, 0, 2, silence=("target",))
    rows = {r["name"]: r for r in opened["rows"] + own["rows"]}
    for name, printed in README_OPEN.items():
        for what, key, figure in zip(("mean hits", "target silenced", "obstacle silenced"),
                                     (name, f"{name} (target silenced)", f"{name} (obstacle silenced)"),
                                     printed):
            figures.check(f"open, {name}, {what}", rows[key]["mean_hits"], figure, TOL)
        figures.check(f"open, {name}, mean collisions", rows[name]["mean_collisions"], printed[3], TOL)
        figures.check(f"open, {name}, median first hit", rows[name]["median_first_hit_s"], printed[4],
                      5, ".1f")
    rand = rows["100 random programs"]
    for what, got, figure, tol in zip(("mean hits", "the best's", "mean collisions"),
                                      (rand["mean_hits"], rand["best_random_mean_hits"],
                                       rand["mean_collisions"]), README_RANDOM_OPEN, (0.1, 1, 1)):
        figures.check(f"open, 100 random programs, {what}", got, figure, tol)
    p = {r["name"]: r["mean_hits"] for r in paper["rows"]}
    for name, figure in README_PAPER.items():
        figures.check(f"paper arena, {name}", p[name], figure, TOL)
    vary = champs["vary"]
    for what, got in (("depth", vary["depth"]), ("size", vary["size"]),
                      ("validation candidates", vary["validation"]["candidates"])):
        figures.check(f"vary's champion, {what}", got, README_VARY[what], 0, "d")
    figures.check("vary's champion, validation mean hits", vary["validation"]["mean_hits"],
                  README_VARY["validation mean hits"], TOL)
    # the bar: >= 8 hits, the hand-written seekers within the noise, 10x random,
    # <= 30 % with its target detectors silenced, >= 6 in the paper arena, first hit <= 60 s
    hits = {k: v["mean_hits"] for k, v in rows.items()}
    noise = 2 * np.std(rows["shuttle"]["hits"]) / np.sqrt(20)
    assert hits["vary"] >= 8 and hits["vary"] >= max(hits["shuttle"], hits["seeker"]) - noise
    assert hits["vary"] >= 10 * rand["mean_hits"]
    assert hits["vary (target silenced)"] <= 0.3 * hits["vary"]
    assert rows["vary"]["median_first_hit_s"] <= 60 and p["vary"] >= 6
    curve = np.array(opened["distance_curves"]["vary"])   # Figure 8: 0.45 m at the start, then 0.18
    assert curve[0] >= 0.4 and curve[500:].mean() < 0.5 * curve[0]
    assert vary["held_out"]["mean_hits"] == pytest.approx(hits["vary"])   # champion.json's test score
    figures.done()


def test_assess_batches_the_trials_of_one_arena_bit_for_bit():
    from khepera_s2r.evolve.lives import assess, held_out_trials
    progs = [Program.load(PROGRAMS / "light_seeker.sexp"), Program.parse("(IOF TL MF)")]
    got = assess(progs, DET, ARENA, 150, 2, trials=3, track=True)
    for k, (pose, ss) in enumerate(held_out_trials(2, ARENA, 3)):
        one = evaluate(progs, DET, Life(ARENA, 150), pose, [ss, ss], track=True)
        assert list(got["score"][:, k]) == list(one.score)
        assert list(got["collisions"][:, k]) == list(one.collisions)
        assert np.array_equal(got["distance"][:, k], one.distance)
