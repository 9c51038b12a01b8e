"""Writing a run's log: ``LogWriter``, which knows nothing of the reader.

Crash tolerance: messages go into small zstd chunks that are closed and flushed whenever the log
time has advanced by ``flush_interval_s`` (0.5 s; for a deploy log time is wall time), so a killed
process loses at most the last half second.
"""

from __future__ import annotations

import json
import platform
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from .. import __version__
from ..errors import InputError
from .messages import _encode, _plain, _stamp, frame_transform, pose2d, scene_update
from .schemas import (ARENA, EVENTS, FRAME, GENERATION, LEVELS, LOG_KINDS, METADATA_NAME, SCHEMAS,
                      STEP, STEP_ACTIONS, TF, TOPICS, TRACK, TRACKED_FRAME, required_fields)

_STEP_FIELDS = [f for f in required_fields("khepera_s2r.Step") if f != "t_ns"]
_GEN_FIELDS = required_fields("khepera_s2r.Generation")
_FRAME_FIELDS = [f for f in required_fields("khepera_s2r.Frame") if f != "t_ns"]
_TRACK_FIELDS = [f for f in required_fields("khepera_s2r.Track") if f != "t_ns"]


def _missing(record: dict, fields: list[str], what: str) -> None:
    gone = [f for f in fields if f not in record]
    if gone:
        raise ValueError(f"{what} lacks {', '.join(gone)}")


def _versions() -> dict[str, str]:
    out = {"khepera_s2r_version": __version__, "python_version": platform.python_version()}
    for dist in ("mcap", "numpy", "pybullet", "pyserial"):
        try:
            out[f"{dist}_version"] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            pass
    return out




def register_channels(writer) -> dict[str, int]:
    """The log's schemas and channels on an MCAP writer (or anything with its calls); the
    channel ids by topic."""
    ids = {}
    for topic, schema_name in TOPICS.items():
        sid = writer.register_schema(schema_name, "jsonschema",
                                     json.dumps(SCHEMAS[schema_name]).encode())
        ids[topic] = writer.register_channel(topic, "json", sid)
    return ids


class LogWriter:
    """Write one run's log. Timestamps (``t_ns``, integer nanoseconds since a run-defined epoch)
    are always passed in. Refuses to replace an existing file unless ``overwrite``. ``tee``: a
    second destination with the MCAP writer's calls (``live.Live``, a viewer's server) that gets
    every message as it is logged; with ``path`` None it is the only one (no file)."""

    def __init__(self, path: str | Path | None, kind: str, metadata: dict[str, Any] | None = None,
                 *, overwrite: bool = False, flush_interval_s: float = 0.5, tee=None):
        if kind not in LOG_KINDS:
            raise ValueError(f"log kind {kind!r} is not one of {', '.join(LOG_KINDS)}")
        meta = {"kind": kind} | _versions()
        for key, value in (metadata or {}).items():
            if key == "kind":
                raise ValueError("metadata may not set 'kind'; pass it as the kind argument")
            meta[str(key)] = value if isinstance(value, str) else json.dumps(value, default=_plain)
        self.path, self.kind = (None if path is None else Path(path)), kind
        self._sinks: list[tuple[Any, dict[str, int]]] = []   # (writer, its channel id by topic)
        self._file = self._writer = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self._file = open(self.path, "wb" if overwrite else "xb")
            except FileExistsError:
                raise InputError(self.path, "already exists; refusing to overwrite it") from None
            except OSError as e:
                raise InputError(self.path, e.strerror or str(e)) from None
            self._writer = Writer(self._file, chunk_size=256 * 1024,
                                  compression=CompressionType.ZSTD)
            self._writer.start(library=f"khepera-s2r/{__version__}")
            self._writer.add_metadata(METADATA_NAME, meta)
            self.tee(self._writer)
        if tee is not None:
            self.tee(tee)
        self._interval_ns = int(flush_interval_s * 1e9)
        self._last_flush_ns: int | None = None
        self._sequence = 0
        self._closed = False
        self.flush()

    def tee(self, writer) -> None:
        """From now on, write every message to ``writer`` too (the log's schemas and channels
        first)."""
        self._sinks.append((writer, register_channels(writer)))

    # -- plumbing
    def _add(self, topic: str, t_ns: int, msg: dict) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: log is closed")
        if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)) or t_ns < 0:
            raise ValueError(f"t_ns must be a non-negative integer, got {t_ns!r}")
        t_ns = int(t_ns)
        self._sequence += 1
        data = _encode(msg)
        for writer, ids in self._sinks:
            writer.add_message(ids[topic], t_ns, data, t_ns, self._sequence)
        if self._last_flush_ns is None:
            self._last_flush_ns = t_ns
        elif abs(t_ns - self._last_flush_ns) >= self._interval_ns:
            self.flush()
            self._last_flush_ns = t_ns

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS."""
        if self._writer is not None:
            self._writer.flush()

    # -- channels
    def write_scene(self, t_ns: int, arena: dict) -> None:
        """The arena (and the robot's body, which follows /tf). Call again when lamps change."""
        self._add(ARENA, t_ns, scene_update(int(t_ns), arena))
        self.flush()

    def write_step(self, t_ns: int, step: dict) -> None:
        """One control step (fields of khepera_s2r.Step) and the robot's /tf pose."""
        _missing(step, _STEP_FIELDS, "step")
        if step.get("t_ns", t_ns) != t_ns:
            raise ValueError(f"step t_ns {step['t_ns']} differs from the t_ns passed ({t_ns})")
        if step["action"] not in STEP_ACTIONS:
            raise ValueError(f"action {step['action']!r} is not one of {', '.join(STEP_ACTIONS)}")
        self._add(STEP, t_ns, {"t_ns": int(t_ns), **step})
        pose = step["true_pose"] or step["odometry"]
        if pose:
            self._add(TF, t_ns, frame_transform(int(t_ns), pose))

    def write_pose(self, t_ns: int, pose: tuple[float, float, float]) -> None:
        """/tf alone: a pose (x_m, y_m, heading_deg) without a step (the fake robot's truth)."""
        self._add(TF, t_ns, frame_transform(int(t_ns), pose2d(pose)))

    def write_event(self, t_ns: int, level: str, text: str, source: str = "khepera-s2r") -> None:
        """A line for Foxglove's log panel; ERROR and FATAL reach the disk at once."""
        name = level.upper()
        if name not in LEVELS:
            raise ValueError(f"event level {level!r} is not one of {', '.join(LEVELS)}")
        self._add(EVENTS, t_ns, {"timestamp": _stamp(int(t_ns)), "level": LEVELS[name],
                                 "message": str(text), "name": source, "file": "", "line": 0})
        if LEVELS[name] >= LEVELS["ERROR"]:
            self.flush()

    def write_generation(self, t_ns: int, gen: dict) -> None:
        _missing(gen, _GEN_FIELDS, "generation")
        self._add(GENERATION, t_ns, dict(gen))
        self.flush()  # generations are seconds apart; each one is worth keeping

    def write_frame(self, t_ns: int, frame: dict) -> None:
        _missing(frame, _FRAME_FIELDS, "frame")
        self._add(FRAME, t_ns, {"t_ns": int(t_ns), **frame})

    def write_track(self, t_ns: int, rec: dict) -> None:
        """One video frame's track, and /tf arena -> khepera_tracked when the robot was seen."""
        _missing(rec, _TRACK_FIELDS, "track")
        self._add(TRACK, t_ns, {"t_ns": int(t_ns), **rec})
        if rec["pose"]:
            self._add(TF, t_ns, frame_transform(int(t_ns), rec["pose"], TRACKED_FRAME))

    # -- lifetime
    def close(self) -> None:
        """Write the summary and index, and close the file."""
        if self._closed:
            return
        self._closed = True
        if self._writer is None:
            return
        try:
            self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

