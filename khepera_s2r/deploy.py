"""The real-time control loop on hardware (``deploy``) and sensor recording for calibration
(``record``), both over ``SerialRobot`` and both logging to MCAP as they go.

Deploy runs the program through the same ``Runner`` as the simulator, once per control period,
planned at the start for the line's baud (``hardware.linetime``: a longer period, encoders and
the speed read-back on alternate steps, or a refusal).
A step is complete once its sensors were read and its command answered; every complete step is
logged, numbered from 0 without gaps (a failed look at the encoders or the tracker only leaves
its fields empty). A step whose exchange fails is tried again at the next period (the robot
keeps its last command meanwhile); only a link that has answered nothing for ``link_timeout_s``,
or a port that vanished, ends the run: the motors are told to stop, the log is closed, and ``LinkError`` is raised.
Ctrl-C and SIGTERM stop the motors and finish the log.
"""

from __future__ import annotations

import contextlib
import math
import re
import signal
import time
from dataclasses import asdict
from pathlib import Path

from .control.perceptron import Detectors
from .control.program import Program
from .control.runner import Runner
from .calibration import LABELS
from .errors import InputError, KheperaError, LinkError, PortLost
from .hardware.fake_robot import TRACKER_TURRET, tracker_check
from .hardware.linetime import plan_step
from .hardware.serial_robot import SerialRobot
from .logbook import LogWriter
from .robot import Odometry, profile
from .simulate import nearest_lamp, nearest_lamp_m, step_record

SPIN_SPEED = 2   # record --motion spin: wheel speeds (-2, 2), about 35 degrees a second
_SIGNED = re.compile(r"-?[0-9]+")   # a garbled tracker field can read "--48"


class Stop(Exception):
    """SIGTERM, turned into an orderly stop."""


@contextlib.contextmanager
def _sigterm_stops():
    def handler(signum, frame):
        raise Stop()
    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _link(robot: SerialRobot) -> dict:
    s = robot.stats
    nan = lambda v: None if math.isnan(v) else round(v, 3)   # noqa: E731
    return {"round_trips": s.round_trips, "retries": s.retries,
            "errors": sum(s.errors.values()) + s.failures,
            "latency_ms_p50": nan(s.latency_p50_ms), "latency_ms_p95": nan(s.latency_p95_ms),
            "latency_ms_max": nan(s.latency_max_ms), "speed_checks": s.speed_checks,
            "repairs": s.repairs, "line_use": s.line_use}


class Truth:
    """Ground truth from the fake robot's simulated overhead tracker (turret T,254): the true pose
    and the simulator's collision and hit counts, each reply carrying a check sum (the protocol
    has none, and a reply that lost a digit still parses). A real robot does not answer it, and
    then the log carries odometry only."""

    def __init__(self, robot: SerialRobot, arena):
        self.robot, self.arena = robot, arena
        self.start = self._counts = None  # the first pose, for odometry to start from
        try:
            reading = self._checked(tries=8)  # a bad line must not cost the whole run its truth
        except LinkError:  # no such turret: a real robot
            reading = None
        if reading:
            self.start, self._counts = reading[0], reading[1:]

    def __bool__(self) -> bool:
        return self.start is not None

    def _checked(self, tries: int = 4):
        """((x_m, y_m, heading_deg), collisions, hits) from the first reply whose sum checks,
        or None."""
        for _ in range(tries):
            fields = self.robot.command("T", TRACKER_TURRET, line=False)
            if len(fields) == 7 and all(_SIGNED.fullmatch(str(v)) for v in fields[1:]):
                *values, check = (int(v) for v in fields[1:])
                if tracker_check(values) == check:
                    x, y, h, cols, hits = values
                    return (x / 1e6, y / 1e6, h / 1e3), cols, hits
        return None

    def sample(self):
        """(pose or None, a collision began since the last reading, lamp hit since then or -1)."""
        reading = self._checked()
        if reading is None:
            return None, False, -1
        pose, cols, hits = reading
        before = self._counts or (cols, hits)
        self._counts = (cols, hits)
        near = nearest_lamp(self.arena, pose)
        hit = near[0] if hits > before[1] and near else -1   # a hit happens at the lamp
        return pose, cols > before[0], hit


def deploy(program: Program, detectors: Detectors, port: str, baud: int | None, seconds: float,
           period_s: float, log_path: str | Path, metadata: dict, arena, seed: int = 0,
           link_timeout_s: float = 5.0, echo=print, keep_period: bool = False) -> dict:
    """Run ``program`` on the robot at ``port`` for ``seconds``; ``arena`` is the one the robot
    is in (for the log's scene and, with ground truth, lamp distances). ``seed`` is the life
    seed: given the fake robot's seed too, the controller's random moves are those ``simulate``
    draws with that seed. Step times are those of the sensor reads. The period is planned for the
    line first (``linetime.plan_step``): it may be lengthened, or with ``keep_period`` refused."""
    pr = profile()
    plan = plan_step(period_s, pr.baud if baud is None else baud, seconds, keep_period)
    period_s = plan.period_s
    robot = SerialRobot(port, baud)
    echo(plan.describe())
    truth = Truth(robot, arena)
    meta = {"program": str(program), "port": port, "baud": robot.baud, "period_s": period_s,
            "seconds": seconds, "seed": seed, "truth": "simulated robot" if truth else "none",
            "link_plan": plan.as_dict()} | metadata
    try:
        log = LogWriter(log_path, "deploy", meta)
    except KheperaError:
        robot.close()
        raise
    runner = Runner(program, detectors, seed)
    steps = overruns = 0
    end = "finished"
    t0 = time.monotonic_ns()

    def now_ns() -> int:
        return time.monotonic_ns() - t0

    def look(what: str, t: int, fn):
        """A read that may fail without failing the step: its fields are left empty."""
        try:
            return fn()
        except LinkError as e:
            log.write_event(t, "ERROR", f"{what}: {e}")
            return None

    try:
        log.write_scene(0, arena.describe())
        robot.set_encoders(0, 0)
        odo = Odometry(truth.start or (0.0, 0.0, 0.0))
        odo.update(0.0, 0.0)
        deadline = last_ok = time.monotonic()
        with _sigterm_stops():
            try:
                while now_ns() < seconds * 1e9:
                    try:
                        rec = runner.step(robot)
                    except LinkError as e:
                        log.write_event(now_ns(), "ERROR", f"link: {e}")
                        if isinstance(e, PortLost) or time.monotonic() - last_ok > link_timeout_s:
                            raise LinkError(f"{e} (nothing answered for {link_timeout_s:g} s; "
                                            f"stopped after {steps} steps)") from None
                        deadline = _pace(deadline, period_s)
                        continue
                    last_ok = time.monotonic()
                    t = rec.t_ns - t0
                    if plan.check_at(steps):
                        look("speed check", t, robot.check_speed)
                    if plan.encoders_at(steps):
                        enc = look("encoders", t, robot.encoders)
                        odom = odo.update(enc[0] * pr.pulse_m, enc[1] * pr.pulse_m) if enc else None
                    else:  # the plan skips the encoders this step: the estimate stands
                        odom = odo.pose
                    seen = look("tracker", t, truth.sample) if truth else None
                    pose, collided, hit = seen or (None, False, -1)
                    dist = nearest_lamp_m(arena, pose)
                    log.write_step(t, step_record(rec, odom, pose, _link(robot), collided, hit, dist))
                    if hit >= 0:
                        log.write_event(t, "INFO", f"hit lamp {hit} at step {rec.step}")
                    if collided:
                        log.write_event(t, "WARNING", f"collision at step {rec.step}")
                    steps += 1
                    late = time.monotonic() - deadline - period_s
                    if late > 0:
                        overruns += 1
                        if overruns in (1, 10, 100) or overruns % 1000 == 0:
                            text = (f"control period overrun by {late * 1e3:.0f} ms ({overruns} so far): "
                                    f"the link at {robot.baud} baud did not keep {period_s} s "
                                    "(retries, slow replies: what the plan could not foresee)")
                            log.write_event(now_ns(), "WARNING", text)
                            echo(f"warning: {text}")
                    deadline = _pace(deadline, period_s)
            except (KeyboardInterrupt, Stop):
                end = "interrupted"
    except LinkError:
        end = "link lost"
        raise
    finally:
        try:
            robot.close()
        finally:
            try:
                log.write_event(now_ns(), "FATAL" if end == "link lost" else "INFO",
                                f"deploy {end} after {steps} steps; motors told to stop")
            finally:
                log.close()
    return {"steps": steps, "overruns": overruns, "end": end, "link": asdict(robot.stats),
            "log": str(log_path)}


def _pace(deadline: float, period_s: float) -> float:
    """Sleep to the next period boundary; after an overrun, start counting afresh."""
    nxt = deadline + period_s
    delay = nxt - time.monotonic()
    if delay > 0:
        time.sleep(delay)
        return nxt
    return time.monotonic()


def record(port: str, baud: int | None, seconds: float, label: str, motion: str,
           out: str | Path, period_s: float = 0.1) -> dict:
    """Record sensor frames at one per period, the robot still or spinning in place. ``label``
    is one calibration knows (``calibration.LABELS``)."""
    if motion not in ("still", "spin"):
        raise InputError("--motion", f"{motion!r} is not still or spin")
    if label not in LABELS:
        raise InputError("--label", f"{label!r} is not one of {', '.join(LABELS)}")
    robot = SerialRobot(port, baud)
    try:
        log = LogWriter(out, "record", {"label": label, "motion": motion, "port": port,
                                        "baud": robot.baud, "seconds": seconds,
                                        "period_s": period_s})
    except KheperaError:
        robot.close()
        raise
    frames = 0
    try:
        robot.drive(*((-SPIN_SPEED, SPIN_SPEED) if motion == "spin" else (0, 0)))
        t0 = time.monotonic_ns()
        deadline = time.monotonic()
        with _sigterm_stops():
            try:
                while (time.monotonic_ns() - t0) / 1e9 < seconds:
                    f = robot.read()
                    log.write_frame(f.t_ns - t0, {"proximity": f.proximity.tolist(),
                                                  "light": f.light.tolist(), "label": label})
                    frames += 1
                    deadline = _pace(deadline, period_s)
            except (KeyboardInterrupt, Stop):
                pass
    finally:
        robot.close()
        log.close()
    return {"frames": frames, "label": label, "out": str(out)}
