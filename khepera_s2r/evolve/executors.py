"""Spreading a population's evaluation over workers through the standard executor interface
(``concurrent.futures.Executor``): a local process pool, or a Dask cluster's executor. Robots
are independent and seeded individually, so the split changes nothing in the results."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import threading
import time

import numpy as np

from ..errors import LinkError, SetupError
from .fitness import Results, evaluate


# What a robot-step costs besides its rays, in IR rays (a ray about 1.6 to 2.5 us, the rest of
# a robot-step about 3 to 4 us: measured on the development machines)
STEP_IN_RAYS = 1.5


def parts(n: int, k: int, costs=None) -> list[np.ndarray]:
    """The robots of each of k parts. Without ``costs``, interleaved (robot i to part i mod k),
    so that copies of one parent, often neighbours, are spread. With each robot's expected cost
    (N,), the costliest first, each to the part that costs least so far: robots near walls and
    lamp posts cast several times the rays of those in the open, and a worker that draws more
    of them keeps the other waiting."""
    if costs is None:
        return [np.arange(i, n, k) for i in range(k)]
    load, out = np.zeros(k), [[] for _ in range(k)]
    for i in np.argsort(-np.asarray(costs, float), kind="stable"):
        j = int(np.argmin(load))
        out[j].append(i)
        load[j] += costs[i]
    return [np.sort(np.array(p, dtype=int)) for p in out]


def expected_costs(ray_cost: np.ndarray, steps: int) -> np.ndarray:
    """Each robot's cost, in IR rays, in an evaluation like the one whose rays cost ``ray_cost``
    (N,) in ``steps`` steps a robot (``Results.ray_cost``): its rays plus the rest of its steps."""
    return np.asarray(ray_cost, float) + STEP_IN_RAYS * steps


def evaluate_population(programs, detectors, life, pose, seeds, executor=None,
                        workers: int = 1, track: bool = False, costs=None) -> Results:
    """``evaluate`` over ``workers`` parts (``parts``: by ``costs`` when given, each robot's
    expected cost), in this process when there is no executor."""
    n = len(programs)
    poses = np.broadcast_to(np.asarray(pose, float), (n, 3))
    if executor is None or workers <= 1 or n < 2:
        return evaluate(programs, detectors, life, poses, seeds, track=track)
    split = parts(n, min(workers, n), costs)
    futures = [executor.submit(evaluate, [programs[i] for i in p], detectors.take(p), life, poses[p],
                               [seeds[i] for i in p], (), track) for p in split]
    out = Results(np.zeros(n, int), np.zeros(n, int), np.zeros(n), {},
                  np.zeros(n, int) if track else None,
                  np.zeros((n, life.steps + 1)) if track else None, np.zeros(n, np.int64))
    for p, f in zip(split, futures):
        r = f.result()
        out.score[p], out.collisions[p], out.fitness[p], out.ray_cost[p] = r.score, r.collisions, r.fitness, r.ray_cost
        if track:
            out.distance[p] = r.distance
            if r.first_hit is None:   # a task without lamp hits
                out.first_hit = None
            else:
                out.first_hit[p] = r.first_hit
    return out


def local_pool(workers: int) -> cf.Executor:
    """A process pool; 'spawn' so workers never inherit a PyBullet client or a lock."""
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                  initializer=_die_with, initargs=(os.getpid(),))


def _die_with(parent: int) -> None:
    """A worker whose parent was killed (kill -9 skips the pool's shutdown) would wait for work
    forever: a watch thread ends it within a second."""
    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def dask_executor(address: str):
    """The executor of an existing Dask cluster, and the number of worker threads it has."""
    try:
        from distributed import Client
    except ImportError:
        raise SetupError("--scheduler needs Dask: pip install -e '.[dask]'") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as e:
        raise LinkError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    threads = sum(client.nthreads().values()) or 1
    return client, client.get_executor(), threads
