"""``khepera-s2r simulate``: one life of a program on the simulated robot, through the same episode
loop and runner that drive the real robot, optionally logged to MCAP step by step (and served
live). ``simulate`` lives a life; ``run`` is the command (the program, the start, the log and its
metadata), ``text`` its line."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..control.episode import Simulated, Steps, run_episode
from ..control.perceptron import Detectors, detectors_source, program_detectors
from ..control.program import Program
from ..control.runner import Runner
from ..evolve.lives import start_pose
from ..live import serving
from ..logbook.writer import LogWriter
from ..seeding import START, child
from ..sim.arena import Arena, load_arena
from ..sim.world import SimRobot, parse_pose
from ..tasks import TASKS


def simulate(program: Program, detectors: Detectors, arena: Arena, pose, seed,
             steps: int = 2000, period_s: float = 0.1, log: LogWriter | None = None,
             mode: str = "kinematic", t0_ns: int = 0, task: str = "lamps",
             wall_clock: bool = False) -> dict:
    """Live one life; returns fitness, the task's count (``hits``), collisions and the path
    (steps + 1, 3). Log times are simulated time plus ``t0_ns``. ``wall_clock``: the life takes
    its simulated time on the wall clock too (for a viewer), the same life."""
    with SimRobot(arena, tuple(pose), seed, mode=mode, task=task) as robot:
        if wall_clock:
            robot.wait = _on_the_wall_clock(robot.wait)
        if log:
            log.write_scene(t0_ns, arena.describe())
        ep = run_episode(robot, Runner(program, detectors, seed), Simulated(period_s),
                         Steps(log, arena), steps=steps, t0_ns=t0_ns)
        return {"fitness": float(robot.task.fitness([robot.collisions], steps)[0]),
                "hits": int(robot.task.score[0]), "collisions": robot.collisions, "steps": steps,
                "path": np.array(ep.path)}


def _on_the_wall_clock(wait):
    """``wait``, then sleep until as much wall time has passed as simulated time."""
    start, simulated = time.monotonic(), 0.0

    def paced(seconds: float) -> None:
        nonlocal simulated
        wait(seconds)
        simulated += seconds
        time.sleep(max(0.0, start + simulated - time.monotonic()))
    return paced


@dataclass(frozen=True)
class Lived:
    """What ``simulate`` prints: ``summary`` is its JSON (fitness, the task's count by its name,
    collisions, steps, the start pose)."""

    summary: dict
    score_name: str
    log: str | None


def run(program_file, arena_name: str = "paper", steps: int = 2000, seed: int = 0,
        pose: str | None = None, period_s: float = 0.1, mode: str = "kinematic",
        perceptrons=None, calibration=None, log_path=None, overwrite: bool = False,
        task: str = "lamps", live_address: str | None = None) -> Lived:
    """The life of the program in ``program_file`` from ``pose`` (``X,Y,DEG``; else a random
    start drawn from ``seed``), logged to ``log_path`` and served live at ``live_address`` if
    given; watched live, the life takes its time on the wall clock."""
    with serving(live_address) as live:
        prog = Program.load(program_file)
        det = program_detectors(program_file, perceptrons, calibration)
        arena = load_arena(arena_name)
        root = np.random.SeedSequence(seed)
        start = parse_pose(pose) if pose else start_pose(arena, child(root, START))
        log = None
        if log_path or live:
            log = LogWriter(log_path, "simulate", overwrite=overwrite, tee=live, metadata={
                "program": str(prog), "arena": arena.name, "seed": seed, "steps": steps,
                "perceptrons": detectors_source(program_file, perceptrons),
                "calibration": str(calibration or ""), "start_pose": list(map(float, start))})
        try:
            res = simulate(prog, det, arena, start, root, steps, period_s, log, mode, task=task,
                           wall_clock=live is not None)
        finally:
            if log:
                log.close()
    out = {k: res[k] for k in ("fitness", "hits", "collisions", "steps")}
    score = TASKS[task].score_name
    if task != "lamps":   # the task's count: cells visited
        out[score] = out.pop("hits")
    out["start_pose"] = dict(zip(("x_m", "y_m", "heading_deg"), map(float, start)))
    return Lived(out, score, str(log_path) if log_path else None)


def text(lived: Lived) -> str:
    s, score = lived.summary, lived.score_name
    x, y, h = s["start_pose"].values()
    line = (f"fitness {s['fitness']:.4f}  {score} {s[score]}  collisions {s['collisions']}  "
            f"({s['steps']} steps from x={x:.2f} y={y:.2f} heading={h:.0f})")
    return line + (f"\nlog: {lived.log}" if lived.log else "")
