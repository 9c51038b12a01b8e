"""The fast paths cast only the rays that can hit; casting every ray must give the same bits."""

import numpy as np

from khepera_s2r.sim.arena import parse_arena
from khepera_s2r.sim.world import World

# walls, a rotated box, a cylinder and lamp posts: every kind of solid the culling reasons about
ARENA = parse_arena({
    "size_m": [1.0, 1.0],
    "box": [{"x_m": 0.5, "y_m": 0.5, "width_m": 0.2, "depth_m": 0.05, "angle_deg": 30}],
    "cylinder": [{"x_m": 0.25, "y_m": 0.6, "radius_m": 0.03}],
    "lamp": [{"x_m": 0.15, "y_m": 0.85}, {"x_m": 0.8, "y_m": 0.3}],
}, "<test>")


def _run(cull: bool, poses: np.ndarray, steps: int = 120):
    n = len(poses)
    world = World(ARENA, n)
    world.sensors.cull = cull
    world.reset(poses, [np.random.SeedSequence(i) for i in range(n)])
    drive = np.random.default_rng(1)
    frames = []
    for _ in range(steps):
        frames.append(world.read())
        world.drive(drive.integers(-10, 11, n), drive.integers(-10, 11, n))
        world.advance(0.1)
    out = frames, world.poses(), world.sensors.rays_cast
    world.close()
    return out


def test_culled_rays_would_have_missed():
    rng = np.random.default_rng(0)
    n = 150
    poses = np.c_[rng.uniform(0, 1, (n, 2)), rng.uniform(-180, 180, n)]
    fast, fast_poses, fast_rays = _run(True, poses)
    full, full_poses, full_rays = _run(False, poses)
    for (p1, l1), (p2, l2) in zip(fast, full):
        assert np.array_equal(p1, p2) and np.array_equal(l1, l2)
    assert np.array_equal(fast_poses, full_poses)
    assert fast_rays * 4 < full_rays            # and it is worth it
    assert any((p > 0).any() for p, _ in fast)  # the robots did see solids


def test_large_ray_batches_are_all_answered():
    """pybullet answers nothing for a batch of 16384 rays or more; the caster splits batches,
    so a 20,000-ray cast (the perceptron labels cast that many) sees what small casts see."""
    from khepera_s2r.sim.sensors import cast_rays

    world = World(ARENA, 1)
    rng = np.random.default_rng(2)
    n = 20_000
    frm = np.c_[rng.uniform(0, 1, (n, 2)), np.full(n, 0.012)]
    a = rng.uniform(-np.pi, np.pi, n)
    to = frm + np.c_[0.1 * np.cos(a), 0.1 * np.sin(a), np.zeros(n)]
    whole = cast_rays(world.client, frm, to)
    parts = np.concatenate([cast_rays(world.client, frm[i:i + 1000], to[i:i + 1000])
                            for i in range(0, n, 1000)])
    world.close()
    assert np.array_equal(whole, parts) and (whole[16_000:] < 1).any()


def _hugging(n: int, rng) -> np.ndarray:
    """Poses whose rim is within 3 cm of a solid (walls, corners, the rotated box, the cylinder,
    the lamp posts): where evolved robots live and nearly every cast ray hits."""
    geo = ARENA.geometry()
    out = []
    while len(out) < n:
        x, y = rng.uniform(0, 1, 2)
        gap = geo.signed_distance(np.array([x]), np.array([y]))[0].min() - 0.0275
        if 0 <= gap < 0.03:
            out.append((x, y, rng.uniform(-180, 180)))
    return np.array(out)


def test_culling_is_exact_where_robots_hug_the_solids():
    poses = _hugging(150, np.random.default_rng(3))
    fast, fast_poses, fast_rays = _run(True, poses, 60)
    full, full_poses, _ = _run(False, poses, 60)
    for (p1, l1), (p2, l2) in zip(fast, full):
        assert np.array_equal(p1, p2) and np.array_equal(l1, l2)
    assert np.array_equal(fast_poses, full_poses)
    assert (fast[0][0] > 0).sum() > 300       # most of them see something at once


def test_a_robot_that_has_not_moved_reads_what_a_new_world_reads():
    """Readings of robots that did not move since the last read are reused; they must be what
    computing them afresh gives."""
    poses = _hugging(20, np.random.default_rng(4))
    world = World(ARENA, 20, noise=False)
    world.reset(poses, [np.random.SeedSequence(i) for i in range(20)])
    world.read()
    moving = np.arange(20) % 2 == 0
    world.drive(np.where(moving, 5, 0), np.where(moving, -5, 0))   # half turn, half stand
    world.advance(0.1)
    again = world.read()
    fresh = World(ARENA, 20, noise=False)
    fresh.reset(world.poses(), [np.random.SeedSequence(i) for i in range(20)])
    new = fresh.read()
    world.close()
    fresh.close()
    assert np.array_equal(again[0], new[0]) and np.array_equal(again[1], new[1])


def test_evaluate_keeps_its_world_and_gives_the_same_lives():
    from khepera_s2r.control.perceptron import load_detectors
    from khepera_s2r.control.variation import ramped_half_and_half
    from khepera_s2r.evolve import fitness

    progs = ramped_half_and_half(np.random.default_rng(6), 6)
    seeds = [np.random.SeedSequence(9, spawn_key=(i,)) for i in range(6)]
    life = fitness.Life(ARENA, 150)
    det = load_detectors()
    first = fitness.evaluate(progs, det, life, (0.2, 0.2, 45.0), seeds, record=(0, 5))
    kept = fitness._local.worlds[(ARENA, 6, True, None)]
    second = fitness.evaluate(progs, det, life, (0.2, 0.2, 45.0), seeds, record=(0, 5))
    assert fitness._local.worlds[(ARENA, 6, True, None)] is kept
    fitness._local.worlds.clear()
    kept.close()
    fresh = fitness.evaluate(progs, det, life, (0.2, 0.2, 45.0), seeds, record=(0, 5))
    for r in (second, fresh):
        assert np.array_equal(r.fitness, first.fitness) and np.array_equal(r.paths[5], first.paths[5])


def test_a_ray_that_surely_crosses_a_post_hits_it():
    """An occlusion ray is not cast when its segment surely crosses a post
    (``geometry.segment_crosses``): Bullet's cast must hit every such segment, grazing ones
    and those that start just outside the post included."""
    from khepera_s2r.sim.arena import Arena, Lamp, build_bodies
    from khepera_s2r.sim.bullet import pb
    from khepera_s2r.sim.geometry import segment_crosses
    from khepera_s2r.sim.light import SURE_MARGIN_M
    from khepera_s2r.sim.sensors import cast_rays

    arena = Arena("post", 1.0, 1.0, 0.02, lamps=(Lamp(0.5, 0.5),))
    geo = arena.geometry()
    client = pb.connect(pb.DIRECT)
    build_bodies(arena, client, rows=[len(arena.walls())])   # the post alone
    rng = np.random.default_rng(5)
    n, r = 20_000, arena.lamps[0].radius_m
    a = rng.uniform(-np.pi, np.pi, n)
    start = 0.5 + (r + rng.uniform(0, 0.003, n))[:, None] * np.c_[np.cos(a), np.sin(a)]
    aim = 0.5 + rng.uniform(-1.1 * r, 1.1 * r, (n, 2))      # through the post, or just past it
    end = start + (aim - start) * rng.uniform(2, 20, n)[:, None]
    z = np.full((n, 1), 0.012)
    hit = cast_rays(client, np.c_[start, z], np.c_[end, z]) < 1.0
    pb.disconnect(client)
    skip = np.zeros(len(geo.box_c) + len(geo.circ), bool)
    sure = np.array([segment_crosses(*s, *e, SURE_MARGIN_M, geo.circ, skip)
                     for s, e in zip(start, end)])
    assert sure.sum() > n // 2 and hit[sure].all()
    assert not hit.all()    # and some of the others miss: the rule is not trivially true
