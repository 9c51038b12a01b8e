"""``khepera-s2r bench``: robot move steps per second, measured in one run, for the naive way
(one robot, dynamic mode, 100 Hz physics), one kinematic robot, and the batched kinematic world;
optionally the wall time of a paper-scale evolution. Every robot runs the same random programs
under the same sensor models (noise on), so the figures compare like with like."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from .control.perceptron import load_detectors
from .control.program import ramped_half_and_half
from .control.runner import Runner
from .evolve.fitness import Life, evaluate
from .evolve.loop import Settings, start_pose
from .seeding import child, rng
from .sim.arena import load_arena
from .sim.world import SimRobot


def _single(programs, det, arena, pose, steps, mode) -> tuple[float, int]:
    done, rays, t0 = 0, 0, time.perf_counter()
    for i, prog in enumerate(programs):
        seed = np.random.SeedSequence(i)
        robot = SimRobot(arena, tuple(pose), seed, mode=mode)
        runner = Runner(prog, det, seed)
        for _ in range(steps):
            runner.step(robot)
            robot.wait(0.1)
        done += steps
        rays += robot.world.sensors.rays_cast
        robot.close()
    return done / (time.perf_counter() - t0), rays


def run_benchmark(args) -> dict:
    arena = load_arena("paper")
    det = load_detectors()
    root = np.random.SeedSequence(0)
    programs = ramped_half_and_half(rng(root, 0), args.robots)
    pose = start_pose(arena, child(root, 1))
    n_single = 3
    print(f"move steps per second, {args.steps} steps per robot, default sensor models with noise, "
          f"{n_single} programs for the single robots, {args.robots} in the batch")
    dyn, dyn_rays = _single(programs[:n_single], det, arena, pose, args.steps, "dynamic")
    print(f"  dynamic, 1 robot, 100 Hz physics  {dyn:>10,.0f}")
    kin, _ = _single(programs[:n_single], det, arena, pose, args.steps, "kinematic")
    print(f"  kinematic, 1 robot                {kin:>10,.0f}")
    seeds = [np.random.SeedSequence(i) for i in range(args.robots)]
    t0 = time.perf_counter()
    evaluate(programs, det, Life(arena, args.steps), pose, seeds)
    batch = args.robots * args.steps / (time.perf_counter() - t0)
    print(f"  kinematic, batch of {args.robots:<4} robots   {batch:>10,.0f}")
    print(f"ratios: batch / dynamic {batch / dyn:.1f}x, batch / kinematic single {batch / kin:.1f}x, "
          f"kinematic / dynamic single {kin / dyn:.1f}x")
    out = {"dynamic_single": dyn, "kinematic_single": kin, "batch": batch}
    if args.evolve:
        from .evolve.run import run
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            champ = run(Settings(), arena, det, Path(tmp) / "run", workers=args.workers, progress=True)
            wall = time.perf_counter() - t0
        steps = 100 * 100 * 2000
        print(f"paper-scale evolution (100 x 100 x 2000 = {steps:,} move steps, {args.workers} workers): "
              f"{wall:.0f} s wall, {steps / wall:,.0f} move steps/s, champion {champ['hits']} hits")
        out["evolve_s"] = wall
    if getattr(args, "tracking", False):
        from .camera.bench import tracking_benchmark
        out["tracking_fps"] = tracking_benchmark()["frames_per_s"]
    return out
