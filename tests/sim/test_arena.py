"""Arena files (the built-in paper arena, the ``arena`` command, malformed files through the real
CLI) and the 2-D geometry behind contacts and ray culling, checked against brute force and
against the PyBullet bodies the rays see."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from khepera_s2r.errors import InputError
from khepera_s2r.sim.arena import (Arena, Box, Cylinder, Lamp, arena_toml, builtin_arenas,
                                   load_arena)
from khepera_s2r.sim.geometry import Geometry
from khepera_s2r.sim.sensors import cast_rays
from khepera_s2r.sim.world import World

PNG = b"\x89PNG\r\n\x1a\n"


# ---- the built-in arena and the arena command ------------------------------------------------

def test_paper_arena_is_1m_square_with_lamps_in_opposite_corners():
    assert "paper" in builtin_arenas()
    a = load_arena("paper")
    assert (a.width_m, a.height_m) == (1.0, 1.0)
    assert len(a.lamps) == 2 and all(lp.on and lp.intensity > 0 for lp in a.lamps)
    top_left = [lp for lp in a.lamps if lp.x_m < 0.3 and lp.y_m > 0.7]
    bottom_right = [lp for lp in a.lamps if lp.x_m > 0.7 and lp.y_m < 0.3]
    assert len(top_left) == len(bottom_right) == 1
    assert a.boxes == () and a.cylinders == ()
    assert len(a.walls()) == 4


def test_arena_command_json_lists_lamps_and_size(cli):
    r = cli("arena", "paper", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["size_m"] == [1.0, 1.0]
    arena = load_arena("paper")
    assert [(lp["x"], lp["y"]) for lp in d["lamps"]] == [(lp.x_m, lp.y_m) for lp in arena.lamps]
    assert len(d["walls"]) == 4


def test_arena_command_lists_builtins_and_describes_one(cli):
    r = cli("arena")
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert r.returncode == 0 and {"paper", "office", "window"} <= set(names)
    r = cli("arena", "paper")
    assert r.returncode == 0
    assert sum(line.startswith("lamp") for line in r.stdout.splitlines()) == 2


def test_arena_command_draws_a_png(cli, tmp_path):
    out = tmp_path / "paper.png"
    r = cli("arena", "paper", "--png", out)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes().startswith(PNG)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


GOOD = 'size_m = [1.0, 0.8]\n'
MALFORMED = [
    ("bad_toml", "size_m = [1.0, 1.0\n", None),
    ("unknown_field", GOOD + 'colour = "red"\n', "colour"),
    ("wrong_type", GOOD + '[[box]]\nx_m = "a"\ny_m = 0.5\nwidth_m = 0.1\ndepth_m = 0.1\n', "box[0].x_m"),
    ("lamp_outside", GOOD + "[[lamp]]\nx_m = 0.5\ny_m = 0.9\n", "lamp[0].y_m"),
    ("missing_size", 'name = "nosize"\n', "size_m"),
    ("short_size", "size_m = [1.0]\n", "size_m"),
    ("unknown_in_table", GOOD + "[[cylinder]]\nx_m = 0.5\ny_m = 0.5\nradius = 0.1\n", "cylinder[0].radius"),
    ("bad_light", GOOD + '[room]\n[[room.light]]\nkind = "laser"\nintensity = 1\n', "room.light[0].kind"),
    ("lamp_beyond", GOOD + "[[lamp]]\nx_m = -0.1\ny_m = 0.5\n", "lamp[0].x_m"),
    ("negative_size", "size_m = [-1.0, 1.0]\n", "size_m"),
    ("negative_wall", GOOD + "wall_thickness_m = -0.02\n", "wall_thickness_m"),
    ("negative_box", GOOD + "[[box]]\nx_m = 0.5\ny_m = 0.5\nwidth_m = -0.1\ndepth_m = 0.1\n", "box[0].width_m"),
    ("negative_radius", GOOD + "[[cylinder]]\nx_m = 0.5\ny_m = 0.5\nradius_m = -0.1\n", "cylinder[0].radius_m"),
    ("negative_post", GOOD + "[[lamp]]\nx_m = 0.5\ny_m = 0.5\nradius_m = -0.01\n", "lamp[0].radius_m"),
    ("infinite", GOOD + "[[lamp]]\nx_m = inf\ny_m = 0.5\n", "lamp[0].x_m"),
]


@pytest.mark.parametrize("name,text,field", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_arena_is_one_line_naming_file_and_field(cli, tmp_path, name, text, field):
    path = write(tmp_path, f"{name}.toml", text)
    with pytest.raises(InputError) as e:
        load_arena(path)
    assert e.value.field == field
    r = cli("arena", path)
    assert r.returncode == 2
    assert r.stdout == "" and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0]
    if field:
        assert field in lines[0]


def test_sense_reports_a_malformed_arena_the_same_way(cli, tmp_path):
    path = write(tmp_path, "bad.toml", GOOD + "[[lamp]]\nx_m = 2.0\ny_m = 0.5\n")
    r = cli("sense", "--pose", "0.5,0.4,0", "--arena", path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "lamp[0].x_m" in r.stderr


def test_unknown_arena_name(cli):
    r = cli("arena", "no-such-arena")
    assert r.returncode == 2 and "paper" in r.stderr and "Traceback" not in r.stderr


def test_sense_accepts_an_arena_file(cli, tmp_path):
    # a box 2 cm in front of the robot's nose, in a room lit from the robot's left
    path = write(tmp_path, "boxed.toml", GOOD + "[[box]]\nx_m = 0.56\ny_m = 0.4\nwidth_m = 0.02\n"
                 "depth_m = 0.2\n[room]\nambient = 0.2\n")
    pose = "0.5,0.4,0"
    own = json.loads(cli("sense", "--pose", pose, "--arena", path, "--json", "--no-noise").stdout)
    paper = json.loads(cli("sense", "--pose", pose, "--json", "--no-noise").stdout)
    assert own["proximity"][2] > 0 and own["proximity"][3] > 0
    assert paper["proximity"] == [0] * 8
    assert len(set(own["light"])) == 1 and own["light"][0] < 500   # uniform ambient only


def test_an_arena_written_as_a_file_reads_back_the_same(tmp_path):
    """``arena_toml`` (what fit-room writes) is the inverse of the arena file's reader: every
    built-in arena and one with every kind of solid, lamp and room light, under comments."""
    full = replace(load_arena("desklamp"), boxes=(Box(0.6, 0.45, 0.2, 0.05, 30.0),),
                   cylinders=(Cylinder(0.3, 0.3, 0.04),),
                   lamps=(Lamp(0.1, 0.2, 0.5, False, 0.0), Lamp(0.9, 0.8)),
                   description='a "quoted" \\ one',
                   lights=load_arena("desklamp").lights + load_arena("window").lights)
    for arena in [load_arena(name) for name in builtin_arenas()] + [full]:
        text = arena_toml(arena, ["written by a test", "a second line"])
        assert text.startswith("# written by a test\n# a second line\n")
        assert load_arena(write(tmp_path, f"{arena.name}.toml", text)) == arena


def test_arena_file_round_trip(tmp_path):
    path = write(tmp_path, "full.toml", """
name = "full"
size_m = [1.2, 0.9]
wall_thickness_m = 0.03
[[box]]
x_m = 0.6
y_m = 0.45
width_m = 0.2
depth_m = 0.05
angle_deg = 30
[[cylinder]]
x_m = 0.3
y_m = 0.3
radius_m = 0.04
[[lamp]]
x_m = 1.0
y_m = 0.8
on = false
radius_m = 0
[room]
ambient = 0.1
[[room.light]]
kind = "window"
heading_deg = 90
intensity = 0.3
""")
    a = load_arena(path)
    assert a.name == "full" and (a.width_m, a.height_m, a.wall_thickness_m) == (1.2, 0.9, 0.03)
    assert a.boxes == (Box(0.6, 0.45, 0.2, 0.05, 30.0),)
    assert a.cylinders == (Cylinder(0.3, 0.3, 0.04),)
    assert a.lamps == (Lamp(1.0, 0.8, 1.0, False, 0.0),)
    assert a.ambient == 0.1 and a.lights[0].kind == "window" and a.lights[0].heading_deg == 90
    json.dumps(a.describe())
    # walls enclose the inner area exactly
    g = a.geometry()
    d = g.signed_distance(np.array([0.0, 1.2, 0.6, 0.6]), np.array([0.45, 0.45, 0.0, 0.9]))[0]
    assert np.allclose(d[:, :4].min(axis=1), 0.0)


# ---- geometry ----------------------------------------------------------------------------------

def random_geometry(rng, n_boxes=6, n_circles=4):
    boxes = [Box(*rng.uniform(-0.5, 0.5, 2), *rng.uniform(0.01, 0.3, 2), rng.uniform(-180, 180))
             for _ in range(n_boxes)]
    boxes.append(Box(0.1, -0.2, 0.2, 0.05, 0.0))   # axis-aligned: the slab test's parallel case
    circles = [(*rng.uniform(-0.5, 0.5, 2), rng.uniform(0.005, 0.2)) for _ in range(n_circles)]
    return Geometry(boxes, circles, [])


def box_corners(b: Box) -> np.ndarray:
    a = np.radians(b.angle_deg)
    u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c, hw, hd = np.array([b.x_m, b.y_m]), b.width_m / 2, b.depth_m / 2
    return np.array([c - hw * u - hd * v, c + hw * u - hd * v, c + hw * u + hd * v, c - hw * u + hd * v])


def point_segment_distance(pts, a, b):
    ab = b - a
    t = np.clip(((pts - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)


def brute_signed_distance(pts, geo: Geometry) -> np.ndarray:
    """Distance to the nearest edge of each polygon, negative inside (all edges' cross products
    agree), and centre distance minus radius for circles."""
    cols = []
    for b in geo.boxes:
        k = box_corners(b)
        edges = [(k[i], k[(i + 1) % 4]) for i in range(4)]
        dist = np.min([point_segment_distance(pts, a, c) for a, c in edges], axis=0)
        cross = np.stack([(c - a)[0] * (pts[:, 1] - a[1]) - (c - a)[1] * (pts[:, 0] - a[0])
                          for a, c in edges])
        inside = np.all(cross > 0, axis=0)
        cols.append(np.where(inside, -dist, dist))
    for x, y, r in geo.circ:
        cols.append(np.hypot(pts[:, 0] - x, pts[:, 1] - y) - r)
    return np.stack(cols, axis=1)


def test_signed_distance_matches_brute_force():
    rng = np.random.default_rng(7)
    geo = random_geometry(rng)
    pts = rng.uniform(-0.7, 0.7, (3000, 2))
    d, nx, ny = geo.signed_distance(pts[:, 0], pts[:, 1])
    assert d.shape == nx.shape == ny.shape == (3000, len(geo.boxes) + len(geo.circ))
    assert np.allclose(d, brute_signed_distance(pts, geo), atol=1e-12)
    assert (d < 0).any() and (d > 0).any()
    assert np.allclose(np.hypot(nx, ny), 1.0)
    # the closest boundary point is p - d n, and it lies on the boundary
    for j in range(d.shape[1]):
        q = pts - d[:, j:j + 1] * np.stack([nx[:, j], ny[:, j]], axis=1)
        on = brute_signed_distance(q, geo)[:, j]
        assert np.abs(on).max() < 1e-9


def test_signed_distance_keeps_the_point_shape():
    geo = random_geometry(np.random.default_rng(1))
    x = np.linspace(-0.5, 0.5, 12).reshape(3, 4)
    d, nx, _ = geo.signed_distance(x, x.T.reshape(3, 4))
    assert d.shape == nx.shape == (3, 4, len(geo.boxes) + len(geo.circ))


def test_segment_may_hit_is_conservative_and_not_trivial():
    rng = np.random.default_rng(3)
    geo = random_geometry(rng, n_boxes=3, n_circles=2)
    n = 2000
    a = rng.uniform(-0.8, 0.8, (n, 2))
    b = a + rng.normal(0, 0.3, (n, 2))
    b[:100] = a[:100]                                # degenerate segments (points)
    b[100:200, 1] = a[100:200, 1]                    # horizontal ...
    b[200:300, 0] = a[200:300, 0]                    # ... and vertical ones
    margin = 0.03
    may = geo.segment_may_hit(a[:, 0], a[:, 1], b[:, 0], b[:, 1], margin)
    assert may.shape == (n,) and may.dtype == bool
    t = np.linspace(0.0, 1.0, 300)
    samples = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]   # (n, 300, 2)
    d = geo.signed_distance(samples[..., 0], samples[..., 1])[0].min(axis=(1, 2))
    near = d < margin
    assert np.all(may[near]), "a segment passing within margin of a solid was culled"
    assert near.any() and (~near).any()
    # the test prunes: most segments far from every solid are ruled out
    far = d > 2 * margin + 0.05
    assert far.sum() > 100 and (~may[far]).mean() > 0.8


def test_segment_may_hit_skips_the_named_solids():
    geo = Geometry([Box(0.5, 0.5, 0.1, 0.1)], [(0.5, 0.2, 0.05)], [])
    ax, ay = np.array([0.0, 0.0]), np.array([0.5, 0.2])
    bx, by = np.array([1.0, 1.0]), np.array([0.5, 0.2])
    assert geo.segment_may_hit(ax, ay, bx, by, 0.0).tolist() == [True, True]
    # the first segment crosses only the box, the second (a point) lies inside only the circle
    own = np.array([[True, False], [False, True]])
    other = ~own
    assert geo.segment_may_hit(ax, ay, bx, by, 0.0, own).tolist() == [False, False]
    assert geo.segment_may_hit(ax, ay, bx, by, 0.0, other).tolist() == [True, True]


def test_bullet_bodies_match_the_2d_geometry():
    """Rays against the PyBullet bodies stop where the 2-D signed distance is zero, and a ray
    that misses never passes through a solid."""
    arena = Arena("solids", 1.0, 1.0, 0.02, boxes=(Box(0.4, 0.6, 0.2, 0.05, 35.0),),
                  cylinders=(Cylinder(0.7, 0.3, 0.04),), lamps=(Lamp(0.2, 0.2),))
    geo = arena.geometry()
    world = World(arena)   # builds the bodies and puts them in the rays' collision group
    client = world.client
    try:
        assert len(world.solid_ids) == len(geo.boxes) + len(geo.circ) == 7
        rng = np.random.default_rng(5)
        n, length, z = 3000, 0.3, 0.012
        frm = np.column_stack([rng.uniform(0, 1, (n, 2)), np.full(n, z)])
        free = geo.signed_distance(frm[:, 0], frm[:, 1])[0].min(axis=1) > 1e-3
        frm = frm[free]
        ang = rng.uniform(-np.pi, np.pi, len(frm))
        to = frm + length * np.column_stack([np.cos(ang), np.sin(ang), np.zeros(len(frm))])
        frac = cast_rays(client, frm, to)
        hit = frac < 1.0
        assert hit.any() and (~hit).any()
        hx, hy = (frm[hit, :2] + frac[hit, None] * (to[hit, :2] - frm[hit, :2])).T
        d = geo.signed_distance(hx, hy)[0]
        err, solid = np.abs(d.min(axis=1)), d.argmin(axis=1)
        walls = solid < len(arena.walls())
        assert walls.any() and (~walls).any()
        assert err[walls].max() < 1e-6
        # Bullet's convex ray cast stops up to about 0.9 mm short of a rotated box or a cylinder
        assert err[~walls].max() < 1.2e-3 and np.median(err[~walls]) < 2e-4
        t = np.linspace(0, 1, 200)
        miss = frm[~hit, None, :2] + t[None, :, None] * (to[~hit, None, :2] - frm[~hit, None, :2])
        assert geo.signed_distance(miss[..., 0], miss[..., 1])[0].min() > -1e-4
    finally:
        world.close()


def test_a_description_reads_back_as_its_arena():
    from khepera_s2r.sim.arena import arena_from_description, builtin_arenas

    for name in builtin_arenas():
        arena = load_arena(name)
        assert arena_from_description(arena.describe(), "x") == arena
    bad = load_arena("paper").describe()
    bad["lamps"][0]["x_m"] = 7.0
    with pytest.raises(InputError, match="lamp"):
        arena_from_description(bad, "checkpoint.json: arena")
