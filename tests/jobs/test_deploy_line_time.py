"""The line at its baud rate: a deploy through the fake robot whose line takes the time of the
port's baud, as a user runs it. At 38400 baud 10 Hz needs no plan; at 9600 the plan lengthens
the period (or ``--keep-period`` refuses); a champion evolved at another period is warned about
in one line; the README's 60 s line-time figures (slow); and the wall follower in ``simulate``
at the period 9600 baud allows."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from deploy_helpers import FAST, PERIOD, WALL_FOLLOWER, paced_deploy, run_cli, step_times, url
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.jobs.simulate import simulate
from khepera_s2r.logbook.reader import read_log


def test_at_38400_baud_the_line_holds_10_hz_with_no_plan(tmp_path, wall_follower):
    log, steps, overruns, out = paced_deploy(tmp_path, wall_follower, 3, 38400)
    assert "no plan needed" in out and json.loads(log.metadata["period_s"]) == PERIOD
    assert steps <= 31 and steps + overruns >= 27   # but the periods a busy host overran
    assert np.median(np.diff(step_times(log))) == pytest.approx(PERIOD, abs=0.005)
    link = log.steps[-1]["link"]
    assert link["speed_checks"] == steps and link["repairs"] == 0
    # N, O, D, E and H: about 100 characters a step of the 384 a period carries
    assert 0.15 < link["line_use"] < 0.5


def test_at_9600_baud_the_plan_lengthens_the_period(tmp_path, wall_follower):
    log, steps, overruns, out = paced_deploy(tmp_path, wall_follower, 3, 9600)
    assert "running at 0.15 s" in out
    plan = json.loads(log.metadata["link_plan"])
    assert plan["period_s"] == json.loads(log.metadata["period_s"]) == 0.15
    assert (plan["encoders_every"], plan["check_every"]) == (2, 2)
    assert steps <= 21 and steps + overruns >= 18
    assert np.median(np.diff(step_times(log))) == pytest.approx(0.15, abs=0.005)
    link = log.steps[-1]["link"]
    assert link["speed_checks"] == steps // 2 and 0.5 < link["line_use"] < 0.95
    # the encoders are read every other step; in between the odometry estimate stands
    odo = [(s["odometry"]["x_m"], s["odometry"]["y_m"]) for s in log.steps]
    assert all(odo[k + 1] == odo[k] for k in range(0, steps - 1, 2))


def test_keep_period_refuses_before_the_port_opens(tmp_path, wall_follower):
    r = run_cli("deploy", wall_follower, "--port", "/dev/does-not-exist", "--keep-period", cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == "" and r.stderr.count("\n") == 1
    assert r.stderr.startswith("khepera-s2r: error: --period: 0.1 s cannot hold a step at 9600 baud")
    assert "--baud 19200" in r.stderr and "--period 0.15" in r.stderr
    assert os.listdir(tmp_path) == []


def _evolved_at(tmp_path, period) -> Path:
    """A champion.json of the program, as ``evolve --period PERIOD`` records it."""
    path = tmp_path / f"champion-{period}.json"
    path.write_text(json.dumps({"program": str(Program.load(WALL_FOLLOWER)),
                                "settings": {"period_s": period}}))
    return path


@pytest.mark.parametrize("period,baud,args,warning", [
    (0.1, 9600, (), "deploy: the link plan runs at 0.15 s but the champion was evolved at 0.10 s: "
                    "evolve it with --period 0.15, or deploy at --baud 19200 (the robot's jumper too)"),
    (0.15, 9600, (), None),
    (0.1, FAST, ("--period", 0.2), "deploy: the link plan runs at 0.20 s but the champion was evolved "
                                   "at 0.10 s: evolve it with --period 0.2, or deploy with --period 0.1"),
    (None, 9600, (), None)])   # a .sexp records no period
def test_deploy_warns_in_one_line_when_its_period_is_not_the_champions(tmp_path, wall_follower,
                                                                        period, baud, args, warning):
    program = wall_follower if period is None else _evolved_at(tmp_path, period)
    r = run_cli("deploy", program, "--port", url(line_time="on"), "--seconds", 1, "--baud", baud,
                "--log", tmp_path / "d.mcap", *args)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ("" if warning is None else warning + "\n")
    assert r.stdout.splitlines()[-1].startswith("deploy finished: ")


def test_a_champion_evolved_across_periods_is_warned_only_outside_them(tmp_path):
    """``evolve --vary robot`` draws each life's period from the envelope (x 1 to 1.5 by
    default): a plan within that range needs no warning."""
    from khepera_s2r.hardware.linetime import plan_step
    from khepera_s2r.jobs.deploy import evolved_period, period_warning
    path = tmp_path / "champion.json"
    settings = {"period_s": 0.1, "vary": "lamps,robot", "envelope_period": 0.5}
    path.write_text(json.dumps({"program": "MF", "settings": settings}))
    assert evolved_period(path) == (0.1, pytest.approx(0.15))
    assert period_warning(plan_step(0.1, 9600, 60), evolved_period(path), 60) is None
    assert period_warning(plan_step(0.2, FAST, 60), evolved_period(path), 60) == (
        "deploy: the link plan runs at 0.20 s but the champion was evolved at 0.10-0.15 s: "
        "evolve it with --period 0.2, or deploy with --period 0.1")
    path.write_text(json.dumps({"program": "MF", "settings": settings | {"vary": "lamps"}}))
    assert evolved_period(path) == (0.1, 0.1)   # an envelope counts only with --vary robot
    assert "evolved at 0.10 s" in period_warning(plan_step(0.1, 9600, 60), evolved_period(path), 60)


@pytest.mark.slow
@pytest.mark.parametrize("baud,period,line_use", [(9600, 0.15, 0.65), (38400, 0.1, 0.28)])
def test_a_60_s_deploy_keeps_its_planned_period(request, side_by_side, baud, period, line_use):
    """The README's line-time figures: the wall follower for 60 s through the pacing fake
    (line use as measured once, within 10 points), lived beside the other 60-s deploys."""
    log, steps, overruns, out = side_by_side[request.node.nodeid].result()
    link = log.steps[-1]["link"]
    gaps = np.diff(step_times(log))
    print(f"\n60 s at {baud} baud: {out.splitlines()[0]}; {steps} steps, {overruns} overruns "
          f"({overruns / steps:.1%}); median period {np.median(gaps) * 1e3:.1f} ms, longest "
          f"{gaps.max() * 1e3:.0f} ms; line use {link['line_use']:.0%}; round trip p95 "
          f"{link['latency_ms_p95']:.1f} ms; {link['speed_checks']} speed checks, "
          f"{link['repairs']} repairs; {link['retries']} retries")
    assert json.loads(log.metadata["period_s"]) == period
    # every period stepped but those the host overran (a busy host's, not the plan's)
    assert steps + overruns >= 0.98 * 60 / period
    assert np.median(gaps) == pytest.approx(period, abs=0.005)
    assert link["line_use"] == pytest.approx(line_use, abs=0.1)


def test_the_wall_follower_at_the_period_9600_baud_allows(wall_follower, arena):
    """The README's check of the plan at 9600 baud: the same program (the wall follower, with the
    perceptrons it was evolved with) and seed in ``simulate`` at 0.15 s for the same 200 s of
    life (1333 steps) as 2000 steps at 0.1 s."""
    from khepera_s2r.evolve.lives import start_pose
    from khepera_s2r.seeding import START, child

    own = load_detectors(Path(__file__).parents[1] / "data" / "champion-perceptrons.json")
    root = np.random.SeedSequence(0)
    pose = start_pose(arena, child(root, START))
    lives = {period: simulate(Program.load(wall_follower), own, arena, pose, root,
                              round(200 / period), period)
             for period in (0.1, 0.15)}
    assert [(r["hits"], r["collisions"]) for r in lives.values()] == [(8, 17), (8, 17)]
    assert lives[0.1]["fitness"] == pytest.approx(0.2085, abs=1e-4)
    assert lives[0.15]["fitness"] == pytest.approx(0.2128, abs=1e-4)
