"""``check_robot``: the robot contract (``khepera_s2r.robot.Robot``) as an executable
specification, as Gymnasium's ``check_env`` is for environments. Any body can be run through it:
the simulated robot, the serial robot on the fake robot (pty or ``khepera-sim://``), the real one.
It drives the robot for about a second (forward, then a turn), so give it room."""

from __future__ import annotations

import numpy as np

from .robot import Frame, Truth, profile


class ContractError(AssertionError):
    """A robot does not keep the contract; the message says which clause."""


def _require(ok: bool, clause: str) -> None:
    if not ok:
        raise ContractError(clause)


def _check_frame(frame, clause: str) -> None:
    pr = profile()
    _require(isinstance(frame, Frame), f"{clause}: read() returns a Frame")
    _require(isinstance(frame.t_ns, (int, np.integer)), f"{clause}: t_ns is an integer")
    for name, values, hi in (("proximity", frame.proximity, pr.prox_max),
                             ("light", frame.light, pr.light_max)):
        v = np.asarray(values)
        _require(v.shape == (8,), f"{clause}: {name} has 8 values")
        _require(np.issubdtype(v.dtype, np.integer), f"{clause}: {name} values are integers")
        _require(bool(((v >= 0) & (v <= hi)).all()), f"{clause}: {name} values are in 0..{hi}")


def _check_truth(truth, clause: str) -> None:
    if truth is None:
        return
    _require(isinstance(truth, Truth), f"{clause}: truth() returns a Truth or None")
    _require(all(np.isfinite(truth.pose)), f"{clause}: the true pose is finite")
    for name in ("collisions", "hits"):
        v = getattr(truth, name)
        _require(v is None or (isinstance(v, int) and v >= 0), f"{clause}: {name} is None or >= 0")


def check_robot(robot, period_s: float = 0.1) -> dict:
    """Run the contract's clauses against ``robot`` (which it closes); returns what it saw. Raises
    ``ContractError`` naming the first clause broken."""
    first = robot.read()
    _check_frame(first, "read")
    truth0 = robot.truth()
    _check_truth(truth0, "truth")
    travel0 = robot.travel()
    _require(travel0 is None or len(travel0) == 2, "travel() gives (left_m, right_m) or None")
    for bad in (-0.1,):
        try:
            robot.wait(bad)
        except ValueError:
            pass
        else:
            raise ContractError("wait() refuses negative seconds with ValueError")
    robot.wait(0)
    cap = profile().command_max_units
    t = [first.t_ns]
    for left, right in [(cap, cap)] * 5 + [(-cap // 2, cap // 2)] * 5:
        robot.drive(left, right)
        robot.wait(period_s)
        frame = robot.read()
        _check_frame(frame, "read after drive")
        t.append(frame.t_ns)
    dt = np.diff(t) / 1e9
    _require(bool((dt > 0).all()), "time moves on: each read after wait(period) is later")
    _require(bool(np.median(dt) >= 0.9 * period_s), "wait(period) lets at least the period pass")
    truth1 = robot.truth()
    _check_truth(truth1, "truth after driving")
    travel1 = robot.travel()
    if travel0 is not None:
        _require(travel1 is not None and len(travel1) == 2, "travel() stays available")
        moved = travel1[0] - travel0[0], travel1[1] - travel0[1]
        # 5 periods forward at the cap, then 5 turning left: the right wheel went further
        _require(moved[1] > 0 and moved[1] > moved[0], "travel() counts the wheels' turns")
    if truth0 is not None and truth1 is not None:
        _require(np.hypot(truth1.x_m - truth0.x_m, truth1.y_m - truth0.y_m) > 0.005,
                 "drive() moves the robot (the true pose changed)")
        _require((truth1.collisions or 0) >= (truth0.collisions or 0), "counts never decrease")
    robot.drive(0, 0)
    robot.close()
    robot.close()   # twice is safe
    return {"period_s": float(np.median(dt)), "truth": truth1, "travel": travel1}
