"""Shared by the calibration tests (tests/jobs/test_calibration*.py and the ``rec`` fixture of
tests/jobs/conftest.py): simulated `record` logs, real MCAP files written by LogWriter from the
simulated robot (an ambient spin with the lamps off, frames labelled with a lamp's bearing), the
rooms they are made in, and the fixed pair of program and perceptrons whose hits a calibration
gives back."""

from __future__ import annotations

import numpy as np

from khepera_s2r.control.episode import Frames, Hold, Simulated, run_episode
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.jobs.calibration import LABELS
from khepera_s2r.logbook.writer import LogWriter
from khepera_s2r.paths import ROOT
from khepera_s2r.sim.world import SimRobot, World

BRIGHT_ROOMS = ("office", "window")
SPOTS = ((0.35, 0.5), (0.65, 0.5), (0.5, 0.65))   # a few spots away from the walls
SPIN_SPEED = 2        # as `record --motion spin`: about one turn in 10 s
PERIOD_NS = 100_000_000
BEARING_DEG = {"target-front": 0, "target-left": 90, "target-right": -90, "target-back": 180}
# The wall follower, the champion of `khepera-s2r evolve` (seed 0, 100 generations of 100, 2000
# steps) with the perceptrons it was evolved with (CHAMPION_PERCEPTRONS, the 1000-frame training
# that calibration/default.json replaced): held-out mean 8.85 hits in `paper`. A fixed pair for the
# tests of what a calibration gives back to a program that relies on its obstacle detectors.
CHAMPION_PERCEPTRONS = ROOT / "tests" / "data" / "champion-perceptrons.json"
WALL_FOLLOWER = ROOT / "tests" / "data" / "wall-follower.sexp"


def ambient_recording(room, path, frames: int = 300, seed: int = 0, spots=SPOTS) -> str:
    """What `record --label ambient --motion spin` gives in ``room`` with its lamps off: the
    robot turning in place at each spot in turn, one frame per 100 ms."""
    dark = room.with_lamps(False)
    with LogWriter(path, "record", {"label": "ambient", "motion": "spin", "arena": room.name,
                                    "simulated": True}) as log:
        t = 0
        for k, (x, y) in enumerate(spots):
            robot = SimRobot(dark, (x, y, 0.0), np.random.SeedSequence([seed, k]))
            robot.drive(-SPIN_SPEED, SPIN_SPEED)
            for _ in range(frames * (k + 1) // len(spots) - frames * k // len(spots)):
                f = robot.read()
                log.write_frame(t, {"proximity": f.proximity, "light": f.light, "label": "ambient"})
                robot.wait(PERIOD_NS / 1e9)
                t += PERIOD_NS
            robot.close()
    return str(path)


PLACES = ((0.3, 0.3, 0.0), (0.7, 0.5, 90.0), (0.4, 0.75, 180.0))   # where fit-room's spins stand


def spin_recording(room, path, pose, seconds: float = 30, seed: int = 0) -> str:
    """What `record --pose X,Y,DEG --label ambient --motion spin` gives in ``room`` with its
    lamps off, through the episode loop and its recorder at the simulated robot's own pace: each
    frame with the odometry's pose from ``pose``."""
    robot = SimRobot(room.with_lamps(False), pose, seed)
    meta = {"label": "ambient", "motion": "spin", "seconds": seconds, "period_s": 0.1,
            "pose": ",".join(f"{v:g}" for v in pose), "simulated": True}
    try:
        with LogWriter(path, "record", meta) as log:
            run_episode(robot, Hold(-SPIN_SPEED, SPIN_SPEED), Simulated(0.1),
                        Frames("ambient", log, pose, True), seconds=seconds)
    finally:
        robot.close()
    return str(path)


def labelled_recording(room, path, label: str, frames: int = 60, seed: int = 0) -> str:
    """Lamp 0 lit, at the label's bearing (within 20 degrees) and 15-35 cm from the robot."""
    rng = np.random.default_rng([seed, LABELS.index(label)])
    lamp = room.lamps[0]
    toward = np.arctan2(room.height_m / 2 - lamp.y_m, room.width_m / 2 - lamp.x_m)
    d, phi = rng.uniform(0.15, 0.35, frames), toward + rng.uniform(-0.5, 0.5, frames)
    x, y = lamp.x_m + d * np.cos(phi), lamp.y_m + d * np.sin(phi)
    bearing = np.radians(BEARING_DEG[label] + rng.uniform(-20, 20, frames))
    heading = np.degrees(np.arctan2(lamp.y_m - y, lamp.x_m - x) - bearing)
    world = World(room, frames)
    world.reset(np.stack([x, y, heading], axis=1), np.random.SeedSequence([seed, 99]).spawn(frames))
    prox, light = world.read()
    world.close()
    with LogWriter(path, "record", {"label": label, "motion": "still", "simulated": True}) as log:
        for i in range(frames):
            log.write_frame(i * PERIOD_NS, {"proximity": prox[i], "light": light[i], "label": label})
    return str(path)


def _default():
    return load_detectors()
