"""The robot envelope (``--vary robot``): its file, its draws (one robot per life seed), and what a
drawn robot changes in the world: the wheels' ground speed, the sensors' gains and noise, how far
it slides along a solid it strikes, its shell's friction."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_s2r.errors import InputError
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import load_arena
from khepera_s2r.sim.bullet import pb
from khepera_s2r.sim.dynamic import SHELL_FRICTION
from khepera_s2r.sim.envelope import Envelope, draw, load_envelope
from khepera_s2r.sim.world import World

PR = profile()
ARENA = load_arena("paper")
WIDE = Envelope(speed=0.3, asymmetry=0.1, proximity_gain=0.5, light_gain=0.5, noise=1.0, period=0.5,
                latency_s=0.02, slide=1.0, friction=0.5)
SEEDS = [np.random.SeedSequence(k) for k in range(40)]


def test_the_shipped_file_holds_what_its_comments_say():
    env = load_envelope()
    assert env == Envelope(speed=0.08, asymmetry=0.03, proximity_gain=0.3, light_gain=0.3, noise=1.0,
                           period=0.5, latency_s=0.03, slide=0.0, friction=0.5)


GOOD = ("[wheels]\nspeed = 0.1\nasymmetry = 0.01\n[sensors]\nproximity_gain = 0.1\nlight_gain = 0\n"
        "noise = 0\n[timing]\nperiod = 0.5\nlatency_s = 0.01\n[contacts]\nslide = 0.5\nfriction = 0.2\n")


@pytest.mark.parametrize("text, words", [
    (GOOD.replace("asymmetry", "asymetry"), ("wheels.asymetry", "unknown field")),
    (GOOD.replace("speed = 0.1", "speed = -0.1"), ("wheels.speed", "outside")),
    (GOOD.replace("proximity_gain = 0.1", "proximity_gain = 'a lot'"),
     ("sensors.proximity_gain", "expected a number")),
    (GOOD.replace("latency_s = 0.01", "latency_s = 0.5"), ("timing.latency_s", "outside")),
    (GOOD.replace("slide = 0.5", "slide = 1.5"), ("contacts.slide", "outside")),
    (GOOD.split("[contacts]")[0], ("contacts", "missing")),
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
    wheel, gain, noise, period, latency, slide, friction = together
    assert np.all((1 <= period) & (period <= 1.5)) and np.all((0 <= latency) & (latency <= 0.02))
    assert np.all((0 <= slide) & (slide <= 1)) and np.all(np.abs(friction - 1) <= 0.5)
    speed, asym = wheel.mean(axis=1), (wheel[:, 1] - wheel[:, 0]) / wheel.sum(axis=1)
    assert np.all(np.abs(speed - 1) <= 0.3) and np.all(np.abs(asym) <= 0.1 + 1e-12)
    assert np.all(np.abs(gain - 1) <= 0.5) and np.all((1 <= noise) & (noise <= 2))
    assert np.all(gain[:, :8] == gain[:, :1]) and np.all(gain[:, 8:] == gain[:, 8:9])
    assert len(np.unique(gain[:, 0])) == len(SEEDS)   # every life a robot of its own
    off = draw(Envelope(), SEEDS)
    assert all(np.all(getattr(off, k) == (k != "latency_s")) for k in off._fields)
    # the values added later are drawn after the others: those stay what they were
    before = draw(WIDE._replace(slide=0.0, friction=0.0), SEEDS)
    assert all(np.array_equal(a, b) for a, b in zip(together[:5], before[:5]))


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


def _drive_into_the_top_wall(slide: float, steps: int = 40) -> World:
    """A robot driven straight at 60 degrees into the paper arena's top wall (y = 1 m)."""
    world = World(ARENA, 1, noise=False, envelope=Envelope(slide=1.0))
    world.reset(np.array([[0.5, 0.9, 60.0]]), SEEDS[:1])
    world.slide[:] = slide
    for _ in range(steps):
        world.read()
        world.drive(np.array([5]), np.array([5]))
        world.advance(0.1)
    return world


def test_a_robot_that_keeps_none_of_its_slide_stops_where_it_struck_the_wall():
    plain = World(ARENA, 1, noise=False)
    plain.reset(np.array([[0.5, 0.9, 60.0]]), SEEDS[:1])
    for _ in range(40):
        plain.read()
        plain.drive(np.array([5]), np.array([5]))
        plain.advance(0.1)
    top = 1.0 - PR.radius_m
    struck_x = 0.5 + (top - 0.9) / np.tan(np.radians(60))
    whole = plain.poses()[0, 0] - struck_x   # the push-out's slide along the wall
    assert whole > 0.03
    for slide in (0.0, 0.25, 1.0):
        world = _drive_into_the_top_wall(slide)
        x, y, th = world.poses()[0]
        assert y == pytest.approx(top, abs=1e-9) and th == pytest.approx(60.0)
        assert x == pytest.approx(struck_x + slide * whole, abs=1e-9)
        assert world.collisions[0] == 1
    assert np.array_equal(_drive_into_the_top_wall(1.0).poses(), plain.poses())   # 1: as without


def test_a_robot_that_keeps_none_of_its_slide_stays_out_of_a_post_it_strikes():
    arena = load_arena("open")
    lamp = np.array([arena.lamps[0].x_m, arena.lamps[0].y_m])
    world = World(arena, 8, noise=False, envelope=Envelope(slide=1.0))
    offset = np.linspace(-0.035, 0.035, 8)   # driving at the post, off its centre line
    start = lamp + np.stack([np.full(8, -0.15), offset], 1)
    world.reset(np.column_stack([start, np.zeros(8)]), SEEDS[:8])
    world.slide[:] = 0.0
    for _ in range(60):
        world.read()
        world.drive(np.full(8, 5), np.full(8, 5))
        world.advance(0.1)
    d, _, _ = world.geo.signed_distance(world.x, world.y)
    assert np.all(d.min(axis=1) - PR.radius_m > -1e-6) and np.all(world.collisions == 1)
    gap = np.hypot(world.x - lamp[0], world.y - lamp[1]) - PR.radius_m - arena.lamps[0].radius_m
    assert np.all(gap < 1e-4)   # at the post, not stopped short of it
    start_gap = np.hypot(*(start - lamp).T)
    assert np.all(np.hypot(world.x - start[:, 0], world.y - start[:, 1]) < start_gap)


def test_a_drawn_robots_shell_has_its_own_friction_in_the_dynamic_mode():
    world = World(ARENA, 3, mode="dynamic", noise=False, envelope=Envelope(friction=0.5))
    world.reset(np.array([[0.3, 0.5, 0.0], [0.5, 0.3, 90.0], [0.7, 0.6, 180.0]]), SEEDS[:3])
    got = [pb.getDynamicsInfo(b, -1, physicsClientId=c)[1] for c, _, b in world.dyn.worlds]
    assert np.allclose(got, SHELL_FRICTION * world.drawn.friction)
    assert len(set(got)) == 3 and all(0.1 <= f <= 0.3 for f in got)
