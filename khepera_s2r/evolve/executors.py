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


def evaluate_population(programs, detectors, life, pose, seeds, executor=None,
                        workers: int = 1, track: bool = False) -> Results:
    """``evaluate`` over ``workers`` parts, in this process when there is no executor. The parts
    interleave the robots (robot i goes to part i mod k), so that the robots that cost more
    (those near walls and lamp posts, often copies of one parent) are spread evenly."""
    n = len(programs)
    poses = np.broadcast_to(np.asarray(pose, float), (n, 3))
    if executor is None or workers <= 1 or n < 2:
        return evaluate(programs, detectors, life, poses, seeds, track=track)
    k = min(workers, n)
    futures = [executor.submit(evaluate, programs[i::k], detectors, life, poses[i::k], seeds[i::k],
                               (), track) for i in range(k)]
    out = Results(np.zeros(n, int), np.zeros(n, int), np.zeros(n), {},
                  np.zeros(n, int) if track else None,
                  np.zeros((n, life.steps + 1)) if track else None)
    for i, f in enumerate(futures):
        r = f.result()
        out.hits[i::k], out.collisions[i::k], out.fitness[i::k] = r.hits, r.collisions, r.fitness
        if track:
            out.distance[i::k] = r.distance
            if r.first_hit is None:   # a task without lamp hits
                out.first_hit = None
            else:
                out.first_hit[i::k] = r.first_hit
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
