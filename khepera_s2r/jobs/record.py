"""``khepera-s2r record``: sensor frames for calibration at one per period, the robot still or
spinning in place (its odometry with each frame), over ``SerialRobot`` and the shared episode loop,
logged to MCAP as they come.
``run`` records; ``text`` is the command's line."""

from __future__ import annotations

from pathlib import Path

from ..control.episode import Frames, Hold, RealTime, run_episode
from ..errors import InputError
from ..logbook.schemas import FRAME_LABELS as LABELS
from .deploy import check_period, open_logged

SPIN_SPEED = 2   # record --motion spin: wheel speeds (-2, 2), about 35 degrees a second


def run(port: str, baud: int | None, seconds: float, label: str, motion: str,
        out: str | Path, period_s: float = 0.1, overwrite: bool = False,
        pose: tuple[float, float, float] | None = None) -> dict:
    """Record sensor frames at one per period, the robot still or spinning in place. ``label``
    is one calibration knows (``logbook.FRAME_LABELS``). ``pose``: where the robot was put
    (x_m, y_m, heading_deg in the arena's frame), which makes each frame's odometry a pose in
    the arena (``fit-room`` needs it); without it the odometry starts at (0, 0, 0)."""
    if motion not in ("still", "spin"):
        raise InputError("--motion", f"{motion!r} is not still or spin")
    if label not in LABELS:
        raise InputError("--label", f"{label!r} is not one of {', '.join(LABELS)}")
    check_period(period_s, seconds)
    meta = {"label": label, "motion": motion, "seconds": seconds, "period_s": period_s}
    if pose is not None:
        meta["pose"] = ",".join(f"{v:g}" for v in pose)
    robot, log = open_logged(port, baud, out, "record", meta, False, overwrite)
    hold = Hold(*((-SPIN_SPEED, SPIN_SPEED) if motion == "spin" else (0, 0)))
    try:
        frames = Frames(label, log, pose or (0.0, 0.0, 0.0), turning=motion == "spin")
        ep = run_episode(robot, hold, RealTime(period_s), frames, seconds=seconds)
        if ep.error:
            raise ep.error
    finally:
        robot.close()
        log.close()
    return {"frames": ep.steps, "label": label, "out": str(out)}


def text(res: dict) -> str:
    return f"recorded {res['frames']} frames labelled {res['label']!r} into {res['out']}"
