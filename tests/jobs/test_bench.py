"""``khepera-s2r bench``: the populations it reads, its rows and profile, its errors. Speed itself
is measured by the command, never asserted here."""

import json
import subprocess
import sys

import numpy as np
import pytest

from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.control.variation import ramped_half_and_half
from khepera_s2r.errors import InputError
from khepera_s2r.jobs.bench_lives import (load_programs, plain_loop, profile_batch, ray_cast_costs,
                                          ray_counts)
from khepera_s2r.sim.arena import load_arena

ARENA = load_arena("paper")
DET = load_detectors()
PROGS = ["(IOF TL (ITF MF (PROG2 MF RM)))", "(ITL TL (IOR TL MF))", "MF"]


def bench(*args):
    return subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "bench", *args],
                          capture_output=True, text=True)


def test_programs_from_a_checkpoint_a_champion_and_a_text_file(tmp_path):
    ck = tmp_path / "checkpoint.json"
    ck.write_text(json.dumps({"format": "khepera-s2r.checkpoint", "population": PROGS}))
    champ = tmp_path / "champion.json"
    champ.write_text(json.dumps({"format": "khepera-s2r.champion", "program": PROGS[0]}))
    text = tmp_path / "programs.txt"
    text.write_text("; evolved by hand\n" + PROGS[0] + "\n\n  " + PROGS[1] + "\n" + PROGS[2] + "\n")
    want = [Program.parse(t) for t in PROGS]
    assert load_programs(ck) == want
    assert load_programs(champ) == want[:1]
    assert load_programs(text) == want


@pytest.mark.parametrize("name, content, says", [
    ("bad.json", '{"format": "khepera-s2r.perceptrons"}', "checkpoint or champion"),
    ("broken.json", "{", "not valid JSON"),
    ("empty.txt", "; nothing\n\n", "holds no programs"),
    ("typo.txt", "(IOF TL MF)\n(IOF TL mf)\n", "line 2"),
])
def test_bad_program_files_are_one_line_errors(tmp_path, name, content, says):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(InputError, match=says):
        load_programs(path)
    proc = bench("--programs", str(path), "--steps", "5")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert says in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_bad_robot_counts_are_refused():
    proc = bench("--robots", "100,zero")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "robot counts" in proc.stderr


def test_bench_rows_ratios_scaling_pool_and_profile(tmp_path):
    text = tmp_path / "programs.txt"
    text.write_text("\n".join(PROGS) + "\n")
    proc = bench("--programs", str(text), "--steps", "30", "--robots", "4,6", "--workers", "2", "--profile")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for row in ("plain PyBullet loop (anchor)", "dynamic mode, 1 robot", "dynamic mode, batch of 100",
                "kinematic, 1 robot",
                "kinematic, batch of 4", "kinematic, batch of 6", "pool, batch of 4, wall clock",
                "x one", "free cores", "cost per robot-step", "IR ray casts", "Python around it",
                "rays per robot-step: IR", "us an IR ray", "cast exactly"):
        assert row in out, row
    assert "1.0x" in out.splitlines()[2]     # the anchor is the unit of every ratio


def test_profile_accounts_for_the_whole_batch():
    progs = ramped_half_and_half(np.random.default_rng(0), 8)
    rows = dict(profile_batch(progs, DET, ARENA, (0.1, 0.5, 180.0), 40, 8))
    assert rows["IR ray casts (PyBullet rayTestBatch)"] > 0   # it starts facing a wall
    assert all(t >= 0 for label, t in rows.items() if label != "Python around it (evaluate loop, the rest)")
    assert len(rows) == 11   # the rows of PROFILE_ROWS, set-up once, and the rest


def test_ray_counts_cast_and_hit():
    progs = ramped_half_and_half(np.random.default_rng(0), 8)
    rays = ray_counts(progs, DET, ARENA, (0.1, 0.5, 180.0), 40, 8)   # facing the west wall
    assert set(rays) == {"IR", "occlusion"}
    cast, hit = rays["IR"]
    assert 0 < hit <= cast and all(0 <= h <= c for c, h in rays.values())


def test_an_ir_ray_is_timed_cast_both_ways():
    costs = ray_cast_costs(ARENA, rays=1000)
    assert set(costs) == {"bullet", "exact"} and all(0 < us < 1e4 for us in costs.values())


def test_the_plain_loop_lives_its_lives():
    assert plain_loop([Program.parse(PROGS[0])], DET, ARENA, (0.5, 0.5, 0.0), 20) > 0


def test_the_evolution_lives_its_anchor_between_generations():
    from khepera_s2r.jobs.bench import ANCHOR_EVERY, _evolve
    from khepera_s2r.evolve.settings import Settings

    progs = [Program.parse(p) for p in PROGS]
    s = Settings(population=4, generations=ANCHOR_EVERY + 1, steps=15)
    out = _evolve(ARENA, DET, 1, 1000.0, 1000.0, (progs, DET, ARENA, (0.5, 0.5, 0.0), 15), s)
    # a life after generation ANCHOR_EVERY and one after the last, off the evolution's clock
    assert out["evolve_plain_lives"] == 2 and out["evolve_plain_during"] > 0 and out["evolve_s"] > 0
    assert out["evolve_vs_plain"] == pytest.approx(4 * (ANCHOR_EVERY + 1) * 15 / out["evolve_plain_during"]
                                                   / out["evolve_s"])


def test_the_timed_evolution_ends_as_evolve_does(tmp_path):
    """The README: the benchmark's evolution, its anchor lived between the generations, gives the
    champion of ``evolve`` with the same settings, bit for bit."""
    from khepera_s2r.jobs.bench import _evolve
    from khepera_s2r.jobs.evolution import run
    from khepera_s2r.evolve.settings import Settings

    progs = [Program.parse(p) for p in PROGS]
    s = Settings(population=6, generations=6, steps=40, seed=3)
    out = _evolve(ARENA, DET, 2, 1000.0, 1000.0, (progs, DET, ARENA, (0.5, 0.5, 0.0), 15), s)
    assert out["evolve_champion"] == run(s, ARENA, DET, tmp_path / "run", progress=False)["program"]


def test_log_reading_reads_every_step():
    from khepera_s2r.jobs.bench import time_log_reading
    out = time_log_reading(60.0)
    assert out["log_read_steps"] == 601 and out["log_read_s"] > 0


def test_text_is_what_the_run_echoed_part_by_part(tmp_path):
    from khepera_s2r.jobs.bench import run, text
    programs = tmp_path / "programs.txt"
    programs.write_text("\n".join(PROGS) + "\n")
    echoed = []
    out = run(10, [2, 3], str(programs), workers=1, profile=True, echo=echoed.append)
    assert len(echoed) == 4 and text(out) == "\n".join(echoed)   # about, table, scaling, profile
    assert list(out["rates"]) == ["plain", "dynamic mode, 1 robot", "dynamic mode, batch of 100",
                                  "kinematic, 1 robot", "kinematic, batch of 2", "kinematic, batch of 3"]
    assert "cost per robot-step: 2: " in text(out) and "us an IR ray" in text(out)


def test_an_evolution_beside_the_default_one_is_the_evolve_of_its_options(tmp_path):
    """``bench --evolve --vary V --validate-dynamic N``: the second evolution is ``evolve``'s with
    those options (the envelope file's half-widths included), and its row gives the ratio of
    the two walls of one run."""
    from khepera_s2r.jobs.bench import _beside_text, _evolve, _options
    from khepera_s2r.jobs.evolution import run
    from khepera_s2r.jobs.evolve import with_envelope
    from khepera_s2r.evolve.settings import Settings

    progs = [Program.parse(p) for p in PROGS]
    beside = {"vary": "robot,lamps", "validate_dynamic": 1}
    s = Settings(population=6, generations=2, steps=40, seed=3,
                 **with_envelope(beside))
    assert s.vary == "lamps,robot" and s.envelope_speed == 0.08 and s.validate_dynamic == 1
    anchor = (progs, DET, ARENA, (0.5, 0.5, 0.0), 15)
    base, other = (_evolve(ARENA, DET, 1, 1000.0, 1000.0, anchor, t)
                   for t in (Settings(population=6, generations=2, steps=40, seed=3), s))
    assert other["evolve_champion"] == run(s, ARENA, DET, tmp_path / "run", progress=False)["program"]
    other["options"] = _options(beside)
    row = _beside_text(base, other)
    assert row.startswith("beside it, the same with --vary robot,lamps --validate-dynamic 1: ")
    assert f"{other['evolve_s'] / base['evolve_s']:.2f}x the default's" in row


@pytest.mark.parametrize("args, words", [
    (("--vary", "lamps"), "--vary: times an evolution beside the default one: give --evolve too"),
    (("--evolve", "--vary", "wheels"), "--vary"),
])
def test_bench_beside_needs_evolve_and_a_known_vary(cli, args, words):
    r = cli("bench", "--steps", 5, "--robots", 2, *args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr
