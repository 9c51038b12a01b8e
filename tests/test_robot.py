"""The robot profile and the URDF generated from it: one source of truth, loaded by real PyBullet,
sensor frames where the profile puts them; malformed profiles fail naming the field."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from khepera_s2r.errors import InputError
from khepera_s2r.paths import HARDWARE
from khepera_s2r.control.odometry import Odometry
from khepera_s2r.robot import load_profile, profile
from khepera_s2r.sim.urdf import urdf_path, urdf_text
from khepera_s2r.sim.arena import Arena
from khepera_s2r.sim.bullet import pb as p
from khepera_s2r.sim.world import SimRobot


@pytest.fixture
def client():
    c = p.connect(p.DIRECT)
    yield c
    p.disconnect(c)


def urdf_xml(text: str) -> ET.Element:
    """The URDF's elements, comments dropped (their well-formedness has a test of its own)."""
    return ET.fromstring(re.sub(r"<!--.*?-->", "", text, flags=re.S))


def load_robot(client, xy=(0.0, 0.0), heading_deg=0.0):
    """The URDF with its body frame at (x, y, axle height): resetBasePosition places the base's
    inertial frame, which sits above the body frame."""
    pr = profile()
    b = p.loadURDF(str(urdf_path()), physicsClientId=client)
    orn = p.getQuaternionFromEuler([0, 0, math.radians(heading_deg)])
    com = p.multiplyTransforms([xy[0], xy[1], pr.wheel_radius_m], orn,
                               p.getDynamicsInfo(b, -1, physicsClientId=client)[3], [0, 0, 0, 1])[0]
    p.resetBasePositionAndOrientation(b, com, orn, physicsClientId=client)
    joints = {p.getJointInfo(b, j, physicsClientId=client)[12].decode(): j
              for j in range(p.getNumJoints(b, physicsClientId=client))}
    return b, joints


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def test_committed_urdf_is_generated_from_the_profile():
    assert urdf_path().read_text() == urdf_text(profile())


def test_urdf_is_well_formed_xml():
    # XML forbids "--" inside a comment; PyBullet's parser tolerates it, ROS tools and
    # xml.etree do not.
    ET.fromstring(urdf_text(profile()))


def test_urdf_follows_a_changed_profile(tmp_path):
    text = (HARDWARE / "khepera.toml").read_text().replace("diameter_m = 0.055", "diameter_m = 0.070")
    (tmp_path / "big.toml").write_text(text)
    big = load_profile(tmp_path / "big.toml")
    body = urdf_xml(urdf_text(big)).find("link[@name='body']/collision/geometry/cylinder")
    assert float(body.get("radius")) == pytest.approx(0.035)


def test_ir_frames_sit_at_the_profile_sensor_poses(client):
    pr = profile()
    x0, y0, h0 = 0.3, 0.4, 30.0
    b, joints = load_robot(client, (x0, y0), h0)
    c, s = math.cos(math.radians(h0)), math.sin(math.radians(h0))
    for i, ((sx, sy), sth) in enumerate(zip(pr.sensor_xy_m, pr.sensor_heading_rad)):
        st = p.getLinkState(b, joints[f"ir{i}"], computeForwardKinematics=True, physicsClientId=client)
        pos, yaw = st[4], p.getEulerFromQuaternion(st[5])[2]
        assert pos[0] == pytest.approx(x0 + c * sx - s * sy, abs=1e-4)
        assert pos[1] == pytest.approx(y0 + s * sx + c * sy, abs=1e-4)
        assert pos[2] == pytest.approx(pr.prox_height_m, abs=1e-4)
        assert wrap(yaw - math.radians(h0) - sth) == pytest.approx(0.0, abs=1e-4)


def test_body_is_a_55mm_cylinder(client):
    pr = profile()
    assert pr.diameter_m == pytest.approx(0.055, abs=0.003)   # 55-58 mm in the sources
    root = urdf_xml(urdf_path().read_text())
    cyl = root.find("link[@name='body']/collision/geometry/cylinder")
    assert 2 * float(cyl.get("radius")) == pytest.approx(pr.diameter_m, abs=1e-4)
    # as PyBullet loaded it: rays from all round at mid-height hit the hull at the radius
    # (plus Bullet's convex-hull margin of about 1 mm)
    b, _ = load_robot(client)
    z = pr.wheel_radius_m + pr.height_m / 3
    for a in np.radians(np.arange(0, 360, 30)):
        hit = p.rayTest([0.1 * np.cos(a), 0.1 * np.sin(a), z], [0, 0, z], physicsClientId=client)[0]
        assert hit[0] == b and hit[1] == -1
        assert np.hypot(*hit[3][:2]) == pytest.approx(pr.radius_m, abs=1.5e-3)


def test_wheels_are_continuous_joints_at_the_wheel_base(client):
    pr = profile()
    joints = {j.get("name"): j for j in urdf_xml(urdf_path().read_text()).iter("joint")}
    for side, sign in (("left", 1), ("right", -1)):
        j = joints[f"wheel_{side}_joint"]
        assert j.get("type") == "continuous"
        assert [float(v) for v in j.find("axis").get("xyz").split()] == [0, 1, 0]
        assert float(j.find("origin").get("xyz").split()[1]) == pytest.approx(sign * pr.wheel_base_m / 2)
    b, names = load_robot(client)
    for side in ("left", "right"):
        info = p.getJointInfo(b, names[f"wheel_{side}"], physicsClientId=client)
        assert info[2] == p.JOINT_REVOLUTE and info[8] > info[9]   # no limits: continuous
    fixed = [n for n in names if not n.startswith("wheel")]
    assert all(p.getJointInfo(b, names[n], physicsClientId=client)[2] == p.JOINT_FIXED for n in fixed)


def test_profile_values_are_consistent():
    pr = profile()
    assert pr.sensor_xy_m.shape == (8, 2) and pr.sensor_heading_rad.shape == (8,)
    assert pr.sensor_names == tuple(f"S{i}" for i in range(8))
    # every sensor sits on the body, and S2/S3 face forward at the front
    assert np.all(np.hypot(*pr.sensor_xy_m.T) <= pr.radius_m)
    assert pr.sensor_xy_m[2, 0] == pr.sensor_xy_m[3, 0] == pytest.approx(0.025)
    assert pr.sensor_heading_rad[2] == pr.sensor_heading_rad[3] == 0.0
    assert pr.prox_ray_weights.sum() == pytest.approx(1.0)
    assert np.all(np.diff(pr.prox_curve_value) <= 0) and pr.prox_curve_value[-1] == 0


PROFILE_BREAKS = [
    ("diameter_m = 0.055", "", "body.diameter_m"),
    ("diameter_m = 0.055", 'diameter_m = "big"', "body.diameter_m"),
    ("diameter_m = 0.055", "diameter_m = 5.0", "body.diameter_m"),
    ("speed_max_units = 127", "speed_max_units = 12.7", "units.speed_max_units"),
    ('parity = "N"', 'parity = "X"', "link.parity"),
    ("curve_mm = [0, 8, 10,", "curve_mm = [0, 10, 8,", "proximity.curve_mm"),
    ("[[sensor]]\nname = \"S7\"", "[[ignored]]\nname = \"S7\"", "sensor"),
    ("[motors]", "[motor]", "motors"),
]


@pytest.mark.parametrize("old,new,field", PROFILE_BREAKS)
def test_malformed_profile_names_the_field(tmp_path, old, new, field):
    text = (HARDWARE / "khepera.toml").read_text()
    assert old in text
    path = tmp_path / "khepera.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as e:
        load_profile(path)
    assert e.value.field == field
    msg = str(e.value)
    assert str(path) in msg and field in msg and "\n" not in msg


def test_profile_that_is_not_toml(tmp_path):
    path = tmp_path / "khepera.toml"
    path.write_text("[body\ndiameter_m = 0.055\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_profile(path)


def test_odometry_follows_the_noise_free_kinematic_robot():
    arena = Arena("open", 2.0, 2.0, 0.02)
    robot = SimRobot(arena, (1.0, 1.0, 20.0), noise=False)
    odo = Odometry(robot.pose)
    odo.update(*robot.wheel_travel_m)
    for left, right in [(10, 10)] * 10 + [(3, 8)] * 20 + [(-5, 5)] * 5 + [(8, 2)] * 15:
        robot.drive(left, right)
        robot.wait(0.1)
        pose = odo.update(*robot.wheel_travel_m)
        assert math.hypot(pose[0] - robot.pose[0], pose[1] - robot.pose[1]) < 1e-3
        assert abs(pose[2] - robot.pose[2]) < 0.1
    robot.close()
