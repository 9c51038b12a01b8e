"""The batched dynamic mode (``sim/dynamic.py``): the N URDF robots of a ``World`` live what each
lives in a world of one, bit for bit; they never push each other, and each still meets the walls
and posts and counts its touches. And the dynamic mode against the kinematic one: the same
moves end within the documented tolerance, a post passed within wheel reach is touched in
neither, and against a wall the two part as docs/simulator.md says."""

from __future__ import annotations

import math

import numpy as np
import pytest

from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import Arena, Box, Cylinder, Lamp, load_arena
from khepera_s2r.sim.bullet import pb
from khepera_s2r.sim.world import SimRobot, World
from sim_helpers import drive, open_arena

R = profile().radius_m


def clutter() -> Arena:
    return Arena("test", 1.0, 1.0, 0.02, boxes=(Box(0.5, 0.5, 0.2, 0.05, 30.0),),
                 cylinders=(Cylinder(0.3, 0.7, 0.01), Cylinder(0.75, 0.25, 0.04)),
                 lamps=(Lamp(0.15, 0.85), Lamp(0.85, 0.15)), ambient=0.05)


def lives(arena, poses, seeds, commands, noise=True):
    """Every step's frames, poses and collision events of the robots in one world, and their
    collisions at the end. ``commands`` (steps, N, 2) wheel speeds."""
    n = len(poses)
    w = World(arena, n, "dynamic", noise=noise)
    try:
        w.reset(np.asarray(poses, float), seeds)
        steps = []
        for cmd in commands:
            prox, light = w.read()
            w.drive(cmd[:, 0], cmd[:, 1])
            steps.append((prox, light, w.poses(), w.advance(0.1).collision))
        return steps, w.collisions.copy()
    finally:
        w.close()


def test_robots_in_one_world_live_what_each_lives_alone():
    """Sensor frames, poses and collision events at every step, noise on: a World of 8 against 8
    Worlds of one."""
    n, steps = 8, 150
    poses = [(0.1 + 0.11 * k, 0.1 + 0.1 * (k % 3), 45.0 * k) for k in range(n)]
    seeds = [np.random.SeedSequence(k) for k in range(n)]
    commands = np.random.default_rng(1).integers(-4, 11, (steps, n, 2))
    batch, coll = lives(clutter(), poses, seeds, commands)
    for k in range(n):
        alone, c = lives(clutter(), poses[k:k + 1], seeds[k:k + 1], commands[:, k:k + 1])
        assert c[0] == coll[k]
        for t in range(steps):
            for b, a in zip(batch[t], alone[t]):
                assert np.array_equal(b[k], a[0]), (k, t)
    assert coll.sum() > 0   # the lives met walls and solids


def test_overlapping_robots_do_not_push_each_other():
    """Two robots placed on the same spot: no contact between them, each drives as if alone."""
    cmd = np.tile([[[6, 8], [6, 8]]], (20, 1, 1))
    both, coll = lives(clutter(), [(0.2, 0.3, 0.0), (0.2, 0.3, 0.0)],
                       [np.random.SeedSequence(0)] * 2, cmd, noise=False)
    alone, _ = lives(clutter(), [(0.2, 0.3, 0.0)], [np.random.SeedSequence(0)], cmd[:, :1], noise=False)
    assert coll.tolist() == [0, 0]
    assert np.array_equal(both[-1][2][0], both[-1][2][1])
    assert np.array_equal(both[-1][2][:1], alone[-1][2])
    assert np.hypot(*(both[-1][2][0, :2] - [0.2, 0.3])) > 0.05   # they drove


def test_two_robots_in_one_bullet_world_never_collide():
    """The collision filter alone keeps robots apart: the second robot's links, put into the
    first one's Bullet world on the same spot, make no contact with it as both drive."""
    w = World(clutter(), 1, "dynamic", noise=False)
    try:
        w.reset(np.array([(0.2, 0.3, 0.0)]), [np.random.SeedSequence(0)])
        c, a = w.dyn.clients[0], w.dyn.bodies[0]
        b = w.dyn._robot(c)
        pb.resetBasePositionAndOrientation(b, *pb.getBasePositionAndOrientation(a, physicsClientId=c),
                                          physicsClientId=c)
        for _ in range(5):
            w.drive(np.array([5]), np.array([5]))
            w.advance(0.1)
        assert pb.getContactPoints(bodyA=a, bodyB=b, physicsClientId=c) == ()
        assert len(pb.getContactPoints(bodyA=b, physicsClientId=c)) > 0   # it stands on the floor
    finally:
        w.close()


def test_a_robot_beside_others_still_meets_walls_and_posts():
    """In a batch, the robot driven into the east wall and the one driven into a post stop there
    and count one collision each; the one in the open counts none."""
    post = Cylinder(0.75, 0.25, 0.04)
    poses = [(0.85, 0.7, 0.0), (0.75 - 0.04 - R - 0.1, 0.25, 0.0), (0.3, 0.3, 90.0)]
    cmd = np.tile([[[10, 10], [10, 10], [3, 3]]], (40, 1, 1))
    steps, coll = lives(clutter(), poses, [np.random.SeedSequence(k) for k in range(3)], cmd,
                        noise=False)
    end = steps[-1][2]
    assert coll.tolist() == [1, 1, 0]
    assert end[0, 0] == pytest.approx(1.0 - R, abs=2e-3)                       # at the wall
    assert np.hypot(end[1, 0] - post.x_m, end[1, 1] - post.y_m) < post.radius_m + R + 2e-3   # at the post
    assert np.hypot(end[2, 0] - 0.3, end[2, 1] - 0.3) > 0.05


def test_an_evaluation_lives_its_dynamic_lives_in_one_world_as_alone():
    """``evaluate`` in the dynamic mode (a batch in one World) gives each program what it gets
    evaluated alone."""
    from khepera_s2r.control.perceptron import load_detectors
    from khepera_s2r.control.variation import ramped_half_and_half
    from khepera_s2r.evolve.fitness import Life, evaluate
    from khepera_s2r.evolve.lives import start_pose

    arena, det = load_arena("paper"), load_detectors()
    progs = ramped_half_and_half(np.random.default_rng(2), 5)
    poses = np.array([start_pose(arena, np.random.SeedSequence(k)) for k in range(5)])
    seeds = [np.random.SeedSequence(10 + k) for k in range(5)]
    life = Life(arena, 60, mode="dynamic")
    res = evaluate(progs, det, life, poses, seeds, record=(3,), track=True)
    for k in range(5):
        one = evaluate(progs[k:k + 1], det, life, poses[k:k + 1], seeds[k:k + 1], record=(0,) if k == 3 else (),
                       track=True)
        assert (res.score[k], res.collisions[k], res.fitness[k]) == (one.score[0], one.collisions[0], one.fitness[0])
        assert np.array_equal(res.distance[k], one.distance[0], equal_nan=True)
        if k == 3:
            assert np.array_equal(res.paths[3], one.paths[0])


# ---- kinematic and dynamic agree ---------------------------------------------------------------

CASES = {
    "straight 2 s": ((0.3, 0.5, 0.0), [(10, 10, 20)]),
    "turn 1 s": ((0.5, 0.5, 0.0), [(-5, 5, 10)]),
    "arc 2 s": ((0.3, 0.3, 30.0), [(3, 8, 20)]),
    "into a wall": ((0.8, 0.5, 0.0), [(10, 10, 40)]),
}
# docs/simulator.md: the modes' gaps, noise off, as printed there (mm apart, degrees apart)
PRINTED_GAPS = {"straight 2 s": (0.9, 0.0), "turn 1 s": (0.0, 0.5), "arc 2 s": (0.7, 0.4),
                "into a wall": (1.0, 0.0)}


def run_case(mode, pose, commands):
    r = SimRobot(open_arena(), pose, mode=mode, noise=False)
    try:
        for left, right, steps in commands:
            drive(r, left, right, steps)
        return r.pose, r.collisions, r.wheel_travel_m
    finally:
        r.close()


@pytest.mark.parametrize("case", CASES)
def test_kinematic_and_dynamic_modes_agree(case, figures):
    pose, commands = CASES[case]
    (kx, ky, kh), kc, kw = run_case("kinematic", pose, commands)
    (dx, dy, dh), dc, dw = run_case("dynamic", pose, commands)
    apart_mm, apart_deg = math.hypot(kx - dx, ky - dy) * 1e3, abs((kh - dh + 180) % 360 - 180)
    assert apart_mm < 10 and apart_deg < 5.0   # the tolerance the docs state
    figures.check(f"{case}, mm apart", apart_mm, PRINTED_GAPS[case][0], tol=1.0, fmt=".1f")
    figures.check(f"{case}, degrees apart", apart_deg, PRINTED_GAPS[case][1], tol=1.0, fmt=".1f")
    figures.done()
    assert kc == dc
    assert np.allclose(kw, dw, atol=2e-3)
    if case == "into a wall":
        assert kc == 1 and abs(kx - (1 - R)) < 1e-9 and abs(dx - (1 - R)) < 2e-3


@pytest.mark.parametrize("offset_m", [0.044, 0.047])
def test_a_post_passed_within_wheel_reach_is_not_touched_in_either_mode(offset_m):
    """The contact model: a Khepera's wheels sit inside its 55 mm body, so a post passed 1.5 to
    4.5 mm clear of the body is not touched, though the URDF's wheel spheres (8 mm at +-26.5 mm)
    would reach it: in the dynamic mode they grip the ground only."""
    post = 0.015
    arena = open_arena(cylinders=(Cylinder(0.5, 0.5 + offset_m, post),))
    out = {}
    for mode in ("kinematic", "dynamic"):
        r = SimRobot(arena, (0.3, 0.5, 0.0), mode=mode, noise=False)
        try:
            drive(r, 10, 10, 40)
            out[mode] = r.pose, r.collisions
        finally:
            r.close()
    (kx, ky, kh), kc = out["kinematic"]
    (dx, dy, dh), dc = out["dynamic"]
    assert kc == dc == 0 and kx > 0.6   # past the post
    assert math.hypot(kx - dx, ky - dy) < 0.01 and abs(kh - dh) < 1.0


def test_against_a_wall_the_modes_part_as_the_docs_say(figures):
    """docs/simulator.md: driven into the north wall at 30 degrees for 3 s, the kinematic push-out
    keeps the heading and slides; the dynamic robot turns to face the wall. Which a real Khepera
    does is unmeasured: this holds what each mode does, not which is right."""
    pose = (0.3, 0.9, 30.0)
    (kx, _, kh), kc, _ = run_case("kinematic", pose, [(10, 10, 30)])
    (dx, _, dh), dc, _ = run_case("dynamic", pose, [(10, 10, 30)])
    assert kc == dc == 1
    figures.check("kinematic slide, cm", (kx - pose[0]) * 100, 20.8, tol=1.0, fmt=".1f")
    figures.check("kinematic heading, degrees", kh, 30.0, tol=1.0, fmt=".0f")
    figures.check("dynamic slide, cm", (dx - pose[0]) * 100, 15.1, tol=2.0, fmt=".1f")
    figures.check("dynamic heading, degrees", dh, 86.5, tol=5.0, fmt=".1f")
    figures.done()
