"""The batched evaluator: a whole population lives in one PyBullet world in lockstep (one batched
ray cast per step, the programs stepped as compiled state machines), scored by its task
(``khepera_s2r.tasks``). It gives exactly what ``Runner`` gives one robot at a time with the same
life seeds (a test holds the two together)."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from ..control.interpreter import CompiledBatch
from ..control.perceptron import Detectors
from ..control.program import Program
from ..seeding import CONTROL, NoiseBank, child
from ..sim.arena import Arena
from ..sim.envelope import Envelope
from ..sim.world import World
from ..tasks import LampTask, lamp_fitness as fitness, make_task  # noqa: F401  (the paper's formula)


@dataclass(frozen=True)
class Life:
    """How one life is lived: where, how long, how fast, with what noise, scored by which task,
    on which robot (the profile's, or each life's own drawn from an envelope)."""

    arena: Arena
    steps: int = 2000
    period_s: float = 0.1
    noise: bool = True
    task: str = "lamps"
    mode: str = "kinematic"    # or "dynamic": the URDF in Bullet (``sim.dynamic``)
    envelope: Envelope | None = None
    collision_price: float | None = None   # the lamp fitness's (tasks.lamp_fitness); None: the paper's


@dataclass
class Results:
    score: np.ndarray          # the task's count: lamp hits, or cells visited for ``avoid``
    collisions: np.ndarray
    fitness: np.ndarray
    paths: dict[int, np.ndarray] = field(default_factory=dict)   # index -> (steps + 1, 3) poses
    first_hit: np.ndarray | None = None    # (N,) step of the first hit, -1 for none (track=True)
    distance: np.ndarray | None = None     # (N, steps + 1) to the nearest lit lamp (track=True)
    ray_cost: np.ndarray | None = None     # (N,) what each robot's rays cost, in IR rays


_local = threading.local()   # worlds kept between calls, per thread (Dask may run several)


def kept_world(arena: Arena, n: int, noise: bool, envelope: Envelope | None = None) -> World:
    """A world for n robots in this arena, kept between calls: a worker evaluates generation
    after generation in the same arena, and each new world costs a PyBullet connection and its
    bodies. ``reset`` starts every life afresh."""
    worlds = _local.__dict__.setdefault("worlds", {})
    key = (arena, n, noise, envelope)
    if key not in worlds:
        while len(worlds) >= 4:
            worlds.pop(next(iter(worlds))).close()
        worlds[key] = World(arena, n, noise=noise, envelope=envelope)
    return worlds[key]


def evaluate(programs: list[Program], detectors: Detectors, life: Life, poses: np.ndarray,
             seeds: list[np.random.SeedSequence], record: tuple[int, ...] = (),
             track: bool = False) -> Results:
    """Live one life per program, all in lockstep in one world. ``poses`` (N, 3) or one pose for
    all; ``seeds`` the life seed of each; ``record`` the indices whose paths to keep; ``track``
    keeps the first hit's step and the distance to the nearest lit lamp at every step."""
    n = len(programs)
    poses = np.broadcast_to(np.asarray(poses, float), (n, 3))
    # a dynamic world is made afresh: Bullet keeps contacts and their impulses between steps,
    # which a world kept from an earlier call would carry into these lives
    world = (kept_world(life.arena, n, life.noise, life.envelope) if life.mode == "kinematic"
             else World(life.arena, n, "dynamic", life.noise, envelope=life.envelope))
    world.reset(poses, seeds)
    task = make_task(life.task, life.arena, life.collision_price)
    task.reset(world.x, world.y)
    batch = CompiledBatch(programs)
    moves = NoiseBank([child(s, CONTROL) for s in seeds], 2)
    states = batch.start()
    rec = list(record)
    paths = np.empty((len(rec), life.steps + 1, 3))
    if rec:
        paths[:, 0] = world.poses()[rec]
    lamps = LampTask.for_arena(life.arena)   # for the distances a track keeps
    if track:
        first = np.full(n, -1)
        dist = np.full((n, life.steps + 1), np.nan)
        if len(lamps.lamps):
            dist[:, 0] = lamps.distances(world.x, world.y).min(axis=1)
    clock = Clock.of(life, world)
    for t in range(life.steps):
        prox, light = world.read()
        early = world.advance(clock.latency(t)).collision if clock.timed else False
        speeds = batch.act(states, detectors.masks(prox, light), moves.next())
        if clock.timed:   # a life that has lived its seconds stands still
            speeds[t >= clock.ends] = 0
        world.drive(speeds[:, 0], speeds[:, 1])
        late = world.advance(clock.rest(t)).collision
        task.step(world.x, world.y, early | late if clock.timed else late)
        if rec:
            paths[:, t + 1] = world.poses()[rec]
        if track:
            first = np.where((first < 0) & (task.score > 0), t + 1, first)
            if len(lamps.lamps):
                dist[:, t + 1] = lamps.distances(world.x, world.y).min(axis=1)
    lamp_hits = track and isinstance(task, LampTask)   # a first hit is the lamp task's
    if life.mode == "dynamic":
        world.close()
    if track and clock.timed:   # steps of each robot's period, told in steps of the life's
        first = np.where(first >= 0, np.rint(first * clock.factor), -1).astype(int)
        dist = clock.on_life_grid(dist)
    return Results(task.score.copy(), world.collisions.copy(),
                   task.fitness(world.collisions, clock.ends if clock.timed else life.steps),
                   {i: paths[k] for k, i in enumerate(rec)},
                   first if lamp_hits else None, dist if track else None, world.ray_cost.copy())


@dataclass(frozen=True)
class Clock:
    """Each robot's control period and read latency: the life's period for all, or, with an
    envelope that varies timing, each drawn robot's (its period times its factor, as many seconds
    of life, so fewer steps: ``ends``). A timed step reads, lets the latency pass on the old
    command, then drives for the rest of the period."""

    period_s: float | np.ndarray
    timed: bool = False
    factor: np.ndarray | None = None    # (N,) each robot's period over the life's
    latency_s: np.ndarray | None = None
    ends: np.ndarray | None = None      # (N,) the step each robot's life ends at

    @classmethod
    def of(cls, life: Life, world: World) -> "Clock":
        env = life.envelope
        if env is None or not (env.period or env.latency_s):
            return cls(life.period_s)
        dt = life.period_s * world.drawn.period
        return cls(dt, True, world.drawn.period, np.minimum(world.drawn.latency_s, dt / 2),
                   np.rint(life.steps / world.drawn.period).astype(int))

    def latency(self, t: int) -> np.ndarray:
        return np.where(t < self.ends, self.latency_s, 0.0)

    def rest(self, t: int):
        return self.period_s if not self.timed else self.period_s - self.latency(t)

    def on_life_grid(self, dist: np.ndarray) -> np.ndarray:
        """Per-step distances (N, steps + 1) of each robot's own steps, at the life's steps
        (a robot stands still once its life ends, so its last value holds)."""
        steps = np.arange(dist.shape[1])
        return np.stack([np.interp(steps / f, steps, d) for f, d in zip(self.factor, dist)])

