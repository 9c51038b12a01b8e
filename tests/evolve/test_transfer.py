"""The reality gap, seen: ``assess --transfer`` (the same held-out lives in the kinematic mode, the
dynamic mode and at the deploy plan's period), ``assess --mode/--period``, and ``evolve --period``
(the period a slow link will run, recorded in the checkpoint and champion.json)."""

import json
from pathlib import Path

import numpy as np
import pytest

from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.evolve.fitness import Life, evaluate
from khepera_s2r.evolve.lives import held_out_lives
from khepera_s2r.evolve.settings import Settings
from khepera_s2r.jobs.evolve import TRANSFER_DEFAULT, cli_defaults, plan
from khepera_s2r.jobs.simulate import simulate
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.envelope import Envelope, load_envelope

PROGRAMS = Path(__file__).resolve().parents[2] / "khepera_s2r" / "control" / "programs"
SHUTTLE, SEEKER = PROGRAMS / "light_shuttle.sexp", PROGRAMS / "light_seeker.sexp"
TINY = ("--steps", 60, "--trials", 3, "--vary", "lamps", "--workers", 1, "--json")


def _json(proc) -> dict:
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _counts(rows) -> list:
    return [(r["hits"], r["collisions"]) for r in rows]


def test_transfer_columns_are_plain_assess_in_each_world_bit_for_bit(cli):
    """Kinematic: plain ``assess`` (random programs beside change nothing); dynamic: ``assess
    --mode dynamic``; the deploy column: ``assess --period 0.15`` for the same 6 s (40 steps)."""
    t = _json(cli("assess", SHUTTLE, SEEKER, "--transfer", *TINY))
    own = "the profile's"
    assert t["worlds"] == {"kinematic": {"mode": "kinematic", "period_s": 0.1, "steps": 60, "robots": own},
                           "dynamic": {"mode": "dynamic", "period_s": 0.1, "steps": 60, "robots": own},
                           "deploy_period": {"mode": "kinematic", "period_s": 0.15, "steps": 40,
                                             "robots": own}}
    plain = _json(cli("assess", SHUTTLE, SEEKER, "--random", 2, *TINY))
    assert plain["rows"][-1]["program"] is None   # the random programs' row
    assert [(r["kinematic"]["hits"], r["kinematic"]["collisions"]) for r in t["rows"]] \
        == _counts(plain["rows"][:2])
    dyn = _json(cli("assess", SHUTTLE, SEEKER, "--mode", "dynamic", *TINY))
    assert len(dyn["rows"]) == 2   # no random programs by default in the dynamic mode
    assert [(r["dynamic"]["hits"], r["dynamic"]["collisions"]) for r in t["rows"]] == _counts(dyn["rows"])
    slow = _json(cli("assess", SHUTTLE, SEEKER, "--period", 0.15, "--random", 0,
                     *[a if a != 60 else 40 for a in TINY]))
    assert [(r["deploy_period"]["hits"], r["deploy_period"]["collisions"]) for r in t["rows"]] \
        == _counts(slow["rows"])
    for r in t["rows"]:
        k, d = r["kinematic"], r["dynamic"]
        want = None if not k["mean_hits"] else d["mean_hits"] / k["mean_hits"]
        assert d["hits_ratio"] == want


def test_with_vary_robot_a_fourth_column_is_assess_vary_robot_on_the_same_lives(cli):
    drawn_args = tuple("lamps,robot" if a == "lamps" else a for a in TINY)
    t = _json(cli("assess", SHUTTLE, SEEKER, "--transfer", *drawn_args))
    assert t["worlds"]["robots"]["robots"].startswith("each life's own, from the envelope speed 0.08")
    assert t["worlds"]["kinematic"]["robots"] == "the profile's"
    drawn = _json(cli("assess", SHUTTLE, SEEKER, "--random", 0, *drawn_args))
    assert [(r["robots"]["hits"], r["robots"]["collisions"]) for r in t["rows"]] == _counts(drawn["rows"])
    plain = _json(cli("assess", SHUTTLE, SEEKER, "--transfer", *TINY))
    for r, p in zip(t["rows"], plain["rows"]):   # the other worlds stay the profile's robot's
        assert all(r[k] == p[k] for k in ("kinematic", "dynamic", "deploy_period"))
    text = cli("assess", SHUTTLE, SEEKER, "--transfer", *drawn_args[:-1]).stdout
    assert "robots from the envelope" in text.splitlines()[1]
    assert len(text.splitlines()[3].split("|")) == 4


def test_transfer_text_is_one_row_per_program(cli):
    r = cli("assess", SHUTTLE, SEEKER, "--transfer", *TINY[:-1])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert "3 held-out lives of 6 s" in lines[0] and "0.15 s, 9600-baud plan" in lines[1]
    assert len(lines) == 5 and lines[3].startswith("...") and lines[3].count("|") == 2


def test_a_dynamic_assessment_lives_what_simulate_lives():
    """``evaluate`` in the dynamic mode, one robot per Bullet world: ``simulate --mode dynamic``
    from the same start with the same life seed, bit for bit (two robots at once, as a batch)."""
    arena, det = load_arena("paper"), load_detectors()
    prog = Program.load(SHUTTLE)
    lives = held_out_lives(0, arena, 2, "lamps")
    res = evaluate([prog, prog], det, Life(lives[0][0], 80, mode="dynamic"),
                   np.array([lives[0][1], lives[0][1]]), [lives[0][2], lives[0][2]], record=(1,))
    one = simulate(prog, det, lives[0][0], lives[0][1], lives[0][2], 80, mode="dynamic")
    assert res.score.tolist() == [one["hits"]] * 2 and res.collisions.tolist() == [one["collisions"]] * 2
    assert np.array_equal(res.paths[1][:, :2], one["path"][:, :2])


@pytest.mark.parametrize("args", [("--transfer", "--mode", "dynamic"), ("--transfer", "--random", 3),
                                  ("--transfer", "--silence", "target"), ("--mode", "bullet"),
                                  ("--period", "-0.1"), ("--transfer", "--period", "nan")])
def test_bad_assess_values_are_one_line_and_exit_2(cli, args):
    r = cli("assess", SEEKER, "--steps", 5, "--trials", 1, *args)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


# ---- evolve --period -----------------------------------------------------------------------------

EVOLVE = ("evolve", "--population", 4, "--generations", 2, "--steps", 20, "--workers", 1, "--quiet")


def test_evolve_period_is_recorded_and_the_default_keeps_its_bits(cli, tmp_path):
    runs = {}
    for name, extra in (("default", ()), ("0.1", ("--period", 0.1)), ("0.15", ("--period", 0.15))):
        r = cli(*EVOLVE, "--out", tmp_path / name, *extra)
        assert r.returncode == 0, r.stderr
        runs[name] = [json.loads((tmp_path / name / f).read_text())
                      for f in ("checkpoint.json", "champion.json")]
        for row in runs[name][0]["history"]:
            del row["seconds"]   # wall time
    assert runs["default"] == runs["0.1"]   # --period 0.1 is the default, bit for bit
    check, champ = runs["0.15"]
    assert check["settings"]["period_s"] == champ["settings"]["period_s"] == 0.15
    assert runs["default"][1]["settings"]["period_s"] == 0.1
    # the CLI's default run varies lamps and robots and validates in the dynamic mode
    assert {k: runs["default"][1]["settings"][k] for k in TRANSFER_DEFAULT} == TRANSFER_DEFAULT
    assert runs["default"][1]["validation"]["dynamic_trials"] == 4
    # a resume keeps the period, and refuses another one in one line
    r = cli("evolve", "--resume", tmp_path / "0.15", "--period", 0.1, "--quiet")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "--period 0.1 (the run has 0.15) contradicts its checkpoint" in r.stderr
    r = cli("evolve", "--resume", tmp_path / "0.15", "--generations", 3, "--workers", 1, "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "0.15" / "champion.json").read_text())["settings"]["period_s"] == 0.15


def test_the_cli_default_is_the_transfer_setting_and_none_the_papers():
    """``evolve`` without ``--vary``: lamps and robots varied, 4 dynamic validation lives (a
    ``--validate-dynamic`` given is kept); ``--vary`` given, any value, means what it always did;
    another task and a resume (which takes its checkpoint's) are left alone."""
    envelope = {f"envelope_{k}": v for k, v in zip(Envelope._fields, load_envelope(None))}
    assert plan({}).settings == Settings(**TRANSFER_DEFAULT, **envelope)
    assert plan({"validate_dynamic": 0}).settings == Settings(vary="lamps,robot", **envelope)
    assert plan({"vary": "none"}).settings == Settings()
    assert plan({"vary": "lamps"}).settings == Settings(vary="lamps")
    assert plan({"task": "avoid"}).settings == Settings(task="avoid")
    assert cli_defaults({"task": "lamps", "seed": 3}) == {"task": "lamps", "seed": 3, **TRANSFER_DEFAULT}


@pytest.mark.parametrize("args,problem", [
    (("--collision-price", "-1"), "--collision-price: must be a number of hits in 0..10"),
    (("--collision-price", "nan"), "--collision-price: must be a number of hits in 0..10"),
    (("--collision-price", "0.1", "--task", "avoid"),
     "--collision-price: prices the lamp task's collisions; avoid has its own")])
def test_a_bad_collision_price_is_one_line_and_exit_2(cli, tmp_path, args, problem):
    r = cli("evolve", "--population", 4, "--generations", 1, "--out", tmp_path / "o", *args)
    assert r.returncode == 2 and problem in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_a_checkpoint_whose_collision_price_is_not_a_number_is_one_line(cli, tmp_path):
    out = tmp_path / "run"
    assert cli(*EVOLVE, "--out", out, "--generations", 1, "--collision-price", 0.1).returncode == 0
    data = json.loads((out / "checkpoint.json").read_text())
    assert data["settings"]["collision_price"] == 0.1
    data["settings"]["collision_price"] = "0.1"
    (out / "checkpoint.json").write_text(json.dumps(data))
    r = cli("evolve", "--resume", out, "--generations", 2)
    assert r.returncode == 2 and "settings.collision_price" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan"])
def test_a_bad_evolve_period_is_one_line_and_exit_2(cli, tmp_path, value):
    r = cli(*EVOLVE, "--out", tmp_path / "o", "--period", value)
    assert r.returncode == 2 and "argument --period: must be a positive number of seconds" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


# docs/reality-gap.md, "The default champion across the gap": what `assess --transfer --trials 8
# --vary lamps,robot` prints for the champions of `khepera-s2r evolve` and `evolve --vary none` and
# for the hand-written light shuttle (the slow suite runs that block and holds each of its lines
# exactly, tests/end_to_end/test_readme.py), and the paper champion's fifth life in both modes.
GAP_PAGE = PROGRAMS.parents[2] / "docs" / "reality-gap.md"
WORLDS = ("kinematic", "dynamic", "deploy_period", "robots")
# issue 27's goals for the default champion: its share of its kinematic hits kept in each world
KEPT = {"dynamic": 0.85, "deploy_period": 0.80, "robots": 0.80}
FIFTH_LIFE = {"kinematic": (16, 10), "dynamic": (1, 1)}
STANDS_FROM_STEP = 90


def page_transfer_table() -> list[dict]:
    """The page's table, row by row: world -> (mean hits, mean collisions)."""
    section = GAP_PAGE.read_text().split("### The default champion across the gap")[1]
    table = section.split("<!-- readme-output -->\n```text\n")[1].split("```")[0]
    rows = []
    for line in table.splitlines()[3:]:
        name, *others = line.split("|")
        cells = [name.split()[1:3]] + [w.split()[:2] for w in others]
        rows.append({w: tuple(map(float, c)) for w, c in zip(WORLDS, cells)})
    return rows


def test_the_pages_transfer_table_meets_issue_27s_goals():
    default, paper, shuttle = page_transfer_table()
    for world, share in KEPT.items():
        kept = default[world][0] / default["kinematic"][0]
        assert kept >= share, (world, kept)
    assert default["kinematic"][0] >= shuttle["kinematic"][0]
    assert paper["dynamic"][0] / paper["kinematic"][0] < 0.6   # the paper's own loses half


@pytest.mark.slow
def test_the_paper_champion_stands_at_a_post_in_the_dynamic_mode(paper_run, figures):
    champion = paper_run / "champion.json"
    program = Program.load(champion)
    assert not set(str(program).replace("(", " ").split()) & {"IOL", "IOR", "IOF", "IOB"}
    room, pose, seed = held_out_lives(0, load_arena("paper"), 8, "lamps")[4]
    lives = {mode: simulate(program, load_detectors(), room, pose, seed, 2000, mode=mode)
             for mode in FIFTH_LIFE}
    for mode, (hits, collisions) in FIFTH_LIFE.items():
        figures.check(f"fifth life, {mode}: hits", lives[mode]["hits"], hits, 1, fmt="d")
        figures.check(f"fifth life, {mode}: collisions", lives[mode]["collisions"], collisions, 1,
                      fmt="d")
    figures.done()
    lamps = [(round(lp.x_m, 2), round(lp.y_m, 2)) for lp in room.lamps]
    assert lamps == [(0.71, 0.61), (0.3, 0.47)]
    # in the dynamic mode it stands from 9 s on against the post of the lamp it hit, facing it
    moving = lives["dynamic"]["path"][STANDS_FROM_STEP - 10:STANDS_FROM_STEP]
    path = lives["dynamic"]["path"][STANDS_FROM_STEP:]
    assert np.ptp(moving[:, 0]) + np.ptp(moving[:, 1]) > 1e-3
    assert np.ptp(path[:, 0]) < 5e-4 and np.ptp(path[:, 1]) < 5e-4
    x, y, heading = path[-1]
    lamp = min(room.lamps, key=lambda lp: np.hypot(lp.x_m - x, lp.y_m - y))
    gap = np.hypot(lamp.x_m - x, lamp.y_m - y) - profile().radius_m - lamp.radius_m
    bearing = np.degrees(np.arctan2(lamp.y_m - y, lamp.x_m - x))
    assert abs(gap - 0.001) < 2e-4 and abs(bearing - heading) < 1.0, (gap, bearing, path[-1])
