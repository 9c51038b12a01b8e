"""What the robot is asked to do, apart from the world's physics (as dm_control keeps its tasks
apart from its physics): per step a task looks at where N robots are and whether they touched a
solid, counts what it rewards and gives the fitness (lower is better). The batched evaluator, the
single simulated robot and a tracked real run use the same objects. No simulator: numpy, and
compiled loops for the distances and the hits.

- ``LampTask`` (``lamps``, the paper's): find the lamps. A hit is the robot's centre entering
  ``HIT_RADIUS_M`` of a lit lamp; that lamp counts again once the robot has been ``REARM_RADIUS_M``
  away. F = C/S + (S - (S/10) H)/S: a collision costs 10/S of a hit (1/200 in a 2000-step life).
  With a collision price P (hits a collision costs, ``evolve --collision-price``) the collision
  term is P (S/10) C / S instead, so F = 1 - (H - P C)/10 at any S.
- ``AvoidTask`` (``avoid``): explore without touching anything. The score V is the number of
  ``CELL_M`` grid cells the centre has visited, of V_max in the arena; F = (2 C + V_max - V) / V_max,
  so a collision costs as much as two cells.
"""

from __future__ import annotations

import numpy as np

from .compiled import jit

HIT_RADIUS_M = 0.10     # a hit: the robot's centre enters 10 cm of a lit lamp ...
REARM_RADIUS_M = 0.20   # ... and the lamp counts again once the robot is 20 cm away
CELL_M = 0.10           # the avoid task's grid


@jit
def _distances(x, y, lx, ly):
    """(N, L) from robot centres (N,) to lamps (L,)."""
    out = np.empty((x.shape[0], lx.shape[0]))
    for k in range(x.shape[0]):
        for j in range(lx.shape[0]):
            out[k, j] = np.hypot(lx[j] - x[k], ly[j] - y[k])
    return out


@jit
def _lamp_events(x, y, lx, ly, armed, score, index, hit_m, rearm_m, event):
    """Hits of robots at (x, y) (N,) on the lamps at (lx, ly) (L,): a robot hits the first armed
    lamp it is within ``hit_m`` of (counted in ``score``; its number in ``event``, else -1),
    which stays disarmed until the robot is farther than ``rearm_m`` (``armed`` in place)."""
    for k in range(x.shape[0]):
        event[k] = -1
        for j in range(lx.shape[0]):
            d = np.hypot(lx[j] - x[k], ly[j] - y[k])
            new = armed[k, j] and d < hit_m
            if new and event[k] < 0:
                event[k] = index[j]
            armed[k, j] = (armed[k, j] and not new) or d > rearm_m
        if event[k] >= 0:
            score[k] += 1


def lamp_fitness(collisions, hits, steps: int, collision_price: float | None = None):
    """The paper's F = w1 C / S + (S - w2 H) / S with w2 = S / 10 and w1 = 1, or with a
    ``collision_price`` w1 = price x w2 (a collision costs that many hits); lower is better."""
    c, h = np.asarray(collisions, float), np.asarray(hits, float)
    w1 = 1.0 if collision_price is None else collision_price * steps / 10
    return w1 * c / steps + (steps - (steps / 10) * h) / steps


class LampTask:
    name, score_name = "lamps", "hits"

    def __init__(self, lamps_xy, index=None, collision_price: float | None = None):
        """``lamps_xy`` (L, 2) the lit lamps; ``index`` their numbers in the arena (events name
        them); ``collision_price`` the fitness's (``lamp_fitness``)."""
        self.collision_price = collision_price
        self.lamps = np.asarray(lamps_xy, float).reshape(-1, 2)
        self.index = np.arange(len(self.lamps)) if index is None else np.asarray(index, int)
        self._lx, self._ly = self.lamps[:, 0].copy(), self.lamps[:, 1].copy()

    @classmethod
    def for_arena(cls, arena, collision_price: float | None = None) -> "LampTask":
        lit = [i for i, lp in enumerate(arena.lamps) if lp.on]
        return cls([[arena.lamps[i].x_m, arena.lamps[i].y_m] for i in lit], lit, collision_price)

    def distances(self, x, y) -> np.ndarray:
        """(N, L) from robot centres to the lit lamps."""
        return _distances(np.asarray(x, float).ravel(), np.asarray(y, float).ravel(), self._lx, self._ly)

    def reset(self, x, y) -> None:
        # a robot placed at a lamp has not reached it: that lamp counts once it has left
        self.armed = self.distances(x, y) >= HIT_RADIUS_M
        self.score = np.zeros(len(self.armed), int)

    def step(self, x, y, collided) -> np.ndarray:
        """This step's event per robot: the number of the lamp hit, or -1."""
        if len(self.lamps) == 0:
            return np.full(len(self.armed), -1)
        event = np.empty(len(self.armed), np.int64)
        _lamp_events(x, y, self._lx, self._ly, self.armed, self.score, self.index, HIT_RADIUS_M,
                     REARM_RADIUS_M, event)
        return event

    def fitness(self, collisions, steps: int) -> np.ndarray:
        return lamp_fitness(collisions, self.score, steps, self.collision_price)


class AvoidTask:
    name, score_name = "avoid", "cells"

    def __init__(self, width_m: float, height_m: float, cell_m: float = CELL_M):
        self.nx, self.ny = max(1, int(np.ceil(width_m / cell_m))), max(1, int(np.ceil(height_m / cell_m)))
        self.cell_m = cell_m

    @classmethod
    def for_arena(cls, arena) -> "AvoidTask":
        return cls(arena.width_m, arena.height_m)

    def _cells(self, x, y) -> np.ndarray:
        i = np.clip((np.asarray(x) / self.cell_m).astype(int), 0, self.nx - 1)
        j = np.clip((np.asarray(y) / self.cell_m).astype(int), 0, self.ny - 1)
        return j * self.nx + i

    def reset(self, x, y) -> None:
        self.visited = np.zeros((len(x), self.nx * self.ny), bool)
        self.visited[np.arange(len(x)), self._cells(x, y)] = True
        self.score = np.ones(len(x), int)

    def step(self, x, y, collided) -> np.ndarray:
        """This step's event per robot: the index of a cell visited for the first time, or -1."""
        rows, cells = np.arange(len(self.visited)), self._cells(x, y)
        new = ~self.visited[rows, cells]
        self.visited[rows, cells] = True
        self.score += new
        return np.where(new, cells, -1)

    def fitness(self, collisions, steps: int) -> np.ndarray:
        cells = self.nx * self.ny
        return (2 * np.asarray(collisions, float) + cells - self.score) / cells


def nearest_lamp(arena, pose) -> tuple[int, float] | None:
    """(number, distance in metres) of the lit lamp of ``arena`` nearest to ``pose``, or None."""
    lit = [(float(np.hypot(lp.x_m - pose[0], lp.y_m - pose[1])), i)
           for i, lp in enumerate(arena.lamps) if lp.on]
    if not lit:
        return None
    d, i = min(lit)
    return i, d


TASKS = {LampTask.name: LampTask, AvoidTask.name: AvoidTask}


def make_task(name: str, arena, collision_price: float | None = None):
    """The task ``name`` in ``arena``; a collision price is the lamp task's (Settings checks)."""
    if collision_price is None:
        return TASKS[name].for_arena(arena)
    return TASKS[name].for_arena(arena, collision_price)
