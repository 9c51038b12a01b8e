"""The robot envelope (``--vary robot``): its file, its draws (one robot per life seed), and what a
drawn robot changes in the world: the wheels' ground speed, the sensors' gains and noise."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_s2r.errors import InputError
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.envelope import Envelope, draw, load_envelope
from khepera_s2r.sim.world import World

PR = profile()
ARENA = load_arena("paper")
WIDE = Envelope(speed=0.3, asymmetry=0.1, proximity_gain=0.5, light_gain=0.5, noise=1.0, period=0.5,
                latency_s=0.02)
SEEDS = [np.random.SeedSequence(k) for k in range(40)]


def test_the_shipped_file_holds_what_its_comments_say():
    env = load_envelope()
    assert env == Envelope(speed=0.08, asymmetry=0.03, proximity_gain=0.3, light_gain=0.3, noise=1.0,
                           period=0.5, latency_s=0.03)


GOOD = ("[wheels]\nspeed = 0.1\nasymmetry = 0.01\n[sensors]\nproximity_gain = 0.1\nlight_gain = 0\n"
        "noise = 0\n[timing]\nperiod = 0.5\nlatency_s = 0.01\n")


@pytest.mark.parametrize("text, words", [
    (GOOD.replace("asymmetry", "asymetry"), ("wheels.asymetry", "unknown field")),
    (GOOD.replace("speed = 0.1", "speed = -0.1"), ("wheels.speed", "outside")),
    (GOOD.replace("proximity_gain = 0.1", "proximity_gain = 'a lot'"),
     ("sensors.proximity_gain", "expected a number")),
    (GOOD.replace("latency_s = 0.01", "latency_s = 0.5"), ("timing.latency_s", "outside")),
    (GOOD.split("[sensors]")[0], ("sensors", "missing")),
    (GOOD + "[colour]\n", ("colour", "unknown field")),
    ("wheels = 3\n[sensors]\n[timing]\n", ("wheels", "table")),
    ("[wheels\n", ("not valid TOML",)),
])
def test_a_malformed_envelope_file_is_one_line(tmp_path, cli, text, words):
    path = tmp_path / "envelope.toml"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        load_envelope(path)
    for w in words:
        assert w in str(e.value)
    r = cli("evolve", "--vary", "robot", "--envelope", path, "--out", tmp_path / "run", "--quiet")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "run").exists()


def test_each_life_draws_its_robot_from_its_own_seed():
    together = draw(WIDE, SEEDS)
    for k in (0, 17, 39):
        alone = draw(WIDE, [SEEDS[k]])
        for a, b in zip(together, alone):
            assert np.array_equal(a[k], b[0])
    wheel, gain, noise, period, latency = together
    assert np.all((1 <= period) & (period <= 1.5)) and np.all((0 <= latency) & (latency <= 0.02))
    speed, asym = wheel.mean(axis=1), (wheel[:, 1] - wheel[:, 0]) / wheel.sum(axis=1)
    assert np.all(np.abs(speed - 1) <= 0.3) and np.all(np.abs(asym) <= 0.1 + 1e-12)
    assert np.all(np.abs(gain - 1) <= 0.5) and np.all((1 <= noise) & (noise <= 2))
    assert np.all(gain[:, :8] == gain[:, :1]) and np.all(gain[:, 8:] == gain[:, 8:9])
    assert len(np.unique(gain[:, 0])) == len(SEEDS)   # every life a robot of its own
    off = draw(Envelope(), SEEDS)
    assert all(np.all(a == 1) for a in off[:-1]) and np.all(off.latency_s == 0)


def test_a_drawn_robots_wheels_carry_it_their_own_way_and_the_encoders_count_the_command():
    world = World(ARENA, 3, noise=False, envelope=WIDE)
    starts = np.array([[0.3, 0.5, 0.0], [0.5, 0.3, 90.0], [0.7, 0.6, 180.0]])
    world.reset(starts, SEEDS[:3])
    world.drive(np.array([5, 5, 5]), np.array([5, 5, 5]))
    world.advance(1.0)
    unit = PR.speed_unit_m_s
    for k in range(3):
        wl, wr = world.wheel[k] * 5 * unit
        v, w = (wl + wr) / 2, (wr - wl) / PR.wheel_base_m
        chord = 2 * v / w * np.sin(w / 2)   # the exact arc's chord after 1 s
        moved = np.hypot(*(world.poses()[k, :2] - starts[k, :2]))
        assert moved == pytest.approx(chord, rel=1e-9)
        turned = np.angle(np.exp(1j * np.radians(world.poses()[k, 2] - starts[k, 2])))
        assert turned == pytest.approx(w, abs=1e-9)
        assert np.allclose(world.wheel_travel_m[k], 5 * unit)


def test_a_drawn_robots_sensors_read_with_its_gains():
    poses = np.array([[0.05, 0.5, 180.0], [0.5, 0.04, -90.0], [0.5, 0.5, 45.0]])
    plain, drawn = World(ARENA, 3, noise=False), World(ARENA, 3, noise=False, envelope=WIDE)
    plain.reset(poses, SEEDS[:3])
    drawn.reset(poses, SEEDS[:3])
    (p0, l0), (p1, l1) = plain.read(), drawn.read()
    clean_p, clean_l = plain._clean
    g = drawn.drawn.gain
    assert np.array_equal(p1, np.clip(np.rint(clean_p * g[:, :8]), 0, PR.prox_max))
    dark = PR.light_dark
    assert np.array_equal(l1, np.clip(np.rint(dark - (dark - clean_l) * g[:, 8:]), 0, PR.light_max))
    assert p0[:2].max() > 100 and not np.array_equal(p0, p1)   # near a wall, the gains show


def test_a_drawn_robots_noise_is_its_own_factor_of_the_profiles():
    pose = np.array([[0.5, 0.05, -90.0]] * 40)
    env = Envelope(noise=1.0)
    world = World(ARENA, 40, noise=True, envelope=env)
    world.reset(pose, SEEDS)
    quiet = World(ARENA, 40, noise=False, envelope=env)
    quiet.reset(pose, SEEDS)
    clean = quiet.read()[0].astype(float)
    spread = np.stack([world.read()[0] for _ in range(60)]) / np.maximum(clean, 1) - 1
    big = clean[:, 3] > 300   # S3 faces the wall
    reach = np.abs(spread[:, big, 3]).max(axis=0)
    band = PR.prox_noise * world.drawn.noise[big]
    assert np.all(reach <= band + 2 / clean[big, 3]) and np.all(reach >= 0.7 * band)
