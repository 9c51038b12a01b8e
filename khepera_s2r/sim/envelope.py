"""The robot envelope (``evolve --vary robot``): what a real Khepera may differ in from the
profile, drawn afresh for every life from the life's own seed stream (``seeding.ENVELOPE``), so
that the same seed gives the same robots with any number of workers and after a resume. The
half-widths come from ``hardware/envelope.toml``; a run keeps them in its settings."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..files import Fields, load_toml
from ..paths import HARDWARE, data_file
from ..seeding import ENVELOPE, child


class Envelope(NamedTuple):
    """Half-widths of the uniform draws (0: that variation off)."""
    speed: float = 0.0            # both wheels' ground speed x (1 +- speed)
    asymmetry: float = 0.0        # right x (1 + a), left x (1 - a), |a| <= asymmetry
    proximity_gain: float = 0.0   # IR readings x (1 +- this)
    light_gain: float = 0.0       # the light reading's drop from dark x (1 +- this)
    noise: float = 0.0            # the noise bands x (1 + U(0, noise))
    period: float = 0.0           # the control period x (1 + U(0, period)), the life as long
    latency_s: float = 0.0        # a frame's age when the program acts on it: U(0, this)
    slide: float = 0.0            # the kinematic mode's slide along a solid struck x U(1 - this, 1)
    friction: float = 0.0         # the dynamic mode's shell friction x (1 +- this)


class Drawn(NamedTuple):
    """The drawn robots of a batch (N): what the kernels multiply by."""
    wheel: np.ndarray    # (N, 2) ground speed per commanded speed, left and right
    gain: np.ndarray     # (N, 16) proximity then light gains
    noise: np.ndarray    # (N,) the noise bands' factor
    period: np.ndarray   # (N,) the control period's factor
    latency_s: np.ndarray  # (N,) seconds between a read and the drive it decides
    slide: np.ndarray    # (N,) the fraction kept of the slide along a solid struck (1: all)
    friction: np.ndarray  # (N,) the shell friction's factor


def load_envelope(path: str | Path | None = None) -> Envelope:
    """The half-widths in an envelope file (``hardware/envelope.toml`` by default), checked."""
    path = path or data_file(HARDWARE, "envelope.toml")
    data = Fields(load_toml(path), path)
    wheels, sensors, timing = data.table("wheels"), data.table("sensors"), data.table("timing")
    contacts = data.table("contacts")
    data.reject_unknown({"wheels", "sensors", "timing", "contacts"})
    wheels.reject_unknown({"speed", "asymmetry"})
    sensors.reject_unknown({"proximity_gain", "light_gain", "noise"})
    timing.reject_unknown({"period", "latency_s"})
    contacts.reject_unknown({"slide", "friction"})
    return Envelope(wheels.number("speed", lo=0, hi=0.5), wheels.number("asymmetry", lo=0, hi=0.5),
                    sensors.number("proximity_gain", lo=0, hi=0.9),
                    sensors.number("light_gain", lo=0, hi=0.9), sensors.number("noise", lo=0, hi=10),
                    timing.number("period", lo=0, hi=1), timing.number("latency_s", lo=0, hi=0.1),
                    contacts.number("slide", lo=0, hi=1), contacts.number("friction", lo=0, hi=0.9))


def draw(env: Envelope, seeds: list[np.random.SeedSequence]) -> Drawn:
    """One robot per life seed, each from its ENVELOPE stream, its values drawn in one order
    (a value added later is drawn after the others, so that they stay what they were)."""
    n = len(seeds)
    wheel, gain, noise, period, latency = (np.ones((n, 2)), np.ones((n, 16)), np.ones(n),
                                           np.ones(n), np.zeros(n))
    slide, friction = np.ones(n), np.ones(n)
    for k, s in enumerate(seeds):
        u = np.random.Generator(np.random.PCG64(child(s, ENVELOPE))).random(9)
        speed = 1 + env.speed * (2 * u[0] - 1)
        a = env.asymmetry * (2 * u[1] - 1)
        wheel[k] = speed * (1 - a), speed * (1 + a)
        gain[k, :8] = 1 + env.proximity_gain * (2 * u[2] - 1)
        gain[k, 8:] = 1 + env.light_gain * (2 * u[3] - 1)
        noise[k] = 1 + env.noise * u[4]
        period[k] = 1 + env.period * u[5]
        latency[k] = env.latency_s * u[6]
        slide[k] = 1 - env.slide * u[7]
        friction[k] = 1 + env.friction * (2 * u[8] - 1)
    return Drawn(wheel, gain, noise, period, latency, slide, friction)
