"""Spreading a population's evaluation over workers through the standard executor interface
(``concurrent.futures.Executor``): a local process pool, or a Dask cluster's executor. Robots
are independent and seeded individually, so the split changes nothing in the results."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp

import numpy as np

from ..errors import KheperaError
from .fitness import Results, evaluate


def _chunks(n: int, k: int) -> list[range]:
    k = max(1, min(k, n))
    return [range(n * i // k, n * (i + 1) // k) for i in range(k)]


def evaluate_population(programs, detectors, life, pose, seeds, executor=None,
                        workers: int = 1, track: bool = False) -> Results:
    """``evaluate`` over ``workers`` chunks, in this process when there is no executor."""
    if executor is None or workers <= 1:
        return evaluate(programs, detectors, life, np.broadcast_to(pose, (len(programs), 3)), seeds,
                        track=track)
    poses = np.broadcast_to(np.asarray(pose, float), (len(programs), 3))
    parts = _chunks(len(programs), workers)
    futures = [executor.submit(evaluate, [programs[i] for i in r], detectors, life, poses[r.start:r.stop],
                               [seeds[i] for i in r], (), track) for r in parts]
    res = [f.result() for f in futures]
    cat = lambda k: np.concatenate([getattr(r, k) for r in res])   # noqa: E731
    return Results(cat("hits"), cat("collisions"), cat("fitness"), {},
                   cat("first_hit") if track else None, cat("distance") if track else None)


def local_pool(workers: int) -> cf.Executor:
    """A process pool; 'spawn' so workers never inherit a PyBullet client or a lock."""
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))


def dask_executor(address: str):
    """The executor of an existing Dask cluster, and the number of worker threads it has."""
    try:
        from distributed import Client
    except ImportError:
        raise KheperaError("--scheduler needs Dask: pip install -e '.[dask]'") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as e:
        raise KheperaError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    threads = sum(client.nthreads().values()) or 1
    return client, client.get_executor(), threads
