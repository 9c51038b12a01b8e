"""The IR proximity and ambient-light models, through the simulated robot (real PyBullet ray
casts), and the ``sense`` command. Expected shapes come from the profile and the sensor facts in
the reference (about 1000 within 1 cm, blind by 5 to 6 cm; 500 in the dark, 50 at a lamp)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kernel_inputs import RNG, spread
from khepera_s2r.cli import build_parser
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import Arena, Box, Cylinder, Lamp, Light, load_arena
from khepera_s2r.sim.sensors import quantize
from khepera_s2r.sim.world import SimRobot, World

PR = profile()
FRONT_X = PR.sensor_xy_m[2, 0]      # S2/S3 sit this far ahead of the centre
S2_Y = PR.sensor_xy_m[2, 1]


def arena(**parts) -> Arena:
    return Arena("test", 1.0, 1.0, 0.02, **parts)


def reading(a: Arena, pose, noise: bool = False, seed: int = 0):
    robot = SimRobot(a, pose, seed, noise=noise)
    try:
        frame = robot.read()
        assert robot.pose == pytest.approx(pose)   # the pose is free: nothing moved the robot
        return frame.proximity, frame.light
    finally:
        robot.close()


def batch(a: Arena, pose, n: int, noise: bool):
    """One frame from each of n robots at the same pose, robot k with life seed k."""
    w = World(a, n, noise=noise)
    try:
        w.reset(np.tile(pose, (n, 1)), [np.random.SeedSequence(k) for k in range(n)])
        return w.read()
    finally:
        w.close()


# ---- proximity ---------------------------------------------------------------------------------

def wall_reading(gap_m: float, noise: bool = False):
    """Facing the right-hand wall with S2/S3 gap_m from it."""
    return reading(arena(), (1.0 - gap_m - FRONT_X, 0.5, 0.0), noise)[0]


def test_ir_curve_against_a_wall():
    gaps = [0.005, 0.01, 0.02, 0.03, 0.05, 0.08]
    values = np.array([wall_reading(g) for g in gaps])          # (6, 8)
    assert values.dtype.kind == "i" and values.min() >= 0 and values.max() <= PR.prox_max
    front = values[:, 2]
    assert np.array_equal(front, values[:, 3])                  # S2 and S3 see the same wall
    assert front[0] >= 950 and front[1] >= 900                   # about 1000 within 1 cm
    assert np.all(np.diff(front[:5]) < 0)                        # falls with distance ...
    assert front[4] < 60 and front[5] == 0                       # ... near zero by 5 cm, 0 at 8 cm
    # the obliquely facing S1/S4 see the wall less; the sides and back see nothing
    assert np.all(values[:, 1] <= front) and np.array_equal(values[:, 1], values[:, 4])
    assert values[1:, [0, 5, 6, 7]].max() == 0


def test_rear_sensors_see_a_wall_behind():
    back_x = -PR.sensor_xy_m[6, 0]
    prox, _ = reading(arena(), (1.0 - 0.01 - back_x, 0.5, 180.0))
    assert prox[6] >= 900 and prox[7] >= 900
    assert prox[[0, 1, 2, 3, 4, 5]].max() == 0


def test_a_wall_is_seen_from_any_heading_the_same_way():
    # the same geometry relative to the robot, in four orientations against four walls
    d = 0.01 + FRONT_X
    poses = [(1 - d, 0.5, 0.0), (0.5, 1 - d, 90.0), (d, 0.5, 180.0), (0.5, d, -90.0)]
    frames = [reading(arena(), pose)[0] for pose in poses]
    assert all(np.array_equal(frames[0], f) for f in frames[1:])


@pytest.mark.parametrize("side,sensor", [(1, 1), (-1, 4)])
def test_a_thin_cylinder_off_axis_is_seen(side, sensor):
    # a 6 mm post 30 degrees off the nose, 4.5 cm from the centre: between S1/S4 and S2/S3
    b = math.radians(30) * side
    post = Cylinder(0.5 + 0.045 * math.cos(b), 0.5 + 0.045 * math.sin(b), 0.003)
    prox, _ = reading(arena(cylinders=(post,)), (0.5, 0.5, 0.0))
    assert prox[sensor] > 20
    assert prox[5 if side == 1 else 0] == 0 and prox[6:].max() == 0


def test_ir_noise_stays_within_its_band_and_fills_it():
    pose = (1.0 - 0.02 - FRONT_X, 0.5, 0.0)
    clean = batch(arena(), pose, 1, noise=False)[0][0]
    noisy = batch(arena(), pose, 300, noise=True)[0]
    assert np.array_equal(clean, wall_reading(0.02))
    lit = clean > 50
    assert lit.sum() >= 4
    bound = PR.prox_noise * (clean + 0.5) + 1                     # +-10 %, +-1 for rounding
    assert np.all(np.abs(noisy - clean) <= bound)
    assert np.all(noisy[:, ~lit] <= PR.prox_noise * clean[~lit] + 1)
    # both edges of the band are reached
    rel = noisy[:, lit] / clean[lit] - 1
    assert rel.max() > 0.8 * PR.prox_noise and rel.min() < -0.8 * PR.prox_noise
    assert len(np.unique(noisy[:, 2])) > 20


def test_readings_are_integers_in_range_everywhere():
    a = arena(boxes=(Box(0.5, 0.5, 0.2, 0.05, 30.0),), cylinders=(Cylinder(0.3, 0.7, 0.02),),
              lamps=(Lamp(0.15, 0.85), Lamp(0.85, 0.15)), ambient=0.1)
    rng = np.random.default_rng(2)
    n = 200
    w = World(a, n, noise=True)
    w.reset(np.column_stack([rng.uniform(0, 1, (n, 2)), rng.uniform(-180, 180, n)]),
            [np.random.SeedSequence(k) for k in range(n)])
    prox, light = w.read()
    w.close()
    assert prox.shape == light.shape == (n, 8)
    assert prox.dtype.kind == light.dtype.kind == "i"
    assert prox.min() >= 0 and prox.max() <= PR.prox_max and prox.max() > 500
    assert light.min() >= 0 and light.max() <= PR.light_max


# ---- light -------------------------------------------------------------------------------------

def test_darkness_reads_the_dark_value():
    dark = PR.light_dark
    _, off = reading(arena(lamps=(Lamp(0.5, 0.5, on=False),)), (0.3, 0.5, 0.0))
    assert np.all(off == dark)
    far = Arena("big", 8.0, 8.0, 0.02, lamps=(Lamp(7.9, 7.9),))
    _, light = reading(far, (0.1, 0.1, 45.0))
    assert np.all(light <= dark) and np.all(light >= dark - 5)


def test_right_at_a_lamp_reads_the_bright_value():
    # a lamp without a post, 3 mm in front of S2
    lamp = Lamp(0.5 + FRONT_X + 0.003, 0.5 + S2_Y, radius_m=0.0)
    _, light = reading(arena(lamps=(lamp,)), (0.5, 0.5, 0.0))
    assert PR.light_bright <= light[2] <= PR.light_bright + 10
    assert light[3] > light[2] + 100              # S3, 12 mm aside, sees it far off its axis


def test_light_falls_off_with_distance_on_axis():
    lamp = Lamp(0.5, 0.5)
    values = [reading(arena(lamps=(lamp,)), (0.5 - d - FRONT_X, 0.5 - S2_Y, 0.0))[1][2]
              for d in (0.05, 0.10, 0.20, 0.40)]
    assert np.all(np.diff(values) > 0)          # farther is darker (higher)
    assert values[0] < 150 and values[-1] < PR.light_dark - 50


def test_light_falls_off_with_angle_and_is_dark_outside_the_cone():
    """Eight sensors at one point 10 cm from a lamp, facing further and further away from it."""
    w = World(arena(lamps=(Lamp(0.6, 0.5),)), 1, noise=False)
    try:
        cone = PR.light_cone_half_angle_rad
        off = np.array([0.0, 0.25, 0.5, 0.75, 0.95, 1.05, 1.5, min(3.0, math.pi / cone)]) * cone
        sx, sy = np.full((1, 8), 0.5), np.full((1, 8), 0.5)
        prox, light = w.sensors.read(sx, sy, off[None, :], np.array([0.4]), np.array([0.5]),
                                     np.array([False]), None)
    finally:
        w.close()
    inside = light[0, :5]
    assert np.all(np.diff(inside) > 0) and inside[-1] < PR.light_dark
    assert np.all(light[0, 5:] == PR.light_dark)
    assert prox.shape == (1, 8) and not prox.any()


def test_a_box_between_robot_and_lamp_blocks_the_light():
    lamp = Lamp(0.6, 0.5)
    pose = (0.3, 0.5, 0.0)
    _, open_ = reading(arena(lamps=(lamp,)), pose)
    _, blocked = reading(arena(lamps=(lamp,), boxes=(Box(0.45, 0.5, 0.02, 0.15),)), pose)
    _, post = reading(arena(lamps=(lamp,), cylinders=(Cylinder(0.45, 0.5, 0.04),)), pose)
    _, aside = reading(arena(lamps=(lamp,), boxes=(Box(0.45, 0.2, 0.02, 0.15),)), pose)
    assert open_[2] < PR.light_dark - 100
    assert np.all(blocked == PR.light_dark)
    assert post[2] == post[3] == PR.light_dark
    assert np.array_equal(aside, open_)          # a box off the line changes nothing


def test_a_lamp_post_does_not_hide_its_own_lamp():
    lamp = Lamp(0.6, 0.5, radius_m=0.03)
    _, light = reading(arena(lamps=(lamp,), boxes=(Box(0.2, 0.2, 0.05, 0.05),)), (0.45, 0.5, 0.0))
    assert light[2] < PR.light_dark - 100


def test_room_ambient_and_a_window_lower_the_readings():
    pose = (0.5, 0.5, 0.0)
    _, dark = reading(arena(), pose)
    _, dim = reading(arena(ambient=0.1), pose)
    _, bright = reading(arena(ambient=1.0), pose)
    assert np.all(dark == PR.light_dark)
    assert len(set(dim)) == 1 and len(set(bright)) == 1          # uniform
    assert bright[0] < dim[0] < PR.light_dark
    # a window to the east: seen by the sensors facing it, not by those facing away
    _, win = reading(arena(lights=(Light("window", 0.5, heading_deg=0.0, elevation_deg=30.0),)), pose)
    assert win[2] == win[3] < win[1] == win[4] < PR.light_dark
    assert win[6] == win[7] == PR.light_dark
    _, turned = reading(arena(lights=(Light("window", 0.5, heading_deg=0.0, elevation_deg=30.0),)),
                        (0.5, 0.5, 180.0))
    assert turned[6] == turned[7] < PR.light_dark and turned[2] == PR.light_dark
    # a desk lamp in the room (not a target): a point source with fall-off
    near = reading(arena(lights=(Light("point", 1.0, x_m=0.8, y_m=0.5, z_m=0.1),)), pose)[1]
    far = reading(arena(lights=(Light("point", 1.0, x_m=3.0, y_m=0.5, z_m=0.1),)), pose)[1]
    assert near[2] < far[2] < PR.light_dark


def test_light_noise_stays_within_5_percent_and_fills_the_band():
    a = arena(lamps=(Lamp(0.6, 0.5),))
    pose = (0.4, 0.5, 0.0)
    clean = batch(a, pose, 1, noise=False)[1][0]
    noisy = batch(a, pose, 300, noise=True)[1]
    assert np.all(np.abs(noisy - clean) <= PR.light_noise * (clean + 0.5) + 1)
    rel = noisy / clean - 1
    assert rel.max() > 0.8 * PR.light_noise and rel.min() < -0.8 * PR.light_noise


# ---- the noise and quantizing kernel, bit for bit with numpy -----------------------------------

def test_quantizing_is_the_numpy_formula():
    prox, light = np.abs(spread(300, 8)) * 300, np.abs(spread(300, 8)) * 200
    prox[:5], light[:5] = 0.5, 2.5                  # ties round half to even
    u = RNG.random((300, 16))
    band = np.repeat([PR.prox_noise, PR.light_noise], 8)
    top = np.repeat([PR.prox_max, PR.light_max], 8).astype(float)
    out = np.empty((2, 300, 8), np.int64)
    quantize(prox, light, u, True, np.tile(band, (300, 1)), np.ones((300, 16)), PR.light_dark, top,
             out)
    noisy = np.concatenate([prox, light], axis=1) * (1.0 + band * (2.0 * u - 1.0))
    want = np.minimum(np.maximum(np.rint(noisy), 0), top).astype(np.int64)
    assert np.array_equal(np.concatenate([out[0], out[1]], axis=1), want)


def test_quantizing_applies_each_robots_gains_and_noise():
    """The envelope's robots (``sim.envelope``): a proximity value times its gain, a light
    value's drop from dark times its gain, each robot's own noise band."""
    prox, light = np.abs(spread(300, 8)) * 300, PR.light_dark - np.abs(spread(300, 8)) * 200
    u = RNG.random((300, 16))
    gain, scale = 0.7 + 0.6 * RNG.random((300, 16)), 1 + RNG.random((300, 1))
    band = np.repeat([PR.prox_noise, PR.light_noise], 8) * scale
    top = np.repeat([PR.prox_max, PR.light_max], 8).astype(float)
    out = np.empty((2, 300, 8), np.int64)
    quantize(prox, light, u, True, band, gain, PR.light_dark, top, out)
    gained = np.concatenate([prox * gain[:, :8], PR.light_dark - (PR.light_dark - light) * gain[:, 8:]],
                            axis=1)
    want = np.minimum(np.maximum(np.rint(gained * (1.0 + band * (2.0 * u - 1.0))), 0), top)
    assert np.array_equal(np.concatenate([out[0], out[1]], axis=1), want.astype(np.int64))


# ---- the sense command -------------------------------------------------------------------------

def test_sense_json(cli):
    pose = (0.9, 0.2, -30.0)
    r = cli("sense", "--pose", ",".join(map(str, pose)), "--json", "--no-noise")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("proximity", "light"):
        assert len(out[key]) == 8 and all(isinstance(v, int) for v in out[key])
    assert [out["pose"][k] for k in ("x_m", "y_m", "heading_deg")] == pytest.approx(pose)
    prox, light = reading(load_arena("paper"), pose)
    assert out["proximity"] == prox.tolist() and out["light"] == light.tolist()
    assert min(out["light"]) < PR.light_dark      # the bottom-right lamp is in view


def test_sense_noise_follows_the_seed(cli):
    args = ("sense", "--pose", "0.8,0.2,-45", "--json")
    a, b, c = (json.loads(cli(*args, "--seed", s).stdout) for s in (1, 1, 2))
    assert a == b and a["light"] != c["light"]


def test_sense_table_output(cli):
    r = cli("sense", "--pose", "0.5,0.5,90")
    assert r.returncode == 0
    lines = r.stdout.splitlines()
    assert lines[1].split()[1:] == list(PR.sensor_names)
    assert [len(line.split()) for line in lines[2:4]] == [9, 9]


def test_help_lists_every_command(cli):
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    r = cli("--help")
    assert r.returncode == 0
    assert len(sub.choices) >= 3
    for name in sub.choices:
        assert name in r.stdout


@pytest.mark.parametrize("pose", ["1,2", "a,b,c", "0.5,0.5,nan", "0.5;0.5;0", "1,2,3,4"])
def test_bad_pose_is_a_one_line_error(cli, pose):
    r = cli("sense", f"--pose={pose}")
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "pose" in lines[0] and "Traceback" not in r.stderr
