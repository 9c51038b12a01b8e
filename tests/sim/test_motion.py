"""Kinematic motion (``sim/motion.py``): straight runs, turns in place and arcs on the exact
circle, the speed cap, motor noise within its band, and the arc kernel bit for bit with numpy's
sinc and libm's sine and cosine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kernel_inputs import RNG, spread
from khepera_s2r.sim.motion import arc_piece
from khepera_s2r.sim.world import World
from sim_helpers import DT, PR, drive, open_arena


# ---- kinematic motion --------------------------------------------------------------------------

def test_straight_run(make):
    r = make(open_arena(), (0.3, 0.5, 0.0))
    drive(r, 10, 10, 20)
    x, y, h = r.pose
    assert 10 * PR.speed_unit_m_s * 2.0 == pytest.approx(0.16)
    assert x - 0.3 == pytest.approx(0.16, abs=1e-12) and y == pytest.approx(0.5, abs=1e-12)
    assert h == pytest.approx(0.0, abs=1e-9)
    assert r.wheel_travel_m == pytest.approx((0.16, 0.16), abs=1e-12)
    assert r.t_ns == 2_000_000_000 and r.collisions == 0


def test_turn_in_place(make):
    r = make(open_arena(), (0.5, 0.5, 10.0))
    drive(r, -5, 5, 10)
    turn = 2 * 5 * PR.speed_unit_m_s / PR.wheel_base_m       # rad in 1 s
    assert turn == pytest.approx(0.08 / 0.053)
    x, y, h = r.pose
    assert math.radians(h - 10.0) == pytest.approx(turn, abs=1e-12)
    assert (x, y) == pytest.approx((0.5, 0.5), abs=1e-12)
    assert r.wheel_travel_m == pytest.approx((-0.04, 0.04), abs=1e-12)


def test_arc_follows_the_exact_circle(make):
    x0, y0, h0 = 0.3, 0.3, 20.0
    r = make(open_arena(), (x0, y0, h0))
    drive(r, 3, 8, 20)
    vl, vr = 3 * PR.speed_unit_m_s, 8 * PR.speed_unit_m_s
    w = (vr - vl) / PR.wheel_base_m
    rad = (vl + vr) / 2 / w
    th0, th1 = math.radians(h0), math.radians(h0) + 2.0 * w
    x, y, h = r.pose
    assert x == pytest.approx(x0 + rad * (math.sin(th1) - math.sin(th0)), abs=1e-12)
    assert y == pytest.approx(y0 - rad * (math.cos(th1) - math.cos(th0)), abs=1e-12)
    assert math.radians(h) == pytest.approx(th1, abs=1e-12)


def test_speed_is_capped(make):
    r = make(open_arena(), (0.2, 0.5, 0.0))
    drive(r, 1000, 1000, 1)
    assert r.pose[0] - 0.2 == pytest.approx(PR.speed_max_units * PR.speed_unit_m_s * DT)


def test_motor_noise_distorts_each_command_within_its_band():
    n = 200
    w = World(open_arena(), n, noise=True)
    w.reset(np.tile([0.3, 0.5, 0.0], (n, 1)), [np.random.SeedSequence(k) for k in range(n)])
    w.drive(np.full(n, 10), np.full(n, 10))
    w.advance(DT)
    moved = w.x - 0.3
    w.drive(np.full(n, -5), np.full(n, 5))
    w.advance(DT)
    turned = w.th
    w.close()
    rel = moved / (10 * PR.speed_unit_m_s * DT) - 1
    assert np.all(np.abs(rel) <= PR.translation_noise)
    assert rel.max() > 0.9 * PR.translation_noise and rel.min() < -0.9 * PR.translation_noise
    rel = turned / (10 * PR.speed_unit_m_s / PR.wheel_base_m * DT) - 1
    assert np.all(np.abs(rel) <= PR.rotation_noise)
    assert rel.max() > 0.9 * PR.rotation_noise and rel.min() < -0.9 * PR.rotation_noise


# ---- the arc kernel ----------------------------------------------------------------------------

def test_arc_is_numpys_sinc_with_libms_sine_and_cosine():
    """The arc uses libm's sin and cos (numpy 2's own; numpy 1.x on an AVX-512 processor has
    others, so the reference takes them from ``math``)."""
    n = 200
    x, y, th = RNG.random(n), RNG.random(n), RNG.uniform(-4, 4, n)
    v, w = spread(n), spread(n)
    w[:20] = 0.0                                    # straight: sinc(0)
    pieces = np.ones(n, np.int64)
    pieces[::7] = 2                                 # these move half the period in a piece
    dt = np.full(n, 0.1)
    dt[::3] = 0.15                                  # each robot its own period
    h = dt / pieces
    half = 0.5 * w * h
    z = np.pi * (half / np.pi)
    chord = v * h * np.array([math.sin(a) / a if a else 1.0 for a in z])
    want_x = x + chord * np.array([math.cos(a) for a in th + half])
    want_th = th + 2 * half
    rows, x0, y0, got_chord = np.zeros(n, np.int64), np.zeros(n), np.zeros(n), np.zeros(n)
    assert arc_piece(x, y, th, v, w, dt, pieces, 0, rows, x0, y0, got_chord) == n
    assert np.array_equal(rows, np.arange(n)) and np.array_equal(got_chord, np.abs(chord))
    assert np.array_equal(x, want_x) and np.array_equal(th, want_th)
    second = arc_piece(x, y, th, v, w, dt, pieces, 1, rows, x0, y0, got_chord)
    assert np.array_equal(rows[:second], np.arange(n)[::7])   # only those have a second piece
