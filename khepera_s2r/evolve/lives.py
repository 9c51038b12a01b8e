"""The lives programs are judged on, each an arena (its lamp layout), a start pose and a life seed:
a generation's, champion selection's validation lives and the held-out tests; and ``assess``,
which lives them.

Every draw comes from a stream named by (generation or stream, purpose, individual) under the
run's seed (see ``seeding``), so any number of workers, or a resumed run, draws the same lives.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..control.perceptron import Detectors
from ..control.program import Program
from ..errors import InputError
from ..seeding import child
from ..sim.arena import Arena
from ..tasks import REARM_RADIUS_M
from .executors import evaluate_population
from .fitness import Life
from .settings import VALIDATION_TRIALS, Settings, varies  # noqa: F401  (VALIDATION_TRIALS: the loop's)

# purposes of random streams below a generation
POSE, LIFE, OPS, LAYOUT = 0, 1, 2, 3
# streams outside any generation (1_000_002: assess's random programs); REFERENCE: a co-evolved
# champion's dark-room statistics (jobs.evolution.coevolved)
INIT, HELD_OUT, VALIDATION, REFERENCE = 1_000_000, 1_000_001, 1_000_003, 1_000_004

# Random lamp layouts (--vary lamps): each lamp uniform over the arena, at least LAYOUT_WALL_M from
# every wall and obstacle and LAYOUT_APART_M from the other lamps. Held-out test layouts are "in the
# open": OPEN_WALL_M from walls, and their lives start OPEN_START_M from every lamp.
LAYOUT_WALL_M, LAYOUT_APART_M = 0.15, 0.4
OPEN_WALL_M, OPEN_START_M = 0.25, 0.4


def start_pose(arena: Arena, ss: np.random.SeedSequence, clearance_m: float = 0.1,
               lamp_clearance_m: float = REARM_RADIUS_M) -> np.ndarray:
    """A random start pose at least ``clearance_m`` from every solid and ``lamp_clearance_m``
    (by default the re-arm radius) from every lamp, so a life never starts in contact or on a
    target."""
    g = np.random.Generator(np.random.PCG64(ss))
    geo = arena.geometry()
    lamps = np.array([[lp.x_m, lp.y_m] for lp in arena.lamps]).reshape(-1, 2)
    for _ in range(10_000):
        x, y = g.uniform(0, arena.width_m), g.uniform(0, arena.height_m)
        if geo.signed_distance(np.array([x]), np.array([y]))[0].min() < clearance_m:
            continue
        if len(lamps) and np.hypot(lamps[:, 0] - x, lamps[:, 1] - y).min() < lamp_clearance_m:
            continue
        return np.array([x, y, g.uniform(-180, 180)])
    raise InputError(f"arena {arena.name}", "no free start pose found (10 cm from every solid, "
                                            "20 cm from every lamp)")


def generation_trials(settings: Settings, arena: Arena, g: int):
    root = np.random.SeedSequence(settings.seed)
    pose = start_pose(arena, child(root, g, POSE))
    seeds = [child(root, g, LIFE, i) for i in range(settings.population)]
    return pose, seeds


def lamp_layout(arena: Arena, ss: np.random.SeedSequence, wall_m: float = LAYOUT_WALL_M,
                apart_m: float = LAYOUT_APART_M) -> Arena:
    """The arena with its lamps (same intensity, post, on/off) moved to a random layout."""
    g = np.random.Generator(np.random.PCG64(ss))
    geo = replace(arena, lamps=()).geometry()
    n = len(arena.lamps)
    for _ in range(10_000):   # whole layouts, rejected until every distance holds
        xy = np.column_stack([g.uniform(0, arena.width_m, n), g.uniform(0, arena.height_m, n)]).round(4)
        if n and geo.signed_distance(xy[:, 0], xy[:, 1])[0].min() < wall_m:
            continue
        gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(n, 1)]
        if (gaps < apart_m).any():
            continue
        lamps = tuple(replace(lp, x_m=float(x), y_m=float(y)) for lp, (x, y) in zip(arena.lamps, xy))
        return replace(arena, lamps=lamps)
    raise InputError(f"arena {arena.name}", f"no room for {n} lamps {wall_m} m from walls and "
                                            f"{apart_m} m apart")


def generation_lives(settings: Settings, arena: Arena, g: int):
    """Generation g's trials: (arena, start pose, life seeds) per trial. Trial 0 of a fixed-arena
    run draws exactly the streams of ``generation_trials``; layouts come from (g, LAYOUT, k)."""
    root = np.random.SeedSequence(settings.seed)
    out = []
    for k in range(settings.trials):
        keys = () if k == 0 else (k,)
        room = lamp_layout(arena, child(root, g, LAYOUT, k)) if settings.varies("lamps") else arena
        pose = start_pose(room, child(root, g, POSE, *keys))
        out.append((room, pose, [child(root, g, LIFE, i, *keys) for i in range(settings.population)]))
    return out


def validation_lives(seed: int, arena: Arena, trials: int = VALIDATION_TRIALS, layouts: bool = True):
    """Layouts (or the arena as it is), start poses and life seeds that only champion selection
    sees."""
    root = np.random.SeedSequence(seed)
    out = []
    for k in range(trials):
        room = lamp_layout(arena, child(root, VALIDATION, k, LAYOUT)) if layouts else arena
        out.append((room, start_pose(room, child(root, VALIDATION, k, POSE)), child(root, VALIDATION, k, LIFE)))
    return out


def held_out_lives(seed: int, arena: Arena, trials: int, vary: str = "none"):
    """(arena, start pose, life seed) per held-out trial: ``held_out_trials`` in the fixed arena,
    or with --vary lamps a layout in the open and a start OPEN_START_M from every lamp."""
    if not varies(vary, "lamps"):
        return [(arena, pose, ss) for pose, ss in held_out_trials(seed, arena, trials)]
    root = np.random.SeedSequence(seed)
    out = []
    for k in range(trials):
        room = lamp_layout(arena, child(root, HELD_OUT, k, LAYOUT), wall_m=OPEN_WALL_M)
        pose = start_pose(room, child(root, HELD_OUT, k, POSE), lamp_clearance_m=OPEN_START_M)
        out.append((room, pose, child(root, HELD_OUT, k, LIFE)))
    return out


def held_out_trials(seed: int, arena: Arena, trials: int):
    """Start poses and life seeds that evolution never sees."""
    root = np.random.SeedSequence(seed)
    return [(start_pose(arena, child(root, HELD_OUT, k, POSE)), child(root, HELD_OUT, k, LIFE))
            for k in range(trials)]


def assess(programs: list[Program], detectors: Detectors, arena: Arena, steps: int,
           seed: int, trials: int = 20, period_s: float = 0.1, executor=None,
           workers: int = 1, vary: str = "none", lives=None, track: bool = False,
           task: str = "lamps", mode: str = "kinematic", envelope=None,
           collision_price: float | None = None) -> dict:
    """The task's count (``score``), collisions and fitness (programs, trials) on held-out trials
    (``held_out_lives``, or the given ``lives``); with ``track`` also the step of the first hit
    (-1: none), the distance to the nearest lamp per step (programs, trials, steps + 1) and each
    start's lamp distance. ``detectors``: one set for all, or ``PerRobot``, one per program.
    ``envelope``: each life's robot drawn from it (``sim.envelope``);
    ``collision_price``: the fitness's (``tasks.lamp_fitness``)."""
    lives = lives if lives is not None else held_out_lives(seed, arena, trials, vary)
    n, trials = len(programs), len(lives)
    out = {"score": np.zeros((n, trials), int), "collisions": np.zeros((n, trials), int),
           "fitness": np.zeros((n, trials))}
    if track:
        out.update(first_hit=np.zeros((n, trials), int), distance=np.zeros((n, trials, steps + 1)),
                   start_distance=np.zeros(trials))
    groups: dict[Arena, list[int]] = {}   # the trials of one arena live in one batched world
    for k, (room, _, _) in enumerate(lives):
        groups.setdefault(room, []).append(k)
    for room, ks in groups.items():
        poses = np.repeat([lives[k][1] for k in ks], n, axis=0)
        life = Life(room, steps, period_s, task=task, mode=mode, envelope=envelope,
                    collision_price=collision_price)
        res = evaluate_population(programs * len(ks), detectors.tile(len(ks)), life,
                                  poses, [lives[k][2] for k in ks for _ in range(n)], executor,
                                  workers, track=track)
        for j, k in enumerate(ks):
            part = slice(j * n, (j + 1) * n)
            out["score"][:, k], out["collisions"][:, k] = res.score[part], res.collisions[part]
            out["fitness"][:, k] = res.fitness[part]
            if track:
                out["distance"][:, k] = res.distance[part]
                if res.first_hit is None:   # a task without lamp hits
                    out["first_hit"] = None
                else:
                    out["first_hit"][:, k] = res.first_hit[part]
                pose = lives[k][1]
                out["start_distance"][k] = min(np.hypot(lp.x_m - pose[0], lp.y_m - pose[1])
                                               for lp in room.lamps if lp.on)
    return out
