"""One life of a program on the simulated robot, through the same episode loop and runner that
drive the real robot, optionally logged to MCAP step by step."""

from __future__ import annotations

import numpy as np

from .control.episode import run_episode
from .control.perceptron import Detectors
from .control.program import Program
from .control.runner import Runner
from .logbook import LogWriter
from .sim.arena import Arena
from .sim.world import SimRobot


def simulate(program: Program, detectors: Detectors, arena: Arena, pose, seed,
             steps: int = 2000, period_s: float = 0.1, log: LogWriter | None = None,
             mode: str = "kinematic", t0_ns: int = 0, task: str = "lamps") -> dict:
    """Live one life; returns fitness, the task's count (``hits``), collisions and the path
    (steps + 1, 3). Log times are simulated time plus ``t0_ns``."""
    with SimRobot(arena, tuple(pose), seed, mode=mode, task=task) as robot:
        if log:
            log.write_scene(t0_ns, arena.describe())
        ep = run_episode(robot, Runner(program, detectors, seed), period_s, steps=steps, log=log,
                         arena=arena, t0_ns=t0_ns)
        return {"fitness": float(robot.task.fitness([robot.collisions], steps)[0]),
                "hits": int(robot.task.score[0]), "collisions": robot.collisions, "steps": steps,
                "path": np.array(ep.path)}
