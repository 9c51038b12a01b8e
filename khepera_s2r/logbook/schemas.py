"""The logs' vocabulary: the kinds of run, the topics and frames, the event levels, and the JSON
Schema of every message (the project's own and the subset of Foxglove's it writes). The writer
declares these schemas in every file and the reader checks every message against them."""

from __future__ import annotations

LOG_KINDS = ("simulate", "evolve", "deploy", "record", "track")
STEP_ACTIONS = ("TL", "TR", "MF", "RM", "ST")
# What a recording's frames may be labelled: the room's light with the lamps off, or a lit lamp in
# one sector (in the order of the target detectors ITL ITR ITF ITB; calibration relies on it).
FRAME_LABELS = ("ambient", "target-left", "target-right", "target-front", "target-back")
METADATA_NAME = "khepera-s2r"

STEP, TF, ARENA, EVENTS, GENERATION, FRAME = (
    "/khepera/step", "/tf", "/arena", "/events", "/khepera/generation", "/khepera/frame")
TRACK, TRACKED_FRAME = "/khepera/track", "khepera_tracked"

ARENA_FRAME, ROBOT_FRAME = "arena", "khepera"
LEVELS = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
LEVEL_NAMES = {v: k for k, v in LEVELS.items()} | {0: "UNKNOWN"}


def _obj(title: str | None = None, **props: dict) -> dict:
    out = {"type": "object", "properties": props, "required": list(props)}
    return {"title": title, **out} if title else out


def _arr(items: dict, n: int | None = None) -> dict:
    out = {"type": "array", "items": items}
    return out | {"minItems": n, "maxItems": n} if n else out


def _null(schema: dict) -> dict:
    return {"anyOf": [schema, {"type": "null"}]}


_INT, _NUM, _STR, _BOOL = ({"type": t} for t in ("integer", "number", "string", "boolean"))
_TIME = _obj("time", sec=_INT, nsec=_INT)
_XYZ = {k: _NUM for k in "xyz"}
_VEC3 = _obj("foxglove.Vector3", **_XYZ)
_QUAT = _obj("foxglove.Quaternion", **_XYZ, w=_NUM)
_POSE = _obj("foxglove.Pose", position=_VEC3, orientation=_QUAT)
_COLOR = _obj("foxglove.Color", r=_NUM, g=_NUM, b=_NUM, a=_NUM)
_PRIMITIVES = {
    "arrows": _obj("foxglove.ArrowPrimitive", pose=_POSE, shaft_length=_NUM, shaft_diameter=_NUM,
                   head_length=_NUM, head_diameter=_NUM, color=_COLOR),
    "cubes": _obj("foxglove.CubePrimitive", pose=_POSE, size=_VEC3, color=_COLOR),
    "spheres": _obj("foxglove.SpherePrimitive", pose=_POSE, size=_VEC3, color=_COLOR),
    "cylinders": _obj("foxglove.CylinderPrimitive", pose=_POSE, size=_VEC3, bottom_scale=_NUM,
                      top_scale=_NUM, color=_COLOR),
    # Never written (``messages`` leaves them empty lists), so only named here.
    "lines": {"title": "foxglove.LinePrimitive", "type": "object"},
    "triangles": {"title": "foxglove.TriangleListPrimitive", "type": "object"},
    "texts": {"title": "foxglove.TextPrimitive", "type": "object"},
    "models": {"title": "foxglove.ModelPrimitive", "type": "object"},
}
_ENTITY = _obj("foxglove.SceneEntity", timestamp=_TIME, frame_id=_STR, id=_STR, lifetime=_TIME,
               frame_locked=_BOOL,
               metadata=_arr(_obj("foxglove.KeyValuePair", key=_STR, value=_STR)),
               **{k: _arr(v) for k, v in _PRIMITIVES.items()})
_DELETION = _obj("foxglove.SceneEntityDeletion", timestamp=_TIME, type=_INT, id=_STR)
_POSE2D = _null(_obj(x_m=_NUM, y_m=_NUM, heading_deg=_NUM))
# the speed read-back and line use came later: a log without them still reads
_LINK = _null(_obj(round_trips=_INT, retries=_INT, errors=_INT, latency_ms_p50=_NUM,
                   latency_ms_p95=_NUM, latency_ms_max=_NUM, speed_checks=_INT, repairs=_INT,
                   line_use=_NUM) | {"required": ["round_trips", "retries", "errors",
                                                  "latency_ms_p50", "latency_ms_p95",
                                                  "latency_ms_max"]})
_EIGHT_INTS, _EIGHT_NUMS = _arr(_INT, 8), _arr(_NUM, 8)

# Before 2026-12-22 a generation's score (lamp hits, or cells for avoid) was called hits
# whatever the task; checkpoints and logs written so are read with the new names.
OLD_SCORE_NAMES = {"mean_hits": "mean_score", "best_hits": "best_score"}


def renamed_score(row) -> None:
    """A generation's record as written before the rename, given the score's names (in place)."""
    if isinstance(row, dict):
        for old, new in OLD_SCORE_NAMES.items():
            if old in row and new not in row:
                row[new] = row.pop(old)


SCHEMAS: dict[str, dict] = {
    "khepera_s2r.Step": _obj(
        "khepera_s2r.Step", t_ns=_INT, step=_INT, proximity=_EIGHT_INTS, light=_EIGHT_INTS,
        detector_output=_EIGHT_NUMS, detector_decision=_arr(_BOOL, 8),
        action={"type": "string", "enum": list(STEP_ACTIONS)},
        command=_obj(left=_INT, right=_INT), odometry=_POSE2D, true_pose=_POSE2D, link=_LINK,
        collision=_BOOL, hit=_INT, distance_to_lamp_m=_null(_NUM)),
    "khepera_s2r.Generation": _obj(
        "khepera_s2r.Generation", generation=_INT, best_fitness=_NUM, mean_fitness=_NUM,
        median_fitness=_NUM, mean_score=_NUM, best_score=_NUM, mean_collisions=_NUM, seconds=_NUM),
    # label: one of FRAME_LABELS; odometry (from the pose ``record --pose`` names, null where the
    # encoders did not answer) came later, so older recordings lack it
    "khepera_s2r.Frame": _obj("khepera_s2r.Frame", t_ns=_INT, proximity=_EIGHT_INTS,
                              light=_EIGHT_INTS, label=_STR, odometry=_POSE2D)
    | {"required": ["t_ns", "proximity", "light", "label"]},
    "khepera_s2r.Track": _obj("khepera_s2r.Track", t_ns=_INT, frame=_INT, tracked=_BOOL,
                              pose=_POSE2D, quality=_NUM, anchors=_INT,
                              reprojection_px=_null(_NUM), camera_moved=_BOOL),
    "foxglove.FrameTransform": _obj(
        "foxglove.FrameTransform", timestamp=_TIME, parent_frame_id=_STR, child_frame_id=_STR,
        translation=_VEC3, rotation=_QUAT),
    "foxglove.SceneUpdate": _obj("foxglove.SceneUpdate", deletions=_arr(_DELETION),
                                 entities=_arr(_ENTITY)),
    "foxglove.Log": _obj("foxglove.Log", timestamp=_TIME,
                         level={"type": "integer", "enum": sorted(LEVEL_NAMES)},
                         message=_STR, name=_STR, file=_STR, line=_INT),
}
# What a scene's "arena" metadata carries (``Arena.describe()``, any part may be left out): the
# parts review draws.
_BOX = _obj(x_m=_NUM, y_m=_NUM, width_m=_NUM, depth_m=_NUM) | {
    "properties": {k: _NUM for k in ("x_m", "y_m", "width_m", "depth_m", "angle_deg")}}
_LAMP = _obj(x_m=_NUM, y_m=_NUM) | {"properties": {"x_m": _NUM, "y_m": _NUM, "on": _BOOL,
                                                   "radius_m": _NUM}}
ARENA_SCHEMA = _obj("khepera_s2r.Arena", name=_STR, size_m=_arr(_NUM, 2), walls=_arr(_BOX),
                    boxes=_arr(_BOX), cylinders=_arr(_obj(x_m=_NUM, y_m=_NUM, radius_m=_NUM)),
                    lamps=_arr(_LAMP)) | {"required": []}
TOPICS = {STEP: "khepera_s2r.Step", TF: "foxglove.FrameTransform", ARENA: "foxglove.SceneUpdate",
          EVENTS: "foxglove.Log", GENERATION: "khepera_s2r.Generation", FRAME: "khepera_s2r.Frame",
          TRACK: "khepera_s2r.Track"}


def required_fields(schema_name: str) -> list[str]:
    """The top-level fields a message of this schema must carry."""
    return list(SCHEMAS[schema_name]["required"])
