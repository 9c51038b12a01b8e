"""Shared by the deploy tests (tests/jobs/test_deploy*.py): the wall follower and the start it
drives from, the ``khepera-s2r`` command in a subprocess, the ``khepera-sim://`` URL of the fake
robot without line time, and the checks of a deploy's log (one record per step, full records).
Also ``run_faulty_deploy``, whose URL is this module's (the faults tests' own ``url`` is the
command's default fake), and ``paced_deploy``, through a fake whose line takes its baud's time."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import khepera_s2r
from khepera_s2r.logbook.reader import read_log
from khepera_s2r.logbook.schemas import STEP, STEP_ACTIONS, TF
from khepera_s2r.robot import profile

PERIOD = 0.1
# the fastest a program drives (10 speed units) plus the largest motor-noise stretch
MAX_SPEED_M_S = (profile().command_max_units * profile().speed_unit_m_s
                 * (1 + profile().translation_noise))
LIGHT_SEEKER = Path(khepera_s2r.__file__).parent / "control" / "programs" / "light_seeker.sexp"
# The wall follower: the champion of a paper-scale evolution (population 100, 100 generations,
# seed 0; depth 10, 207 nodes) with the first perceptrons (tests/data/champion-perceptrons.json).
WALL_FOLLOWER = Path(__file__).parents[1] / "data" / "wall-follower.sexp"
# From here the wall follower drives to the lower-right lamp within 5 s, brushing the lamp's post.
SEED, POSE = 1, (0.6, 0.35, -45.0)
POSE_ARG = ",".join(map(str, POSE))


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "khepera_s2r.cli", *map(str, args)]


def run_cli(*args, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout, **kw)


def _default_sigint() -> None:
    # A child of a non-interactive shell may inherit SIGINT ignored; a user's terminal does not.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Tests that do not care about line time: the fake answers at memory speed, and the host's baud
# needs no plan, so the period is the asked one.
FAST = 38400
FAST_ARGS = ("--baud", FAST)


def url(seed=SEED, pose=POSE_ARG, **faults) -> str:
    faults = {"line_time": "off"} | faults
    query = "&".join([f"seed={seed}", f"pose={pose}"] + [f"{k.replace('_', '-')}={v}"
                                                         for k, v in faults.items()])
    return f"khepera-sim://?{query}"


def centre_url(**faults) -> str:
    """The fake robot as the command's defaults leave it, line time on, at the arena's centre."""
    return url(1, "0.5,0.5,90", **{"line_time": "on"} | faults)


def step_times(log) -> np.ndarray:
    t = np.array([s["t_ns"] for s in log.steps], dtype=np.int64)
    return (t - t[0]) / 1e9


def assert_one_record_per_step(log, steps: int) -> None:
    """Steps numbered 0..n-1 in order (none lost, none twice), at strictly increasing times."""
    assert [s["step"] for s in log.steps] == list(range(steps))
    t = [s["t_ns"] for s in log.steps]
    assert all(b > a for a, b in zip(t, t[1:]))
    assert not log.truncated and log.problem == ""


def assert_full_step_records(log) -> None:
    """Every step carries what the issue lists, with the fake's ground truth."""
    for s in log.steps:
        assert len(s["proximity"]) == len(s["light"]) == 8
        assert len(s["detector_output"]) == len(s["detector_decision"]) == 8
        assert s["action"] in STEP_ACTIONS
        assert set(s["command"]) == {"left", "right"}
        assert set(s["true_pose"]) == set(s["odometry"]) == {"x_m", "y_m", "heading_deg"}
        assert s["link"]["round_trips"] > 0 and s["distance_to_lamp_m"] is not None
    assert log.message_counts[STEP] == log.message_counts[TF] == len(log.steps)


def wait_for(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def pose_still(fake, seconds: float = 0.3) -> bool:
    before = fake.pose
    time.sleep(seconds)
    return fake.pose == before and fake.speeds == (0.0, 0.0)


def run_faulty_deploy(tmp_path, program, seconds, stall_at, drop=0.01, corrupt=0.01,
                      direction="in", baud=None):
    """A deploy on a line that drops ``drop`` of the bytes and corrupts ``corrupt`` more (on the
    bytes ``direction`` says), and goes dead for 2 s at ``stall_at``. With a ``baud`` the fake
    paces its line at that rate and deploy plans for it; without, the line has no time."""
    log_path = tmp_path / "faults.mcap"
    line = {"line_time": "on"} if baud else {}
    port = url(drop=drop, corrupt=corrupt, fault_direction=direction, stall_at=stall_at,
               stall_for=2, **line)
    r = run_cli("deploy", program, "--port", port, "--seconds", seconds, "--seed", SEED,
                "--baud", baud or FAST, "--log", log_path, timeout=seconds + 300)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert r.stdout.splitlines()[-1].startswith("deploy finished: ")
    steps = int(r.stdout.splitlines()[-1].split()[2])
    log = read_log(log_path)
    assert_one_record_per_step(log, steps)
    t = step_times(log)
    errors = [e for e in log.events if e["level"] == "ERROR"]
    t_err = (np.array([e["t_ns"] for e in errors]) - log.steps[0]["t_ns"]) / 1e9
    # Every period of the stall failed and was logged; steps went on after it. The stall counts
    # from the fake's start, which the host's first step follows by its opening (longer when
    # the faults hit the probe): the gap is found, not placed.
    gaps = np.diff(t)
    k = int(np.argmax(gaps))
    assert gaps[k] >= 1.6 and stall_at - 1.0 < t[k] <= stall_at + 0.3
    assert ((t_err >= t[k]) & (t_err <= t[k + 1])).sum() >= 1   # an error may share a step's stamp
    assert (t > t[k + 1]).sum() >= 5
    # it stopped on time by its own clock: the last step began before --seconds, and is stamped
    # at its sensor read (N and O, each up to four attempts of the 0.25 s timeout)
    assert t[-1] < seconds + 2.0
    # A tracker reply that lost a digit still parses; none of them made it into the log: the
    # poses move no faster than the robot can. A step's pose is read after its command, before
    # the next step.
    after = np.append(t[1:], t[-1] + 1.0)
    known = [(ti, tn, s["true_pose"]) for ti, tn, s in zip(t, after, log.steps) if s["true_pose"]]
    assert len(known) > 0.5 * steps
    for (ta, _, a), (_, tb, b) in zip(known, known[1:]):
        moved = np.hypot(b["x_m"] - a["x_m"], b["y_m"] - a["y_m"])
        assert moved <= MAX_SPEED_M_S * (tb - ta) + 0.002
    return log, steps, errors, r.stdout


def paced_deploy(tmp_path, program, seconds, baud):
    """A deploy through a fake robot whose line takes the time of ``baud`` (the URL follows the
    port's baud), as a user runs it; returns the log, the steps, the overruns and stdout."""
    log_path = tmp_path / f"paced-{baud}.mcap"
    r = run_cli("deploy", program, "--port", url(line_time="on"), "--seconds", seconds,
                "--seed", SEED, "--baud", baud, "--log", log_path, timeout=seconds + 60)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    first, *_, last = r.stdout.splitlines()
    assert first.startswith(f"link plan at {baud} baud") and last.startswith("deploy finished: ")
    log = read_log(log_path)
    steps, overruns = int(last.split()[2]), int(last.split()[4])
    assert_one_record_per_step(log, steps)
    assert_full_step_records(log)
    return log, steps, overruns, r.stdout
