"""Deploy on the fake robot, in real time: through the khepera-sim:// URL, behind a real
pseudo-terminal, and as a new user runs it (``fake-robot``, ``deploy``, ``review`` as separate
commands). Ctrl-C and SIGTERM, line faults, a disconnect, a missing port, and parity with
``simulate``. Deploys run in real time, so each is a few seconds long; the 60 s fault run and the
20 s parity runs are slow-marked."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r import deploy as deploy_module
from khepera_s2r.deploy import deploy
from khepera_s2r.errors import LinkError
from khepera_s2r.hardware.fake_link import DISCONNECTED, FakeSettings, LineFaults, PtyFakeRobot
from khepera_s2r.logbook import ACTIONS, STEP, TF, LogWriter, read_log
from khepera_s2r.paths import ROOT
from khepera_s2r.review import summarize
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.simulate import simulate

PERIOD = 0.1
# the fastest a program drives (10 speed units) plus the largest motor-noise stretch
MAX_SPEED_M_S = (profile().command_max_units * profile().speed_unit_m_s
                 * (1 + profile().translation_noise))
LIGHT_SEEKER = Path(deploy_module.__file__).parent / "control" / "programs" / "light_seeker.sexp"
# The champion of a paper-scale evolution (population 100, 100 generations, seed 0; depth 10,
# 207 nodes), as its S-expression.
CHAMPION = (
    "(PROG2 (ITF (ITF (IOB (ITR (IOR (IOF RM (ITR MF TL)) (IOF (ITL (ITB MF MF) RM) (ITB (ITB "
    "RM MF) (IOF TL MF)))) (ITB (IOF RM TL) (ITB (ITL TL MF) MF))) (ITR (IOR (ITF ST ST) (ITL "
    "TL TL)) (IOR (ITL TL TL) MF))) (IOB (IOB (ITR (IOR (IOF RM (ITL TL MF)) (IOR (ITR TR TL) "
    "TR)) (ITB (IOF RM TL) (ITB RM MF))) (ITR (IOR (IOR (IOF TL MF) TR) MF) (IOB MF MF))) (IOF "
    "RM TL))) (ITB (ITB (IOL (IOB MF MF) (ITR (IOB MF TR) MF)) (ITR MF TL)) (IOB MF MF))) "
    "(PROG2 (IOB (ITF (ITL TL MF) (IOB (IOF (IOF (ITR MF TL) (IOF TL MF)) (IOB MF MF)) (ITR "
    "(IOR (ITB MF RM) (IOR (IOB MF MF) TR)) (IOR (ITR MF TL) (ITF ST ST))))) (ITF (ITF MF (ITB "
    "(IOL (IOB MF (ITB MF RM)) (ITL (IOB MF MF) MF)) MF)) (IOB (ITR (IOR (IOR (ITL TL TL) MF) "
    "(IOR (ITR MF TL) TR)) (IOR (ITR TR TL) TR)) (ITR (ITL MF ST) (ITB (IOF (ITB MF TL) TL) "
    "(ITF RM MF)))))) (ITF (IOB (ITL TL TL) (IOR ST MF)) (ITF (IOB (ITL (ITF MF ST) TL) (IOF RM "
    "(ITR MF TL))) (IOF (ITR MF TL) (IOF TL MF))))))")
# From here the champion drives to the lower-right lamp within 5 s, brushing the lamp's post.
SEED, POSE = 1, (0.6, 0.35, -45.0)
POSE_ARG = ",".join(map(str, POSE))


@pytest.fixture(scope="module")
def champion(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("programs") / "champion.sexp"
    path.write_text(CHAMPION + "\n")
    return path


@pytest.fixture(scope="module")
def detectors():
    return load_detectors()


@pytest.fixture(scope="module")
def arena():
    return load_arena("paper")


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "khepera_s2r.cli", *map(str, args)]


def run_cli(*args, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout, **kw)


def _default_sigint() -> None:
    # A child of a non-interactive shell may inherit SIGINT ignored; a user's terminal does not.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def url(seed=SEED, pose=POSE_ARG, **faults) -> str:
    query = "&".join([f"seed={seed}", f"pose={pose}"] + [f"{k.replace('_', '-')}={v}"
                                                         for k, v in faults.items()])
    return f"khepera-sim://?{query}"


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
        assert s["action"] in ACTIONS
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


# --- a full deploy ---------------------------------------------------------------------------------

def test_a_deploy_through_the_url_handler(tmp_path, champion, detectors, arena):
    log_path = tmp_path / "url.mcap"
    res = deploy(Program.load(champion), detectors, url(), None, 2.0, PERIOD, log_path,
                 {"perceptrons": "default"}, arena, SEED, echo=lambda *_: None)
    log = read_log(log_path)
    assert res["end"] == "finished" and 18 <= res["steps"] <= 21 and res["link"]["failures"] == 0
    assert_one_record_per_step(log, res["steps"])
    assert_full_step_records(log)
    assert np.median(np.diff(step_times(log))) == pytest.approx(PERIOD, abs=0.005)
    first, last = log.steps[0], log.steps[-1]
    assert first["true_pose"]["x_m"] == pytest.approx(POSE[0], abs=1e-3)
    assert first["odometry"] == pytest.approx(first["true_pose"], abs=1e-3)
    # odometry starts at the tracker's pose and follows it within the motor noise
    travelled = np.hypot(last["true_pose"]["x_m"] - POSE[0], last["true_pose"]["y_m"] - POSE[1])
    drift = np.hypot(last["odometry"]["x_m"] - last["true_pose"]["x_m"],
                     last["odometry"]["y_m"] - last["true_pose"]["y_m"])
    assert travelled > 0.05 and drift < 0.15 * travelled + 0.005
    meta = log.metadata
    assert meta["kind"] == "deploy" and meta["port"] == url() and meta["truth"] == "simulated robot"
    assert meta["program"] == str(Program.load(champion)) and "khepera_s2r_version" in meta
    assert log.events[-1]["text"] == f"deploy finished after {res['steps']} steps; motors told to stop"
    s = summarize(log)
    assert s["control_steps"] == res["steps"] and s["true_pose_known"]
    assert s["link"]["round_trips"] >= 5 * res["steps"]


def test_a_deploy_over_a_pty_stops_the_wheels(tmp_path, detectors, arena):
    log_path = tmp_path / "pty.mcap"
    with PtyFakeRobot(FakeSettings(seed=2, pose=(0.5, 0.5, 0.0))).start() as bot:
        res = deploy(Program.load(LIGHT_SEEKER), detectors, bot.path, None, 2.0, PERIOD, log_path,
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
    monkeypatch.setattr(deploy_module, "TRACKER_TURRET", 7)
    log_path = tmp_path / "real.mcap"
    res = deploy(Program.load(LIGHT_SEEKER), detectors, url(), None, 1.0, PERIOD, log_path, {},
                 arena, SEED, echo=lambda *_: None)
    log = read_log(log_path)
    assert_one_record_per_step(log, res["steps"])
    assert log.metadata["truth"] == "none" and res["steps"] >= 9
    assert all(s["true_pose"] is None and s["distance_to_lamp_m"] is None for s in log.steps)
    assert log.steps[0]["odometry"] == pytest.approx({"x_m": 0, "y_m": 0, "heading_deg": 0},
                                                     abs=1e-3)
    s = summarize(log)
    assert not s["true_pose_known"] and s["hits"] is None and s["link"]["round_trips"] > 0


def test_as_a_new_user_fake_robot_then_deploy_then_review(tmp_path, champion):
    """Three commands as a user types them: the fake robot, a deploy to the port it printed,
    and the review of the log."""
    fake = subprocess.Popen(cli("fake-robot", "--seed", SEED, "--pose", POSE_ARG),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    try:
        assert select.select([fake.stdout], [], [], 30)[0], "fake-robot printed nothing"
        first = fake.stdout.readline()
        assert first.startswith("PORT /dev/pts/"), first
        port = first.split()[1]
        log_path = tmp_path / "X.mcap"
        dep = run_cli("deploy", champion, "--port", port, "--seconds", 3, "--seed", SEED,
                      "--log", log_path)
        assert dep.returncode == 0, dep.stderr
        done = dep.stdout.splitlines()[-1]   # after any overrun warnings
        assert done.startswith("deploy finished: ") and "Traceback" not in dep.stderr
        rev = run_cli("review", log_path, "--json")
        assert rev.returncode == 0, rev.stderr
        fake.send_signal(signal.SIGINT)
        out, err = fake.communicate(timeout=10)
    finally:
        if fake.poll() is None:
            fake.kill()
            fake.wait()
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
def test_a_signal_stops_the_motors_and_finishes_the_log(tmp_path, champion, sig):
    log_path = tmp_path / "sig.mcap"
    with PtyFakeRobot(FakeSettings(seed=3, pose=(0.5, 0.5, 90.0))).start() as bot:
        proc = subprocess.Popen(cli("deploy", champion, "--port", bot.path, "--seconds", 30,
                                    "--log", log_path),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_default_sigint)
        try:
            wait_for(lambda: bot.fake.commands > 60, 30, "deploy never got going")
            assert bot.fake.speeds != (0.0, 0.0)   # it is driving when the signal comes
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert pose_still(bot.fake)
    assert proc.returncode == 0 and err == "", err
    done = out.splitlines()[-1]
    assert done.startswith("deploy interrupted: ")
    log = read_log(log_path)
    steps = int(done.split()[2])
    assert steps >= 8
    assert_one_record_per_step(log, steps)
    assert log.events[-1]["text"] == f"deploy interrupted after {steps} steps; motors told to stop"


# --- what a real cable does ------------------------------------------------------------------------

def run_faulty_deploy(tmp_path, program, seconds, stall_at, rate=0.01):
    """A deploy on a line that drops ``rate`` of the bytes and corrupts ``rate`` more, and
    goes dead for 2 s at ``stall_at``."""
    log_path = tmp_path / "faults.mcap"
    port = url(drop=rate, corrupt=rate, stall_at=stall_at, stall_for=2)
    t0 = time.monotonic()
    r = run_cli("deploy", program, "--port", port, "--seconds", seconds, "--seed", SEED,
                "--log", log_path, timeout=seconds + 60)
    wall = time.monotonic() - t0
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert r.stdout.splitlines()[-1].startswith("deploy finished: ")
    steps = int(r.stdout.splitlines()[-1].split()[2])
    log = read_log(log_path)
    assert_one_record_per_step(log, steps)
    t = step_times(log)
    errors = [e for e in log.events if e["level"] == "ERROR"]
    t_err = (np.array([e["t_ns"] for e in errors]) - log.steps[0]["t_ns"]) / 1e9
    # every period of the stall failed and was logged; steps went on after it
    assert ((t_err > stall_at) & (t_err < stall_at + 2.5)).sum() >= 1
    assert not ((t > stall_at + 0.3) & (t < stall_at + 1.9)).any()
    assert (t > stall_at + 2.5).sum() >= 5
    assert wall < seconds + 15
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


def test_line_faults_and_a_stall_do_not_end_the_run(tmp_path, champion):
    log, steps, errors, _ = run_faulty_deploy(tmp_path, champion, 8, 2)
    # 6 s outside the stall: most of those 60 periods complete (a torn reply costs a timeout)
    assert steps >= 25
    assert all(e["text"].startswith(("link: ", "encoders: ", "tracker: ")) for e in errors)
    link = log.steps[-1]["link"]
    assert link["retries"] > 10 and link["errors"] >= link["retries"]


# The README's reliability table (Workflow 3): fault rate -> steps completed of 600 periods,
# retries, bad replies, worst gap between steps outside the stall (s).
README_RELIABILITY = {0.01: (467, 806, 840, 0.52), 0.005: (532, 436, 446, 0.50)}


@pytest.mark.slow
@pytest.mark.parametrize("rate", [0.01, 0.005])
def test_a_60_s_deploy_with_line_faults_and_a_stall(tmp_path, champion, rate):
    """The README's reliability figures (``pytest -m slow -s`` prints them): 1 % of the bytes
    dropped and 1 % corrupted, or 1 % damaged in all."""
    log, steps, errors, out = run_faulty_deploy(tmp_path, champion, 60, 2, rate)
    link = log.steps[-1]["link"]
    unknown = sum(s["true_pose"] is None for s in log.steps)
    worst = max(s["link"]["latency_ms_max"] for s in log.steps)
    gaps = np.diff(step_times(log))
    overruns = int(out.splitlines()[-1].split()[4])
    print(f"\n60 s deploy, {rate:.1%} drop + {rate:.1%} corruption, 2 s stall at 2 s: {steps} of "
          f"600 periods completed, {overruns} overran; {link['round_trips']} round trips, "
          f"{link['retries']} retries, {link['errors']} bad replies, {len(errors)} error events "
          f"(failed steps or looks); worst answered round trip {worst:.1f} ms; longest gap "
          f"between steps {gaps.max():.2f} s, outside the stall {np.sort(gaps)[-2]:.2f} s; "
          f"{unknown} steps without a tracker pose")
    assert steps >= 300
    # the README's reliability table, each count within three Poisson standard deviations of
    # the events behind it (lost periods, retries, bad replies); the worst gap, a maximum of a
    # few timeouts, at most 0.1 s over the figure (measured on a loaded machine: 0.38 to 0.61 s)
    want_steps, want_retries, want_bad, want_gap = README_RELIABILITY[rate]
    assert abs(steps - want_steps) <= 3 * np.sqrt(600 - want_steps), steps
    assert abs(link["retries"] - want_retries) <= 3 * np.sqrt(want_retries), link["retries"]
    assert abs(link["errors"] - want_bad) <= 3 * np.sqrt(want_bad), link["errors"]
    assert np.sort(gaps)[-2] <= want_gap + 0.1, np.sort(gaps)[-2]


def test_a_disconnect_ends_the_run_cleanly(tmp_path, champion):
    log_path = tmp_path / "lost.mcap"
    r = run_cli("deploy", champion, "--port", url(disconnect_at=1.5), "--seconds", 20,
                "--log", log_path)
    assert r.returncode == LinkError.exit_code and r.stdout == ""
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("khepera-s2r: error: ")
    assert "link lost" in r.stderr and "Traceback" not in r.stderr
    log = read_log(log_path)
    n = len(log.steps)
    assert 10 <= n <= 16  # every step of the 1.5 s before the loss
    assert_one_record_per_step(log, n)
    assert log.events[-1]["level"] == "FATAL"
    assert log.events[-1]["text"] == f"deploy link lost after {n} steps; motors told to stop"
    assert f"stopped after {n} steps" in r.stderr


def test_a_pty_that_vanishes_raises_link_error(tmp_path, champion, detectors, arena):
    log_path = tmp_path / "lost.mcap"
    faults = LineFaults(disconnect_at_s=1.0)
    with PtyFakeRobot(FakeSettings(seed=SEED, pose=POSE, faults=faults)).start() as bot:
        with pytest.raises(LinkError) as e:
            deploy(Program.load(champion), detectors, bot.path, None, 10, PERIOD, log_path, {},
                   arena, SEED, link_timeout_s=0.5, echo=lambda *_: None)
        assert bot.ended == DISCONNECTED
    assert "\n" not in str(e.value) and "Input/output error" in str(e.value)
    log = read_log(log_path)
    assert 8 <= len(log.steps) <= 11
    assert_one_record_per_step(log, len(log.steps))


def test_a_missing_port_is_one_line_and_leaves_no_log(tmp_path, champion):
    # the default log would go to the clone's logs/: a clone of symlinks, to see that it does not
    home, cwd = tmp_path / "clone", tmp_path / "cwd"
    cwd.mkdir()
    home.mkdir()
    for folder in ("hardware", "urdf", "calibration"):
        (home / folder).symlink_to(ROOT / folder)
    r = run_cli("deploy", champion, "--port", "/dev/does-not-exist", "--seconds", 1, cwd=cwd,
                env=os.environ | {"KHEPERA_S2R_HOME": str(home)})
    assert r.returncode == LinkError.exit_code and r.stdout == ""
    assert r.stderr == ("khepera-s2r: error: cannot open serial port /dev/does-not-exist: "
                        "No such file or directory\n")
    assert os.listdir(cwd) == [] and not (home / "logs").exists()   # not even the logs/ folder


def test_an_existing_log_is_refused_before_the_robot_moves(tmp_path, champion):
    log_path = tmp_path / "taken.mcap"
    log_path.write_bytes(b"keep me")
    with PtyFakeRobot(FakeSettings(seed=4)).start() as bot:
        r = run_cli("deploy", champion, "--port", bot.path, "--log", log_path)
        assert pose_still(bot.fake) and bot.fake.pose == (0.5, 0.5, 0.0)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "already exists" in r.stderr
    assert log_path.read_bytes() == b"keep me"


# --- sim-to-fake parity ----------------------------------------------------------------------------

def parity(program, detectors, arena, seed, pose, seconds, tmp_path):
    """The same program, arena, start pose and life seed in ``simulate`` and deployed to the
    fake robot (noise on). The fake's true path is resampled at the deploy's step times: deploy
    logs the pose read right after each step's command, the pose at the step's start, as
    ``simulate``'s path[k] is. Also the sensor readings step by step, up to the first contact
    in the simulation (from then on the paths part by millimetres, see below)."""
    steps = round(seconds / PERIOD)
    with LogWriter(tmp_path / f"sim-{seed}.mcap", "simulate") as sim_log:
        sim = simulate(program, detectors, arena, pose, np.random.SeedSequence(seed), steps,
                       PERIOD, sim_log)
    simmed_steps = read_log(tmp_path / f"sim-{seed}.mcap").steps
    log_path = tmp_path / f"parity-{seed}.mcap"
    res = deploy(program, detectors, url(seed, ",".join(map(str, pose))), None, seconds, PERIOD,
                 log_path, {}, arena, seed, echo=lambda *_: None)
    log = read_log(log_path)
    n = len(log.steps)
    assert res["end"] == "finished" and n >= steps - 1
    fake = np.array([[s["true_pose"]["x_m"], s["true_pose"]["y_m"]] for s in log.steps])
    grid = np.arange(steps + 1) * PERIOD
    t = step_times(log)
    simmed = np.stack([np.interp(t, grid, sim["path"][:, k]) for k in range(2)], axis=1)
    touch = next((k for k, s in enumerate(simmed_steps) if s["collision"]), steps - 1)
    sensed = [max(abs(a - b) for key in ("proximity", "light") for a, b in zip(s[key], f[key]))
              for s, f in zip(simmed_steps[:touch + 1], log.steps)]
    return {"sim_hits": sim["hits"], "fake_hits": sum(s["hit"] >= 0 for s in log.steps),
            "sim_collisions": sim["collisions"],
            "fake_collisions": sum(s["collision"] for s in log.steps),
            "gap_m": np.hypot(*(fake - simmed).T), "sensor_gap_before_touch": max(sensed),
            "steps_before_touch": touch + 1,
            "same_actions": np.mean([s["action"] == f["action"]
                                     for s, f in zip(simmed_steps, log.steps)])}


def test_deployed_to_the_fake_it_behaves_as_simulated(tmp_path, champion, detectors, arena):
    p = parity(Program.load(champion), detectors, arena, SEED, POSE, 5.0, tmp_path)
    assert p["sim_hits"] == p["fake_hits"] == 1
    assert p["sim_collisions"] >= 1 and p["fake_collisions"] >= 1
    # Until the touch the fake reads what the simulation reads, noise and all: the same life
    # seed gives the same sensor, motor and random-move streams (another seed is 15..50 counts
    # off from the first step on).
    assert p["steps_before_touch"] >= 30 and p["sensor_gap_before_touch"] <= 2
    assert p["same_actions"] >= 0.9
    # Step for step the same path. What parts them: the fake moves and resolves contacts in
    # 20 ms ticks, simulate in 100 ms steps (brushing the post parts them by about 3 mm), and a
    # step that lasts a tick more or less (jitter at a tick boundary) by 1.6 mm.
    assert p["gap_m"].mean() < 0.002 and p["gap_m"].max() < 0.01


# The README's parity figures ("No gap of our own making"): hits in 20 s, by seed.
README_PARITY_HITS = {1: 1, 3: 1, 2: 1, 4: 0}


@pytest.mark.slow
@pytest.mark.parametrize("seed,pose", [(1, (0.6, 0.35, -45.0)), (3, (0.5, 0.5, 90.0)),
                                       (2, (0.2, 0.6, -30.0)), (4, (0.3, 0.3, 45.0))])
def test_twenty_seconds_deployed_match_simulate(tmp_path, champion, detectors, arena, seed, pose):
    p = parity(Program.load(champion), detectors, arena, seed, pose, 20.0, tmp_path)
    gap = p["gap_m"]
    print(f"\nseed {seed} pose {pose}: hits sim {p['sim_hits']} fake {p['fake_hits']}, "
          f"collisions sim {p['sim_collisions']} fake {p['fake_collisions']}; path gap mean "
          f"over 5 s {gap[:50].mean() * 1e3:.2f} mm, over 20 s {gap.mean() * 1e3:.1f} mm, "
          f"end {gap[-1] * 1e3:.1f} mm; sensors within {p['sensor_gap_before_touch']} counts "
          f"for the {p['steps_before_touch']} steps before the first touch; "
          f"{p['same_actions']:.0%} of actions the same")
    assert p["sim_hits"] == p["fake_hits"]
    assert p["sensor_gap_before_touch"] <= 2 and gap[:50].mean() < 0.002
    # the README's parity figures: these hits, the same collisions, mean path gaps up to 26 mm
    # (10 mm of tolerance: contacts resolved a few millimetres apart compound over a life) and
    # 96-100 % of actions equal (3 points of tolerance)
    assert p["fake_hits"] == README_PARITY_HITS[seed]
    assert p["sim_collisions"] == p["fake_collisions"]
    assert gap.mean() <= 0.026 + 0.010 and p["same_actions"] >= 0.96 - 0.03
