"""Lives on drawn robots (``--vary robot``) in the batched evaluator: each robot's own control
period and read latency, its life as many seconds at any period, and a batch that lives each
robot's life as it would live alone."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_s2r.control.interpreter import TERMINAL_SPEEDS
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.control.variation import ramped_half_and_half
from khepera_s2r.evolve.fitness import Life, evaluate, kept_world
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.envelope import Envelope, load_envelope

ARENA = load_arena("paper")
DET = load_detectors()
PR = profile()
SEEDS = [np.random.SeedSequence(5, spawn_key=(i,)) for i in range(8)]
MF = Program.parse("MF")
MF_UNITS = TERMINAL_SPEEDS["MF"][0]


def test_each_robot_lives_its_seconds_at_its_own_period():
    env = Envelope(period=0.5)
    life = Life(ARENA, steps=200, noise=False, envelope=env)
    evaluate([MF] * 8, DET, life, (0.5, 0.5, 0.0), SEEDS)
    world = kept_world(ARENA, 8, False, env)
    factor = world.drawn.period
    assert factor.min() < 1.2 and factor.max() > 1.3   # periods from 0.10 s to 0.15 s
    ends = np.rint(200 / factor)
    # the encoders count the commanded turns, walls or not: MF for each robot's own steps
    want = MF_UNITS * PR.speed_unit_m_s * ends * 0.1 * factor
    assert np.allclose(world.wheel_travel_m, want[:, None], rtol=1e-12)
    assert np.allclose(ends * 0.1 * factor, 20.0, atol=0.08)   # the same 20 s, to half a step


def test_a_read_is_acted_on_after_its_latency():
    env = Envelope(latency_s=0.04)
    evaluate([MF] * 8, DET, Life(ARENA, steps=1, noise=False, envelope=env), (0.5, 0.5, 0.0), SEEDS)
    world = kept_world(ARENA, 8, False, env)
    lat = world.drawn.latency_s
    assert lat.min() < 0.01 and lat.max() > 0.03
    # from rest, the first step's command drives only once its frame's latency has passed
    want = MF_UNITS * PR.speed_unit_m_s * (0.1 - lat)
    assert np.allclose(world.wheel_travel_m, want[:, None], rtol=1e-12)
    assert np.allclose(world.poses()[:, 0] - 0.5, want, rtol=1e-9)


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_a_batch_of_drawn_robots_lives_each_life_as_alone(mode):
    progs = ramped_half_and_half(np.random.default_rng(8), 4)
    env = load_envelope()
    life = Life(ARENA, steps=150 if mode == "kinematic" else 40, envelope=env, mode=mode)
    pose = (0.3, 0.4, 60.0)
    batch = evaluate(progs, DET, life, pose, SEEDS[:4], track=True)
    for k, p in enumerate(progs):
        alone = evaluate([p], DET, life, pose, [SEEDS[k]], track=True)
        assert (alone.score[0], alone.collisions[0], alone.fitness[0]) == \
            (batch.score[k], batch.collisions[k], batch.fitness[k])
        assert np.array_equal(alone.distance[0], batch.distance[k], equal_nan=True)


def test_an_untimed_envelope_and_none_step_alike_at_unit_draws():
    """Timing off: one period for all, the step as without an envelope (bits held by the seed
    runs); an envelope of zeros changes nothing at all."""
    progs = ramped_half_and_half(np.random.default_rng(2), 6)
    plain = evaluate(progs, DET, Life(ARENA, steps=200), (0.3, 0.4, 60.0), SEEDS[:6], track=True)
    zero = evaluate(progs, DET, Life(ARENA, steps=200, envelope=Envelope()), (0.3, 0.4, 60.0),
                    SEEDS[:6], track=True)
    for a, b in zip((plain.score, plain.collisions, plain.fitness, plain.first_hit),
                    (zero.score, zero.collisions, zero.fitness, zero.first_hit)):
        assert np.array_equal(a, b)
    assert np.array_equal(plain.distance, zero.distance, equal_nan=True)
