"""Deploy on the fake robot, in real time: through the khepera-sim:// URL, behind a real
pseudo-terminal, and as a new user runs it (``fake-robot``, ``deploy``, ``review`` as separate
commands); how a run ends: Ctrl-C and SIGTERM, a disconnect, a pseudo-terminal that vanishes.
Line faults are test_deploy_faults.py's, the line's time test_deploy_line_time.py's, the log's
place test_deploy_log.py's and parity with ``simulate`` test_deploy_parity.py's. Deploys run in
real time, so each is a few seconds long."""

from __future__ import annotations

import json
import select
import signal
import subprocess

import numpy as np
import pytest

from deploy_helpers import (FAST, FAST_ARGS, LIGHT_SEEKER, PERIOD, POSE, POSE_ARG, SEED,
                            _default_sigint, assert_full_step_records, assert_one_record_per_step,
                            cli, pose_still, run_cli, step_times, url, wait_for)
from processes import reaped
from khepera_s2r.control.program import Program
from khepera_s2r.errors import LinkError
from khepera_s2r.fake.pty import PtyFakeRobot
from khepera_s2r.fake.settings import FakeSettings, LineFaults
from khepera_s2r.fake.wire import DISCONNECTED
from khepera_s2r.hardware import tracker as tracker_module
from khepera_s2r.jobs.deploy import deploy
from khepera_s2r.jobs.summary import summarize
from khepera_s2r.logbook.reader import read_log


# --- a full deploy ---------------------------------------------------------------------------------

def test_a_deploy_through_the_url_handler(tmp_path, wall_follower, detectors, arena):
    log_path = tmp_path / "url.mcap"
    res = deploy(Program.load(wall_follower), detectors, url(), FAST, 2.0, PERIOD, log_path,
                 {"perceptrons": "default"}, arena, SEED, echo=lambda *_: None)
    log = read_log(log_path)
    assert res["end"] == "finished" and res["link"]["failures"] == 0
    assert res["steps"] <= 21 and res["steps"] + res["overruns"] >= 18   # the periods a busy host overran
    assert_one_record_per_step(log, res["steps"])
    assert_full_step_records(log)
    assert np.median(np.diff(step_times(log))) == pytest.approx(PERIOD, abs=0.005)
    first, last = log.steps[0], log.steps[-1]
    # the first D, E, H and T can straddle the fake's 20 ms ticks, more of them when the host is
    # held off the CPU: at most a period's motion at top speed (8 cm/s), where a wrong start is
    # centimetres off
    assert first["true_pose"]["x_m"] == pytest.approx(POSE[0], abs=0.08 * PERIOD)
    assert first["odometry"] == pytest.approx(first["true_pose"], abs=0.08 * PERIOD)
    # odometry starts at the tracker's pose and follows it within the motor noise
    travelled = np.hypot(last["true_pose"]["x_m"] - POSE[0], last["true_pose"]["y_m"] - POSE[1])
    drift = np.hypot(last["odometry"]["x_m"] - last["true_pose"]["x_m"],
                     last["odometry"]["y_m"] - last["true_pose"]["y_m"])
    assert travelled > 0.05 and drift < 0.15 * travelled + 0.005
    meta = log.metadata
    assert meta["kind"] == "deploy" and meta["port"] == url() and meta["truth"] == "simulated robot"
    assert meta["program"] == str(Program.load(wall_follower)) and "khepera_s2r_version" in meta
    assert log.events[-1]["text"] == f"deploy finished after {res['steps']} steps; motors told to stop"
    s = summarize(log)
    assert s["control_steps"] == res["steps"] and s["true_pose_known"]
    assert s["link"]["round_trips"] >= 5 * res["steps"]


def test_a_deploy_over_a_pty_stops_the_wheels(tmp_path, detectors, arena):
    log_path = tmp_path / "pty.mcap"
    with PtyFakeRobot(FakeSettings(seed=2, pose=(0.5, 0.5, 0.0), line_time=False)).start() as bot:
        res = deploy(Program.load(LIGHT_SEEKER), detectors, bot.path, FAST, 2.0, PERIOD, log_path,
                     {}, arena, 2, echo=lambda *_: None)
        assert pose_still(bot.fake)
        end_pose = bot.fake.pose
    log = read_log(log_path)
    assert res["end"] == "finished" and 18 <= res["steps"] <= 21
    assert_one_record_per_step(log, res["steps"])
    assert_full_step_records(log)
    last = log.steps[-1]["true_pose"]
    # the last step's pose is one period (at most 8 cm/s) before the wheels stopped
    assert np.hypot(end_pose[0] - last["x_m"], end_pose[1] - last["y_m"]) < 0.012


def test_without_a_tracker_the_log_has_odometry_only(tmp_path, detectors, arena, monkeypatch):
    # A real robot has no tracker turret; the fake answers any other turret id as a loopback.
    monkeypatch.setattr(tracker_module, "TRACKER_TURRET", 7)
    log_path = tmp_path / "real.mcap"
    res = deploy(Program.load(LIGHT_SEEKER), detectors, url(), FAST, 1.0, PERIOD, log_path, {},
                 arena, SEED, echo=lambda *_: None)
    log = read_log(log_path)
    assert_one_record_per_step(log, res["steps"])
    assert log.metadata["truth"] == "none" and res["steps"] >= 9
    assert all(s["true_pose"] is None and s["distance_to_lamp_m"] is None for s in log.steps)
    # the first step's encoders are read after its drive: on a busy host a tick or two of the
    # fake's 20 ms passes between them, up to 1.6 mm each at the light seeker's 8 cm/s
    assert log.steps[0]["odometry"] == pytest.approx({"x_m": 0, "y_m": 0, "heading_deg": 0},
                                                     abs=4e-3)
    s = summarize(log)
    assert not s["true_pose_known"] and s["hits"] is None and s["link"]["round_trips"] > 0


def test_as_a_new_user_fake_robot_then_deploy_then_review(tmp_path, wall_follower):
    """Three commands as a user types them: the fake robot, a deploy to the port it printed,
    and the review of the log."""
    fake = subprocess.Popen(cli("fake-robot", "--seed", SEED, "--pose", POSE_ARG, "--line-time", "off"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    with reaped(fake):
        assert select.select([fake.stdout], [], [], 30)[0], "fake-robot printed nothing"
        first = fake.stdout.readline()
        assert first.startswith("PORT /dev/pts/"), first
        port = first.split()[1]
        log_path = tmp_path / "X.mcap"
        dep = run_cli("deploy", wall_follower, "--port", port, "--seconds", 3, "--seed", SEED, *FAST_ARGS,
                      "--log", log_path)
        assert dep.returncode == 0, dep.stderr
        done = dep.stdout.splitlines()[-1]   # after any overrun warnings
        assert done.startswith("deploy finished: ") and "Traceback" not in dep.stderr
        rev = run_cli("review", log_path, "--json")
        assert rev.returncode == 0, rev.stderr
        fake.send_signal(signal.SIGINT)
        out, err = fake.communicate(timeout=10)
    assert fake.returncode == 0 and "Traceback" not in err and out.startswith("stopped after ")
    summary = json.loads(rev.stdout)["logs"][0]
    steps = int(done.split()[2])
    assert 28 <= steps <= 31
    assert summary["kind"] == "deploy" and summary["control_steps"] == steps
    assert summary["control_period_s"] == pytest.approx(PERIOD, abs=0.005)
    assert summary["true_pose_known"] and summary["hits"] == 1   # the lamp is 2 s away
    assert summary["link"]["round_trips"] >= 5 * steps and summary["metadata"]["port"] == port
    assert summary["message_counts"]["/khepera/step"] == steps and not summary["truncated"]
    assert {"program", "perceptrons", "calibration", "port", "baud", "seed",
            "khepera_s2r_version", "pyserial_version"} <= set(summary["metadata"])
    assert_full_step_records(read_log(log_path))


# --- stopping it -----------------------------------------------------------------------------------

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_motors_and_finishes_the_log(tmp_path, wall_follower, sig):
    log_path = tmp_path / "sig.mcap"
    with PtyFakeRobot(FakeSettings(seed=3, pose=(0.5, 0.5, 90.0), line_time=False)).start() as bot:
        proc = subprocess.Popen(cli("deploy", wall_follower, "--port", bot.path, "--seconds", 30, *FAST_ARGS,
                                    "--log", log_path),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_default_sigint)
        with reaped(proc):
            wait_for(lambda: bot.fake.commands > 60, 30, "deploy never got going")
            assert bot.fake.speeds != (0.0, 0.0)   # it is driving when the signal comes
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=10)
        assert pose_still(bot.fake)
    assert proc.returncode == 0 and err == "", err
    done = out.splitlines()[-1]
    assert done.startswith("deploy interrupted: ")
    log = read_log(log_path)
    steps = int(done.split()[2])
    assert steps >= 8
    assert_one_record_per_step(log, steps)
    assert log.events[-1]["text"] == f"deploy interrupted after {steps} steps; motors told to stop"


# --- a lost link --------------------------------------------------------------------------------

def test_a_disconnect_ends_the_run_cleanly(tmp_path, wall_follower):
    log_path = tmp_path / "lost.mcap"
    r = run_cli("deploy", wall_follower, "--port", url(disconnect_at=1.5), "--seconds", 20, *FAST_ARGS,
                "--log", log_path)
    assert r.returncode == LinkError.exit_code and r.stdout.startswith("link plan at 38400 baud")
    assert r.stdout.count("\n") == 1   # the plan, said at start
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("khepera-s2r: error: ")
    assert "link lost" in r.stderr and "Traceback" not in r.stderr
    log = read_log(log_path)
    n = len(log.steps)
    assert 10 <= n <= 16  # every step of the 1.5 s before the loss
    assert_one_record_per_step(log, n)
    assert log.events[-1]["level"] == "FATAL"
    assert log.events[-1]["text"] == f"deploy link lost after {n} steps; motors told to stop"
    assert f"stopped after {n} steps" in r.stderr


def test_a_pty_that_vanishes_raises_link_error(tmp_path, wall_follower, detectors, arena):
    log_path = tmp_path / "lost.mcap"
    faults = LineFaults(disconnect_at_s=1.0)
    with PtyFakeRobot(FakeSettings(seed=SEED, pose=POSE, faults=faults, line_time=False)).start() as bot:
        with pytest.raises(LinkError) as e:
            deploy(Program.load(wall_follower), detectors, bot.path, FAST, 10, PERIOD, log_path, {},
                   arena, SEED, link_timeout_s=0.5, echo=lambda *_: None)
        assert bot.ended == DISCONNECTED
    assert "\n" not in str(e.value) and "Input/output error" in str(e.value)
    log = read_log(log_path)
    # every step logged came before the device vanished at 1 s (a busy host steps fewer)
    assert 1 <= len(log.steps) <= 11 and step_times(log)[-1] <= 1.0 + PERIOD
    assert_one_record_per_step(log, len(log.steps))
