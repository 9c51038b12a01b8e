"""The messages a log holds, built from the project's records: a step from the runner's
``Step``, Foxglove's scene from an arena description, its transforms from a pose; encoded as
compact JSON."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from ..robot import profile
from .schemas import _PRIMITIVES, ARENA_FRAME, ROBOT_FRAME

# Visual-only heights for the 3-D scene (the arena description is 2-D).
WALL_HEIGHT_M, LAMP_HEIGHT_M, LAMP_BULB_M = 0.05, 0.06, 0.025


def _plain(value: Any) -> Any:
    """json.dumps fallback for the numpy values callers hand over."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot log a {type(value).__name__}")


def _encode(msg: dict) -> bytes:
    return json.dumps(msg, separators=(",", ":"), default=_plain).encode()


def _stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _pose3(x: float, y: float, z: float = 0.0, yaw_rad: float = 0.0) -> dict:
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw_rad / 2),
                            "w": math.cos(yaw_rad / 2)}}


def _rgba(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(t_ns: int, frame_id: str, eid: str, frame_locked: bool = False,
            meta: dict[str, str] | None = None, **primitives: list) -> dict:
    ent = {"timestamp": _stamp(t_ns), "frame_id": frame_id, "id": eid,
           "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked,
           "metadata": [{"key": k, "value": v} for k, v in (meta or {}).items()]}
    return ent | {k: primitives.get(k, []) for k in _PRIMITIVES}


def _cube(item: dict, color: dict) -> dict:
    h = item.get("height_m", WALL_HEIGHT_M)
    return {"pose": _pose3(item["x_m"], item["y_m"], h / 2,
                           math.radians(item.get("angle_deg", 0.0))),
            "size": {"x": item["width_m"], "y": item["depth_m"], "z": h}, "color": color}


def box_corners(b: dict) -> np.ndarray:
    """(4, 2) corners of a wall or box of an arena description, for drawing it in 2-D."""
    a = math.radians(b.get("angle_deg", 0.0))
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    half = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [b["width_m"] / 2, b["depth_m"] / 2]
    return half @ rot.T + [b["x_m"], b["y_m"]]


def _cylinder(x: float, y: float, radius: float, height: float, color: dict) -> dict:
    return {"pose": _pose3(x, y, height / 2), "size": {"x": 2 * radius, "y": 2 * radius,
                                                       "z": height},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": color}


def _sphere(x: float, y: float, z: float, diameter: float, color: dict) -> dict:
    return {"pose": _pose3(x, y, z), "size": {"x": diameter, "y": diameter, "z": diameter},
            "color": color}


def scene_update(t_ns: int, arena: dict) -> dict:
    """A foxglove.SceneUpdate for an arena description (``Arena.describe()``; missing keys are
    empty). The description itself rides along verbatim in the arena entity's metadata, so a
    reader gets back exactly what was written."""
    wall_c, box_c, cyl_c = _rgba(0.55, 0.4, 0.25), _rgba(0.45, 0.45, 0.5), _rgba(0.3, 0.3, 0.35)
    post_c = _rgba(0.6, 0.6, 0.6)
    lamps, posts = [], []
    for lp in arena.get("lamps", []):
        on = bool(lp.get("on", True))
        lamps.append(_sphere(lp["x_m"], lp["y_m"], LAMP_HEIGHT_M, LAMP_BULB_M,
                             _rgba(1.0, 0.85, 0.1) if on else _rgba(0.25, 0.25, 0.2)))
        posts.append(_cylinder(lp["x_m"], lp["y_m"], lp.get("radius_m", 0.005) or 0.005,
                               LAMP_HEIGHT_M, post_c))
    lights = [_sphere(li["x_m"], li["y_m"], li.get("z_m", 1.0), 0.05, _rgba(1.0, 1.0, 0.8, 0.6))
              for li in arena.get("lights", []) if "x_m" in li and li.get("kind") != "window"]
    p = profile()
    robot = _entity(t_ns, ROBOT_FRAME, "robot", frame_locked=True,
                    cylinders=[_cylinder(0.0, 0.0, p.radius_m, p.height_m, _rgba(0.2, 0.6, 0.2))],
                    arrows=[{"pose": _pose3(0.0, 0.0, p.height_m), "shaft_length": p.radius_m,
                             "shaft_diameter": 0.004, "head_length": 0.01,
                             "head_diameter": 0.01, "color": _rgba(0.9, 0.1, 0.1)}])
    described = _entity(
        t_ns, ARENA_FRAME, "arena", meta={"arena": json.dumps(arena, default=_plain)},
        cubes=[_cube(w, wall_c) for w in arena.get("walls", [])]
        + [_cube(b, box_c) for b in arena.get("boxes", [])],
        cylinders=[_cylinder(c["x_m"], c["y_m"], c["radius_m"], c.get("height_m", WALL_HEIGHT_M),
                             cyl_c) for c in arena.get("cylinders", [])] + posts,
        spheres=lamps + lights)
    return {"deletions": [], "entities": [described, robot]}


def frame_transform(t_ns: int, pose: dict, child: str = ROBOT_FRAME) -> dict:
    return {"timestamp": _stamp(t_ns), "parent_frame_id": ARENA_FRAME,
            "child_frame_id": child,
            "translation": {"x": pose["x_m"], "y": pose["y_m"], "z": 0.0},
            "rotation": _pose3(0, 0, 0, math.radians(pose["heading_deg"]))["orientation"]}


def pose2d(pose) -> dict | None:
    """(x_m, y_m, heading_deg) as a log's pose, or None."""
    if pose is None:
        return None
    x, y, h = pose
    return {"x_m": float(x), "y_m": float(y), "heading_deg": float(h)}


def step_message(rec, odometry=None, true_pose=None, link: dict | None = None,
                 collision: bool = False, hit: int = -1, distance_m: float | None = None) -> dict:
    """The khepera_s2r.Step message of one control step (``rec``: a ``control.runner.Step``)."""
    return {"step": rec.step, "proximity": rec.proximity.tolist(), "light": rec.light.tolist(),
            "detector_output": [round(float(v), 6) for v in rec.outputs],
            "detector_decision": [bool(v) for v in rec.decisions], "action": rec.action,
            "command": {"left": int(rec.left), "right": int(rec.right)},
            "odometry": pose2d(odometry), "true_pose": pose2d(true_pose), "link": link,
            "collision": bool(collision), "hit": int(hit), "distance_to_lamp_m": distance_m}
