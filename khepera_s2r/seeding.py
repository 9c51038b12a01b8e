"""Seeds are arguments. One run-level ``SeedSequence`` names every random stream by a path of
keys (generation, purpose, individual), so any stream can be rebuilt on its own: a resumed run,
a worker or a replay draws exactly what an uninterrupted run on one core draws."""

from __future__ import annotations

import numpy as np


def child(ss: np.random.SeedSequence, *keys: int) -> np.random.SeedSequence:
    """The stream at ``keys`` below ``ss``; unlike ``spawn`` it does not depend on call order."""
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + tuple(keys))


def as_seed(seed: int | np.random.SeedSequence) -> np.random.SeedSequence:
    return seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)


def rng(ss: np.random.SeedSequence, *keys: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(child(ss, *keys)))


# Streams below one robot's life seed: its sensors, its motors, its controller's random moves,
# a random start pose (``simulate`` without --pose), the fake robot's line faults, and the robot
# drawn from the envelope (``sim.envelope``). The fake robot, deploy and simulate given one seed
# therefore live the same life.
SENSE, MOTOR, CONTROL, START, LINK, ENVELOPE = 0, 1, 2, 3, 4, 5


class NoiseBank:
    """Uniform [0, 1) draws for N robots in lockstep, each robot from its own generator, drawn
    in blocks so that a batch of N robots and N single robots see exactly the same numbers."""

    def __init__(self, seeds: list[np.random.SeedSequence], width: int, block: int = 256):
        self.gens = [np.random.Generator(np.random.PCG64(s)) for s in seeds]
        self.width, self.block = width, block
        self.buf = np.empty((len(seeds), block, width))
        self.i = block

    def next(self) -> np.ndarray:
        if self.i == self.block:
            for k, g in enumerate(self.gens):
                self.buf[k] = g.random((self.block, self.width))
            self.i = 0
        self.i += 1
        return self.buf[:, self.i - 1]
