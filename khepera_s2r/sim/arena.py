"""Arena files: walls, obstacles, target lamps and room lighting, as plain data, and the PyBullet
bodies of its solids for the ray casts (their 2-D geometry for the fast paths: ``geometry``).

Coordinates: metres, origin at the lower-left inner corner, x right, y up, headings in degrees
counter-clockwise from +x. The format is documented in the README ("Arena files").
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

from ..errors import InputError
from ..files import Fields, load_toml
from ..paths import ARENAS
from .geometry import Geometry

WALL_HEIGHT_M = 0.05


@dataclass(frozen=True)
class Box:
    x_m: float
    y_m: float
    width_m: float       # along the box's own x axis
    depth_m: float       # along its y axis
    angle_deg: float = 0.0


@dataclass(frozen=True)
class Cylinder:
    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class Lamp:
    x_m: float
    y_m: float
    intensity: float = 1.0   # 1 = the reference 50 W lamp of the sensor curve
    on: bool = True
    radius_m: float = 0.015  # the lamp's post is an obstacle; 0 for none


@dataclass(frozen=True)
class Light:
    """Room lighting that is not a target. ``point``: a bulb (a ceiling light, a desk lamp) at
    (x, y, z) with inverse-square fall-off; ``window``: distant light entering from heading_deg
    (the direction from the arena towards the window) at elevation_deg, with no fall-off."""

    kind: str
    intensity: float
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    heading_deg: float = 0.0
    elevation_deg: float = 0.0


@dataclass(frozen=True)
class Arena:
    name: str
    width_m: float
    height_m: float
    wall_thickness_m: float
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    lamps: tuple[Lamp, ...] = ()
    ambient: float = 0.0     # uniform diffuse irradiance, in lamp units
    lights: tuple[Light, ...] = ()
    description: str = ""
    source: str = field(default="", compare=False)

    def walls(self) -> tuple[Box, ...]:
        """The four surrounding walls, outside the inner area."""
        w, h, t = self.width_m, self.height_m, self.wall_thickness_m
        return (Box(w / 2, -t / 2, w + 2 * t, t), Box(w / 2, h + t / 2, w + 2 * t, t),
                Box(-t / 2, h / 2, t, h), Box(w + t / 2, h / 2, t, h))

    def with_lamps(self, on: bool) -> "Arena":
        return replace(self, lamps=tuple(replace(lp, on=on) for lp in self.lamps))

    def geometry(self) -> "Geometry":
        return Geometry.of(self)

    def describe(self) -> dict:
        """A plain-data description (for --json, logs and Foxglove scenes)."""
        def box(b):
            return {"x_m": b.x_m, "y_m": b.y_m, "width_m": b.width_m, "depth_m": b.depth_m,
                    "angle_deg": b.angle_deg}
        return {
            "name": self.name, "description": self.description,
            "size_m": [self.width_m, self.height_m],
            "walls": [box(b) for b in self.walls()], "boxes": [box(b) for b in self.boxes],
            "cylinders": [vars(c).copy() for c in self.cylinders],
            "lamps": [{"x": lp.x_m, "y": lp.y_m, "x_m": lp.x_m, "y_m": lp.y_m, "on": lp.on,
                       "intensity": lp.intensity, "radius_m": lp.radius_m} for lp in self.lamps],
            "ambient": self.ambient, "lights": [vars(li).copy() for li in self.lights],
        }


OBSTACLE_GROUP = 1   # collision filter group of arena solids; rays see only this group


def build_bodies(arena: Arena, client: int, collides_with: int = OBSTACLE_GROUP,
                 rows=None) -> list[int]:
    """Create the arena's solids (or those of ``Geometry`` rows ``rows``) as static PyBullet
    bodies in collision filter group 1."""
    from .bullet import pb   # only here: the arena's data and geometry need no simulator
    geo = Geometry.of(arena)
    keep = set(range(len(geo.boxes) + len(geo.circ)) if rows is None else rows)
    bodies = []
    for b in (b for k, b in enumerate(geo.boxes) if k in keep):
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[b.width_m / 2, b.depth_m / 2,
                                                                 WALL_HEIGHT_M / 2],
                                       physicsClientId=client)
        orn = pb.getQuaternionFromEuler([0, 0, math.radians(b.angle_deg)])
        bodies.append(pb.createMultiBody(0, shape, basePosition=[b.x_m, b.y_m, WALL_HEIGHT_M / 2],
                                        baseOrientation=orn, physicsClientId=client))
    for x, y, r in (c for k, c in enumerate(geo.circ, len(geo.boxes)) if k in keep):
        shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=float(r), height=WALL_HEIGHT_M,
                                       physicsClientId=client)
        bodies.append(pb.createMultiBody(0, shape, basePosition=[x, y, WALL_HEIGHT_M / 2],
                                        physicsClientId=client))
    for b in bodies:
        pb.setCollisionFilterGroupMask(b, -1, OBSTACLE_GROUP, collides_with, physicsClientId=client)
    return bodies


# ---- arena files ---------------------------------------------------------------------------

def builtin_arenas() -> list[str]:
    return sorted(path.stem for path in ARENAS.glob("*.toml"))


def load_arena(name_or_path: str | Path) -> Arena:
    """A built-in arena by name (``paper``, ...) or an arena TOML file."""
    s = str(name_or_path)
    path = ARENAS / f"{s}.toml" if s in builtin_arenas() else Path(s)
    if not path.is_file():
        raise InputError(s, f"no such arena file or built-in arena (built-in: {', '.join(builtin_arenas())})")
    return parse_arena(load_toml(path), path)


def arena_toml(arena: Arena, comments: Sequence[str] = ()) -> str:
    """The arena as an arena file (what ``parse_arena`` reads back as the same arena), under
    ``comments`` (a line each)."""
    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)   # a JSON string is a TOML basic string
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v))

    def table(name: str, fields: dict) -> list[str]:
        return ["", f"[[{name}]]"] + [f"{k} = {value(v)}" for k, v in fields.items()]

    out = [f"# {c}" for c in comments]
    out += [f"name = {value(arena.name)}", f"description = {value(arena.description)}",
            f"size_m = {value([arena.width_m, arena.height_m])}",
            f"wall_thickness_m = {value(arena.wall_thickness_m)}"]
    for b in arena.boxes:
        out += table("box", vars(b))
    for c in arena.cylinders:
        out += table("cylinder", vars(c))
    for lp in arena.lamps:
        out += table("lamp", vars(lp))
    out += ["", "[room]", f"ambient = {value(arena.ambient)}"]
    for li in arena.lights:
        keys = (("kind", "x_m", "y_m", "z_m", "intensity") if li.kind == "point"
                else ("kind", "heading_deg", "elevation_deg", "intensity"))
        out += table("room.light", {k: getattr(li, k) for k in keys})
    return "\n".join(out) + "\n"


def arena_from_description(d: dict, where: str) -> Arena:
    """The inverse of ``Arena.describe()`` (a checkpoint stores the arena so), through the
    checks of an arena file."""
    f = Fields(d, where)
    walls = f.tables("walls")
    data = {"name": f.string("name"), "description": f.string("description", ""),
            "size_m": d.get("size_m"), "box": d.get("boxes", []),
            "cylinder": d.get("cylinders", []),
            "lamp": [{k: lp.get(k) for k in ("x_m", "y_m", "intensity", "on", "radius_m")}
                     for lp in (t.data for t in f.tables("lamps"))],
            "room": {"ambient": d.get("ambient", 0.0),
                     "light": [{k: v for k, v in li.items() if k in (
                         ("kind", "x_m", "y_m", "z_m", "intensity") if li.get("kind") == "point"
                         else ("kind", "heading_deg", "elevation_deg", "intensity"))}
                         for li in (t.data for t in f.tables("lights"))]}}
    if walls:
        data["wall_thickness_m"] = walls[0].number("depth_m")
    arena = replace(parse_arena(data, where), source=str(where))
    if arena.describe() != d:
        raise InputError(where, "not the description of an arena (it does not read back the same)")
    return arena


def parse_arena(data: dict, where: str | Path) -> Arena:
    f = Fields(data, where)
    f.reject_unknown({"name", "description", "size_m", "wall_thickness_m", "box", "cylinder",
                      "lamp", "room"})
    w, h = f.numbers("size_m", 2)
    if not (0.1 <= w <= 20 and 0.1 <= h <= 20):
        raise f.error("size_m", "each side must be within 0.1..20 m")

    def inside(t: Fields, key: str, limit: float) -> float:
        return t.number(key, lo=-limit, hi=2 * limit)

    boxes = []
    for t in f.tables("box"):
        t.reject_unknown({"x_m", "y_m", "width_m", "depth_m", "angle_deg"})
        boxes.append(Box(inside(t, "x_m", w), inside(t, "y_m", h), t.number("width_m", lo=1e-3, hi=20),
                         t.number("depth_m", lo=1e-3, hi=20), t.number("angle_deg", 0.0, -360, 360)))
    cylinders = []
    for t in f.tables("cylinder"):
        t.reject_unknown({"x_m", "y_m", "radius_m"})
        cylinders.append(Cylinder(inside(t, "x_m", w), inside(t, "y_m", h),
                                  t.number("radius_m", lo=1e-3, hi=10)))
    lamps = []
    for t in f.tables("lamp"):
        t.reject_unknown({"x_m", "y_m", "intensity", "on", "radius_m"})
        lamps.append(Lamp(t.number("x_m", lo=0, hi=w), t.number("y_m", lo=0, hi=h),
                          t.number("intensity", 1.0, 0, 1000), t.boolean("on", True),
                          t.number("radius_m", 0.015, 0, 0.2)))
    room = f.table("room", {})
    room.reject_unknown({"ambient", "light"})
    lights = []
    for t in room.tables("light"):
        kind = t.string("kind", choices=("point", "window"))
        if kind == "point":
            t.reject_unknown({"kind", "x_m", "y_m", "z_m", "intensity"})
            lights.append(Light("point", t.number("intensity", lo=0, hi=1e6), x_m=t.number("x_m"),
                                y_m=t.number("y_m"), z_m=t.number("z_m", 0.0, lo=0, hi=100)))
        else:
            t.reject_unknown({"kind", "heading_deg", "elevation_deg", "intensity"})
            lights.append(Light("window", t.number("intensity", lo=0, hi=1e6),
                                heading_deg=t.number("heading_deg", lo=-360, hi=360),
                                elevation_deg=t.number("elevation_deg", 0.0, lo=0, hi=89)))
    return Arena(
        name=f.string("name", Path(str(where)).stem), description=f.string("description", ""),
        width_m=w, height_m=h, wall_thickness_m=f.number("wall_thickness_m", 0.02, 0.001, 1),
        boxes=tuple(boxes), cylinders=tuple(cylinders), lamps=tuple(lamps),
        ambient=room.number("ambient", 0.0, 0, 1e6), lights=tuple(lights), source=str(where))
