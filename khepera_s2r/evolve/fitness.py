"""The paper's fitness and the batched evaluator: a whole population lives in one PyBullet world
in lockstep (one batched ray cast per step, the programs stepped as compiled state machines). It
gives exactly what ``Runner`` gives one robot at a time with the same life seeds (a test holds
the two together)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..control.perceptron import Detectors
from ..control.program import CompiledBatch, Program, wheel_speeds_batch
from ..seeding import CONTROL, NoiseBank, child
from ..sim.arena import Arena
from ..sim.world import World


def fitness(collisions, hits, steps: int):
    """F = w1 C / S + (S - w2 H) / S with w1 = 1, w2 = S / 10; lower is better."""
    c, h = np.asarray(collisions, float), np.asarray(hits, float)
    return c / steps + (steps - (steps / 10) * h) / steps


@dataclass(frozen=True)
class Life:
    """How one life is lived: where, how long, how fast, with what noise."""

    arena: Arena
    steps: int = 2000
    period_s: float = 0.1
    noise: bool = True


@dataclass
class Results:
    hits: np.ndarray
    collisions: np.ndarray
    fitness: np.ndarray
    paths: dict[int, np.ndarray] = field(default_factory=dict)   # index -> (steps + 1, 3) poses
    first_hit: np.ndarray | None = None    # (N,) step of the first hit, -1 for none (track=True)
    distance: np.ndarray | None = None     # (N, steps + 1) to the nearest lit lamp (track=True)


def evaluate(programs: list[Program], detectors: Detectors, life: Life, poses: np.ndarray,
             seeds: list[np.random.SeedSequence], record: tuple[int, ...] = (),
             track: bool = False) -> Results:
    """Live one life per program, all in lockstep in one world. ``poses`` (N, 3) or one pose for
    all; ``seeds`` the life seed of each; ``record`` the indices whose paths to keep; ``track``
    keeps the first hit's step and the distance to the nearest lit lamp at every step."""
    n = len(programs)
    poses = np.broadcast_to(np.asarray(poses, float), (n, 3))
    world = World(life.arena, n, noise=life.noise)
    try:
        world.reset(poses, seeds)
        batch = CompiledBatch(programs)
        moves = NoiseBank([child(s, CONTROL) for s in seeds], 2)
        states = batch.start()
        rec = list(record)
        paths = np.empty((len(rec), life.steps + 1, 3))
        if rec:
            paths[:, 0] = world.poses()[rec]
        lamps = np.array([[lp.x_m, lp.y_m] for lp in life.arena.lamps if lp.on]).reshape(-1, 2)
        if track:
            first = np.full(n, -1)
            dist = np.full((n, life.steps + 1), np.nan)
            if len(lamps):
                dist[:, 0] = np.hypot(lamps[:, 0] - world.x[:, None], lamps[:, 1] - world.y[:, None]).min(1)
        for t in range(life.steps):
            prox, light = world.read()
            states, codes = batch.step(states, detectors.masks(prox, light))
            speeds = wheel_speeds_batch(codes, moves.next())
            world.drive(speeds[:, 0], speeds[:, 1])
            world.advance(life.period_s)
            if rec:
                paths[:, t + 1] = world.poses()[rec]
            if track:
                first = np.where((first < 0) & (world.hits > 0), t + 1, first)
                if len(lamps):
                    dist[:, t + 1] = np.hypot(lamps[:, 0] - world.x[:, None],
                                              lamps[:, 1] - world.y[:, None]).min(1)
        return Results(world.hits.copy(), world.collisions.copy(),
                       fitness(world.collisions, world.hits, life.steps),
                       {i: paths[k] for k, i in enumerate(rec)},
                       first if track else None, dist if track else None)
    finally:
        world.close()
