"""One episode loop for every robot (``khepera_s2r.robot.Robot``): ``simulate``, ``deploy`` and
``record`` all run here, so a deploy exercises every line a simulation does.

A step: the controller reads a frame, decides and drives; then the loop observes (the encoders for
odometry, ``truth()`` where known) and lets the rest of the period pass. The step's log record holds
what the robot sensed, decided and commanded at the read, where it was then, and what its command
led to by the next observation (a collision's onset, a lamp hit), so the log counts exactly what
the task counted.

The loop is told what paces it and what records it. Pace: ``Simulated`` lets the robot's own clock
run one period per step (``wait(period)``); ``RealTime`` sleeps to the next period boundary,
counts overruns and survives a flaky link: a step whose exchange fails is lost, and only a link
silent for ``link_timeout_s`` (or a port that vanished) ends the run, as "link lost" with the
``LinkError`` in ``Episode.error``. Ctrl-C and SIGTERM end a real-time run as "interrupted".
Record: ``Steps`` logs each step (and follows the pose), ``Frames`` logs labelled sensor frames
(a recording for calibration).
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from dataclasses import dataclass, field

from ..errors import LinkError, PortLost
from ..logbook.messages import pose2d, step_message
from ..logbook.writer import LogWriter
from ..robot import Frame, Robot, Truth
from ..tasks import nearest_lamp
from .odometry import Odometry

class Stop(Exception):
    """SIGTERM, turned into an orderly stop."""


@contextlib.contextmanager
def _sigterm_stops():
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Stop()
    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@dataclass
class Episode:
    steps: int = 0                  # complete steps (each logged)
    overruns: int = 0
    end: str = "finished"           # finished, interrupted, link lost
    start: Truth | None = None
    truth: Truth | None = None      # at the end
    path: list = field(default_factory=list)   # true poses at each step's read, then at the end
    error: LinkError | None = None  # why the link was lost


class Hold:
    """A controller that holds one command and only reads (``record``): steps give frames."""

    def __init__(self, left: int, right: int):
        self.command = (left, right)
        self.steps = 0

    def step(self, robot: Robot) -> Frame:
        if self.steps == 0:
            robot.drive(*self.command)
        self.steps += 1
        return robot.read()


# ---- what paces the loop ----------------------------------------------------------------------

class Simulated:
    """The robot's own clock runs one period per step; a link error is not survived."""

    tolerates_link_errors = False

    def __init__(self, period_s: float):
        if not period_s > 0:
            raise ValueError(f"period must be > 0 s, got {period_s!r}")
        self.period_s = period_s

    def stops(self):
        return contextlib.nullcontext()

    def begin(self) -> None:
        pass

    def elapsed_s(self, ep: Episode) -> float:
        return ep.steps * self.period_s

    def failed(self, e: LinkError, robot: Robot, ep: Episode, log, since) -> None:
        raise e

    def answered(self) -> None:
        pass

    def next(self, robot: Robot, ep: Episode, log, since) -> None:
        robot.wait(self.period_s)


class RealTime(Simulated):
    """Wall-clock periods: overruns counted (and told to ``echo``), a failed step lost, a link
    silent for ``link_timeout_s`` (or a port that vanished) the end; SIGTERM stops the loop."""

    tolerates_link_errors = True

    def __init__(self, period_s: float, link_timeout_s: float = 5.0, echo=None):
        super().__init__(period_s)
        self.link_timeout_s, self.echo = link_timeout_s, echo

    def stops(self):
        return _sigterm_stops()

    def begin(self) -> None:
        self.clock0 = self.deadline = self.last_ok = time.monotonic()

    def elapsed_s(self, ep: Episode) -> float:
        return time.monotonic() - self.clock0

    def failed(self, e: LinkError, robot: Robot, ep: Episode, log, since) -> None:
        _event(log, since(), "ERROR", f"link: {e}")
        if isinstance(e, PortLost) or time.monotonic() - self.last_ok > self.link_timeout_s:
            raise LinkError(f"{e} (nothing answered for {self.link_timeout_s:g} s; "
                            f"stopped after {ep.steps} steps)") from None
        self.deadline = _pace(robot, self.deadline, self.period_s)

    def answered(self) -> None:
        self.last_ok = time.monotonic()

    def next(self, robot: Robot, ep: Episode, log, since) -> None:
        late = time.monotonic() - self.deadline - self.period_s
        if late > 0:
            ep.overruns += 1
            _overrun(log, self.echo, since(), late, ep.overruns, self.period_s)
        self.deadline = _pace(robot, self.deadline, self.period_s)


# ---- what records it ----------------------------------------------------------------------------

class Frames:
    """A recording: each step's sensor frame with ``label`` and the odometry's pose from
    ``pose`` (where the robot was put), the encoders read each step when ``turning`` (else
    the robot stands still and the pose stands)."""

    def __init__(self, label: str, log: LogWriter | None = None, pose=(0.0, 0.0, 0.0),
                 turning: bool = False):
        self.label, self.log, self.turning = label, log, turning
        self.odo = Odometry(pose)

    def begin(self, robot: Robot, ep: Episode) -> None:
        _feed(self.odo, robot, self.log, 0)

    def step(self, robot: Robot, rec, t: int, ep: Episode) -> None:
        odom = _feed(self.odo, robot, self.log, t) if self.turning else self.odo.pose
        if self.log:
            self.log.write_frame(t, {"proximity": rec.proximity.tolist(),
                                     "light": rec.light.tolist(), "label": self.label,
                                     "odometry": pose2d(odom)})

    def end(self, robot: Robot, ep: Episode) -> None:
        ep.truth = ep.start


class Steps:
    """Each step's record (``logbook.step_message``), written once the next observation says what
    its command led to; the true pose followed where known. ``arena`` (the one the robot is in)
    gives the lamp distances; ``link`` is a callable giving the link's statistics for each
    record. A step plan for a slow line: ``encoders_at(step)`` says whether to read the encoders
    (between readings the odometry's estimate stands), ``check = (at(step), what, fn)`` a look
    taken after the command on the steps ``at`` names (a failure is logged, the step goes on)."""

    def __init__(self, log: LogWriter | None = None, arena=None, link=None, encoders_at=None,
                 check=None):
        self.log, self.arena, self.link = log, arena, link
        self.encoders_at, self.check = encoders_at, check
        self.pending = None

    def begin(self, robot: Robot, ep: Episode) -> None:
        ep.start = self.prev = _look(robot.truth, self.log, 0, "tracker")
        self.odo = Odometry(self.prev.pose if self.prev else (0.0, 0.0, 0.0))
        _feed(self.odo, robot, self.log, 0)

    def step(self, robot: Robot, rec, t: int, ep: Episode) -> None:
        log, check = self.log, self.check
        if check and check[0](ep.steps):
            _look(check[2], log, t, check[1])
        if self.encoders_at is None or self.encoders_at(ep.steps):
            odom = _feed(self.odo, robot, log, t)
        else:
            odom = self.odo.pose
        now = _look(robot.truth, log, t, "tracker")
        if self.pending and log:
            self._finish(now)
        if now:
            ep.path.append(now.pose)
            self.prev = now
        self.pending = (rec, t, now.pose if now else None, odom)

    def end(self, robot: Robot, ep: Episode) -> None:
        if self.pending is not None:   # the last step's record, with what its command led to
            last = None if ep.end == "link lost" else _look(robot.truth, self.log,
                                                             self.pending[1], "tracker")
            if last:
                ep.path.append(last.pose)
            if self.log:
                self._finish(last)
            self.prev = last or self.prev
        ep.truth = self.prev

    def _finish(self, now: Truth | None) -> None:
        """Write the previous step's record, with what its command led to."""
        rec, t, pose, odom = self.pending
        log, arena = self.log, self.arena
        collided, hit = _events(self.prev, now, arena)
        near = nearest_lamp(arena, pose) if arena is not None and pose else None
        log.write_step(t, step_message(rec, odom, pose, self.link() if self.link else None,
                                       collided, hit, near[1] if near else None))
        if collided:
            log.write_event(t, "WARNING", f"collision at step {rec.step}")
        if hit >= 0:
            log.write_event(t, "INFO", f"hit lamp {hit} at step {rec.step}")


# ---- the loop -----------------------------------------------------------------------------------

def run_episode(robot: Robot, controller, pace: Simulated, record: Steps | Frames, *,
                steps: int | None = None, seconds: float | None = None,
                t0_ns: int = 0) -> Episode:
    """Run ``controller`` (``Runner``, or ``Hold`` for a recording) on ``robot`` for ``steps``
    steps or ``seconds`` of the robot's time, paced by ``pace`` and recorded by ``record``. Log
    times are the robot's, from its first read, plus ``t0_ns``."""
    ep = Episode()
    record.begin(robot, ep)
    pace.begin()
    first_ns: int | None = None

    def since() -> int:
        return _since(first_ns, t0_ns)

    def done() -> bool:
        return (steps is not None and ep.steps >= steps) or (
            seconds is not None and pace.elapsed_s(ep) >= seconds)

    try:
        with pace.stops():
            while not done():
                try:
                    rec = controller.step(robot)
                except LinkError as e:
                    pace.failed(e, robot, ep, record.log, since)
                    continue
                pace.answered()
                first_ns = rec.t_ns if first_ns is None else first_ns
                record.step(robot, rec, rec.t_ns - first_ns + t0_ns, ep)
                ep.steps += 1
                pace.next(robot, ep, record.log, since)
    except (KeyboardInterrupt, Stop):
        ep.end = "interrupted"
    except LinkError as e:
        if not pace.tolerates_link_errors:
            raise
        ep.end, ep.error = "link lost", e
    finally:
        record.end(robot, ep)
    return ep


def _since(first_ns, t0_ns) -> int:
    return t0_ns + (time.monotonic_ns() - first_ns if first_ns is not None else 0)


def _event(log, t, level, text) -> None:
    if log:
        log.write_event(max(0, t), level, text)


def _look(fn, log, t, what):
    """A read that may fail without failing the step: it is logged and left empty."""
    try:
        return fn()
    except LinkError as e:
        _event(log, t, "ERROR", f"{what}: {e}")
        return None


def _feed(odo: Odometry, robot: Robot, log, t):
    travel = _look(robot.travel, log, t, "encoders")
    return odo.update(*travel) if travel else None


def _events(before: Truth | None, after: Truth | None, arena) -> tuple[bool, int]:
    """(a collision began, the lamp hit or -1) between two observations."""
    if before is None or after is None:
        return False, -1
    collided = (after.collisions or 0) > (before.collisions or 0)
    hit = -1
    if (after.hits or 0) > (before.hits or 0) and arena is not None:
        near = nearest_lamp(arena, after.pose)   # a hit happens at the lamp
        hit = near[0] if near else -1
    return collided, hit


def _overrun(log, echo, t, late, overruns, period_s) -> None:
    if overruns in (1, 10, 100) or overruns % 1000 == 0:
        text = (f"control period overrun by {late * 1e3:.0f} ms ({overruns} so far): "
                f"the link cannot keep {period_s} s")
        _event(log, t, "WARNING", text)
        if echo:
            echo(f"warning: {text}")


def _pace(robot: Robot, deadline: float, period_s: float) -> float:
    """Wait to the next period boundary; after an overrun, start counting afresh."""
    nxt = deadline + period_s
    delay = nxt - time.monotonic()
    if delay > 0:
        robot.wait(delay)
        return nxt
    return time.monotonic()

