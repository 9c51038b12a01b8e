"""Reading a log back: ``read_log``, which knows nothing of the writer but the schemas it declares.

The reader walks the records in order and stops at the first torn or corrupt one, so it recovers
every complete chunk of a file that has no summary (a writer killed mid-run).
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from ..errors import InputError
from ..schema import Mismatch, compile_schema
from .schemas import (ARENA, ARENA_SCHEMA, EVENTS, FRAME, GENERATION, LEVEL_NAMES, METADATA_NAME,
                      SCHEMAS, STEP, TF, TOPICS, TRACK, renamed_score)

try:  # the reader treats a chunk that fails to decompress as torn
    from zstandard import ZstdError
except ImportError:  # pragma: no cover
    ZstdError = McapError

MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Log:
    path: str
    kind: str
    metadata: dict[str, str]
    steps: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)      # {t_ns, level, text, source}
    generations: list[dict] = field(default_factory=list)
    frames: list[dict] = field(default_factory=list)
    tracks: list[dict] = field(default_factory=list)
    scenes: list[tuple[int, dict]] = field(default_factory=list)  # (t_ns, arena description)
    message_counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    truncated: bool = False        # no footer: the writer died (or the file was cut)
    recovered_bytes: int = 0       # bytes up to the end of the last complete record
    total_bytes: int = 0
    problem: str = ""              # what stopped the reader, if it stopped early

    @property
    def scene(self) -> dict | None:
        """The arena as first written."""
        return self.scenes[0][1] if self.scenes else None


class _Recovery:
    """Reads the records of an MCAP file in order, stopping at the first torn or corrupt one
    (chunks are CRC-checked). ``good_bytes`` is where the last complete record ends."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        try:
            self.total_bytes = os.path.getsize(path)
            self._file = open(path, "rb")
        except OSError as e:
            raise InputError(path, e.strerror or str(e)) from None
        if self._file.read(len(MAGIC)) != MAGIC:
            self._file.close()
            raise InputError(path, "not an MCAP file")
        self.good_bytes, self.complete, self.problem = len(MAGIC), False, ""

    def records(self) -> Iterator[Any]:
        reader = StreamReader(self._file, skip_magic=True, emit_chunks=True,
                              record_size_limit=self.total_bytes)
        it = reader.records
        try:
            while True:
                try:
                    record = next(it)
                    inner = breakup_chunk(record, validate_crc=True) if isinstance(
                        record, Chunk) else (record,)
                except StopIteration:  # the footer and the closing magic were read
                    self.complete, self.good_bytes = True, self._file.tell()
                    return
                except (McapError, struct.error, ValueError, ZstdError) as e:
                    self.problem = (f"torn or corrupt record after byte {self.good_bytes} "
                                    f"({str(e) or type(e).__name__})")
                    return
                self.good_bytes = self._file.tell()
                yield from inner
        finally:
            self._file.close()


_ARENA_CHECK = compile_schema(ARENA_SCHEMA)
_CHECKS = {topic: compile_schema(SCHEMAS[name]) for topic, name in TOPICS.items()}


def _decode_event(t_ns: int, msg: dict) -> dict:
    return {"t_ns": t_ns, "level": LEVEL_NAMES.get(msg.get("level"), "UNKNOWN"),
            "text": msg.get("message", ""), "source": msg.get("name", "")}


def _scene(text: str, path, which: str) -> dict:
    """The arena description a scene carries (``Arena.describe()``), checked where it is drawn."""
    try:
        arena = json.loads(text)
        _ARENA_CHECK(arena)
    except Mismatch as e:
        raise InputError(path, e.problem, f"{which}, arena {e.path}") from None
    except ValueError:
        raise InputError(path, "its arena description is not valid JSON", which) from None
    return arena


def read_log(path: str | Path) -> Log:
    """Everything in a log, including every complete message of a log whose writer died.
    /tf messages are counted but not decoded (the steps carry the same poses). Every decoded
    message is checked against its topic's schema in ``SCHEMAS`` (the writer's): a message that
    is not is an ``InputError`` naming the topic, the message and the field."""
    rec = _Recovery(path)
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    meta: dict[str, str] = {}
    log = Log(str(path), "", meta)
    lists = {STEP: log.steps, GENERATION: log.generations, FRAME: log.frames, TRACK: log.tracks}
    start = end = None
    footer = False
    for r in rec.records():
        if isinstance(r, Message):
            topic = topics.get(r.channel_id, "")
            counts[topic] = counts.get(topic, 0) + 1
            start = r.log_time if start is None else min(start, r.log_time)
            end = r.log_time if end is None else max(end, r.log_time)
            if topic == TF or topic not in _CHECKS:
                continue
            which = f"{topic} message {counts[topic]}"
            try:
                msg = json.loads(r.data)
                if topic == GENERATION:
                    renamed_score(msg)
                _CHECKS[topic](msg)
            except Mismatch as e:
                raise InputError(path, e.problem, f"{which}, {e.path}" if e.path else which) from None
            except ValueError:
                raise InputError(path, "not valid JSON", which) from None
            if topic in lists:
                lists[topic].append(msg)
            elif topic == EVENTS:
                log.events.append(_decode_event(r.log_time, msg))
            elif topic == ARENA:
                for ent in msg["entities"]:
                    for kv in ent["metadata"]:
                        if kv["key"] == "arena":
                            log.scenes.append((r.log_time, _scene(kv["value"], path, which)))
        elif isinstance(r, Channel):
            topics[r.id] = r.topic
        elif isinstance(r, Metadata) and r.name == METADATA_NAME:
            meta.update(r.metadata)
        elif isinstance(r, Footer):
            footer = True
    if not meta:
        if not (footer and rec.complete):   # the writer died before its metadata reached disk
            n = sum(counts.values())
            raise InputError(path, f"a torn log: {rec.total_bytes} bytes, {rec.good_bytes} "
                             f"readable, {n} message{'s' * (n != 1)} and no metadata record "
                             "before the tear; nothing to review or repair")
        raise InputError(path, "an MCAP file, but not a khepera-s2r log (no metadata record)")
    log.kind = meta.get("kind", "")
    log.message_counts = counts
    log.start_ns, log.end_ns = start, end
    log.truncated = not (footer and rec.complete)
    log.recovered_bytes, log.total_bytes, log.problem = rec.good_bytes, rec.total_bytes, rec.problem
    return log
