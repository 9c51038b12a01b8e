"""Run logs: round trip, Foxglove schema conformance, crash recovery (files cut at arbitrary
offsets, a writer killed with SIGKILL), repair, bad input."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from khepera_s2r.errors import InputError
from khepera_s2r.logbook.reader import read_log
from khepera_s2r.logbook.repair import repair
from khepera_s2r.logbook.schemas import (ARENA, EVENTS, SCHEMAS, STEP, STEP_ACTIONS, TF,
                                         required_fields)
from khepera_s2r.logbook.writer import LogWriter

from synthetic_log import ARENA_DESC, plain, synthetic_steps, write_run

# The `required` lists of the official schemas (github.com/foxglove/foxglove-sdk,
# schemas/jsonschema/{FrameTransform,SceneUpdate,Log}.json).
FOXGLOVE_REQUIRED = {
    "foxglove.FrameTransform": ["timestamp", "parent_frame_id", "child_frame_id", "translation",
                                "rotation"],
    "foxglove.SceneUpdate": ["deletions", "entities"],
    "foxglove.Log": ["timestamp", "level", "message", "name", "file", "line"],
}
ENTITY_REQUIRED = ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
                   "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]
PRIMITIVE_REQUIRED = {
    "arrows": ["pose", "shaft_length", "shaft_diameter", "head_length", "head_diameter", "color"],
    "cubes": ["pose", "size", "color"], "spheres": ["pose", "size", "color"],
    "cylinders": ["pose", "size", "bottom_scale", "top_scale", "color"],
}


def test_round_trip_and_standard_reader(tmp_path):
    path = tmp_path / "run.mcap"
    steps = write_run(path)
    with LogWriter(tmp_path / "evo.mcap", "evolve", {"seed": 1}) as w:
        for g in range(3):
            w.write_generation(g * 10**9, {"generation": g, "best_fitness": 1.0 + g,
                                           "mean_fitness": 0.5, "median_fitness": 0.4,
                                           "mean_score": 0.2, "best_score": 1, "mean_collisions": 3.0,
                                           "seconds": 2.5})
    with LogWriter(tmp_path / "rec.mcap", "record", {"port": "/dev/ttyUSB0", "baud": 9600}) as w:
        w.write_frame(5, {"proximity": list(range(8)), "light": [500] * 8, "label": "dark"})

    log = read_log(path)
    assert log.kind == "simulate" and not log.truncated
    assert log.metadata["program"] == "(IFLTE S0 S1 TL MF)" and log.metadata["seed"] == "7"
    assert log.metadata["khepera_s2r_version"] and log.metadata["mcap_version"]
    assert [{k: v for k, v in s.items() if k != "t_ns"} for s in log.steps] == plain(steps)
    assert log.steps[10]["t_ns"] == 10**9
    assert log.message_counts[STEP] == len(steps) == log.message_counts[TF]
    assert log.scene == ARENA_DESC and len(log.scenes) == 2
    assert not log.scenes[1][1]["lamps"][0]["on"]
    texts = [e["text"] for e in log.events]
    assert texts.index("hit lamp 0") < texts.index("collision")
    assert sum(t.startswith("control period overrun by") for t in texts) == 3
    assert log.recovered_bytes == log.total_bytes == path.stat().st_size
    assert read_log(tmp_path / "evo.mcap").generations[2]["best_fitness"] == 3.0
    rec = read_log(tmp_path / "rec.mcap")
    assert rec.kind == "record" and rec.frames == [{"t_ns": 5, "proximity": list(range(8)),
                                                     "light": [500] * 8, "label": "dark"}]

    with open(path, "rb") as f:  # indexed: mcap's seeking reader finds everything by the summary
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        counts = summary.statistics.channel_message_counts
        topic_of = {c.id: c.topic for c in summary.channels.values()}
        assert {topic_of[c]: n for c, n in counts.items()} == log.message_counts
        assert sum(1 for _ in reader.iter_messages(topics=[STEP])) == len(steps)


def test_foxglove_schemas_and_messages(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, n=60)
    for name, fields in FOXGLOVE_REQUIRED.items():
        assert set(fields) <= set(required_fields(name)) <= set(SCHEMAS[name]["properties"])
    entity = SCHEMAS["foxglove.SceneUpdate"]["properties"]["entities"]["items"]
    assert entity["title"] == "foxglove.SceneEntity"
    assert set(ENTITY_REQUIRED) <= set(entity["required"])
    with open(path, "rb") as f:
        reader = make_reader(f)
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
        schemas = reader.get_summary().schemas
        assert {t: schemas[c.schema_id].name for t, c in channels.items()
                if t in (TF, ARENA, EVENTS)} == {TF: "foxglove.FrameTransform",
                                                  ARENA: "foxglove.SceneUpdate",
                                                  EVENTS: "foxglove.Log"}
        assert all(schemas[c.schema_id].encoding == "jsonschema" and c.message_encoding == "json"
                   for c in channels.values())
        seen = set()
        for schema, channel, message in reader.iter_messages():
            msg = json.loads(message.data)
            if schema.name in FOXGLOVE_REQUIRED:
                seen.add(schema.name)
                assert set(FOXGLOVE_REQUIRED[schema.name]) <= set(msg)
                assert set(msg["timestamp"] if "timestamp" in msg else {}) <= {"sec", "nsec"}
            if schema.name == "foxglove.FrameTransform":
                q = msg["rotation"]
                assert math.isclose(sum(q[k] ** 2 for k in "xyzw"), 1.0)
                assert (msg["parent_frame_id"], msg["child_frame_id"]) == ("arena", "khepera")
            if schema.name == "foxglove.SceneUpdate":
                for ent in msg["entities"]:
                    assert set(ENTITY_REQUIRED) <= set(ent) and ent["lifetime"] == {"sec": 0,
                                                                                     "nsec": 0}
                    for kind, fields in PRIMITIVE_REQUIRED.items():
                        for prim in ent[kind]:
                            assert set(fields) <= set(prim)
                frames = {e["id"]: e["frame_id"] for e in msg["entities"]}
                assert frames == {"arena": "arena", "robot": "khepera"}
                arena = next(e for e in msg["entities"] if e["id"] == "arena")
                assert len(arena["cubes"]) == 5 and len(arena["spheres"]) == 3
            if schema.name == "foxglove.Log":
                assert msg["level"] in (2, 3)
        assert seen == set(FOXGLOVE_REQUIRED)


def test_refuses_to_overwrite(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(InputError, match="already exists"):
        LogWriter(path, "simulate", {})
    assert path.read_bytes() == b"precious"
    with LogWriter(path, "simulate", {}, overwrite=True) as w:
        w.write_event(0, "info", "fresh")
    assert read_log(path).events[0]["text"] == "fresh"


def test_bad_records_are_refused(tmp_path):
    with pytest.raises(ValueError, match="kind"):
        LogWriter(tmp_path / "a.mcap", "dance", {})
    step = synthetic_steps(1)[0]
    with LogWriter(tmp_path / "b.mcap", "simulate", {}) as w:
        with pytest.raises(ValueError, match="lacks hit"):
            w.write_step(0, {k: v for k, v in step.items() if k != "hit"})
        with pytest.raises(ValueError, match="action"):
            w.write_step(0, step | {"action": "JUMP"})
        with pytest.raises(ValueError, match="level"):
            w.write_event(0, "loud", "x")
        with pytest.raises(ValueError, match="t_ns"):
            w.write_step(-1, step)


def test_cut_at_any_offset_recovers_a_prefix(tmp_path):
    path = tmp_path / "run.mcap"
    steps = write_run(path, n=200)
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    prev = 0
    rng = np.random.default_rng(3)
    meta_end = data.index(b"khepera_s2r_version") + 200
    for cut in sorted(set(rng.integers(meta_end, len(data), 60)) | {len(data) - 1,
                                                                     len(data) - 8}):
        cut_path.write_bytes(data[:cut])
        log = read_log(cut_path)
        ids = [s["step"] for s in log.steps]
        assert ids == list(range(len(ids))) and len(ids) >= prev
        assert log.truncated and log.recovered_bytes <= cut == log.total_bytes
        prev = len(ids)
    assert prev == len(steps)  # cut inside the summary: every message survives

    half = tmp_path / "half.mcap"
    half.write_bytes(data[: len(data) // 2])
    cut_log = read_log(half)
    assert cut_log.truncated and 0 < len(cut_log.steps) < len(steps)
    fixed = repair(half, tmp_path / "fixed.mcap")
    assert not fixed.truncated and fixed.steps == cut_log.steps
    assert fixed.metadata == cut_log.metadata
    with open(tmp_path / "fixed.mcap", "rb") as f:
        assert make_reader(f).get_summary().chunk_indexes
    with pytest.raises(InputError, match="already exists"):
        repair(half, tmp_path / "fixed.mcap")


def test_corrupt_chunk_stops_the_reader_there(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, n=200)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    victim = chunks[len(chunks) // 2]
    data[victim.chunk_start_offset + victim.chunk_length - 5] ^= 0xFF
    path.write_bytes(bytes(data))
    log = read_log(path)
    assert log.truncated and log.recovered_bytes == victim.chunk_start_offset
    assert 0 < len(log.steps) < 200 and log.problem


CHILD = """
import sys, time
sys.path.insert(0, {tests!r})
from synthetic_log import synthetic_steps
from khepera_s2r.logbook.writer import LogWriter
steps = synthetic_steps(1000)
w = LogWriter({path!r}, "deploy", {{"port": "loop://"}})
t0 = time.monotonic_ns()
for s in steps:
    t = time.monotonic_ns() - t0
    w.write_step(t, s)
    print(s["step"], t, flush=True)
    time.sleep(0.01)
"""


def test_sigkilled_writer_loses_at_most_a_second(tmp_path):
    path = tmp_path / "killed.mcap"
    code = CHILD.format(tests=str(Path(__file__).parents[1]), path=str(path))
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        for line in child.stdout:
            if int(line.split()[0]) >= 120:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        rest = child.communicate(timeout=10)[0]
    written = [tuple(map(int, ln.split())) for ln in (line + rest).splitlines() if ln.strip()]
    last_step, last_t = written[-1]
    log = read_log(path)
    assert log.truncated and log.kind == "deploy"
    ids = [s["step"] for s in log.steps]
    assert ids == list(range(len(ids)))
    lost_s = (last_t - log.steps[-1]["t_ns"]) / 1e9
    assert 0 <= lost_s <= 1.0, f"lost the last {lost_s:.2f} s"


def test_not_an_mcap_file(tmp_path):
    for name, content in (("text.mcap", b"hello, this is not a log\n"), ("empty.mcap", b"")):
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(InputError, match="not an MCAP file") as e:
            read_log(p)
        assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="No such file"):
        read_log(tmp_path / "missing.mcap")
    from mcap.writer import Writer
    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(InputError, match="not a khepera-s2r log"):
        read_log(other)


@pytest.mark.slow
def test_an_hour_at_10_hz_reads_whole(tmp_path):
    """An hour's log read whole (how fast is ``khepera-s2r bench --log-reading``'s to say)."""
    path = tmp_path / "hour.mcap"
    n = 36_000
    rng = np.random.default_rng(0)
    base = synthetic_steps(500, rng=rng)
    with LogWriter(path, "deploy", {}) as w:
        for i in range(n):
            w.write_step(i * 100_000_000, base[i % 500] | {"step": i})
    log = read_log(path)
    assert len(log.steps) == n
    assert log.steps[-1]["step"] == n - 1 and not log.truncated
    assert log.steps[777] == plain([base[777 % 500] | {"step": 777, "t_ns": 77_700_000_000}])[0]


def _resolve(schema: dict, fields: list[str]) -> bool:
    for name in fields:
        schema = next((s for s in schema.get("anyOf", [schema]) if s.get("type") != "null"), {})
        if name not in schema.get("properties", {}):
            return False
        schema = schema["properties"][name]
        if schema.get("type") == "array":
            schema = schema["items"]
    return True


def test_foxglove_layout_refers_to_what_the_logs_hold():
    import re

    from khepera_s2r.logbook.schemas import TOPICS
    layout = json.loads((Path(__file__).parents[2] / "khepera_s2r" / "foxglove_layout.json")
                        .read_text())
    config = layout["configById"]

    def placed(node) -> list[str]:
        if isinstance(node, str):
            ids = [node]
            for tab in config.get(node, {}).get("tabs", []):
                ids += placed(tab["layout"])
            return ids
        return placed(node["first"]) + placed(node["second"])

    ids = placed(layout["layout"])
    assert sorted(ids) == sorted(config)  # every panel placed once, nothing dangling
    paths = [p["value"] for c in config.values() for p in c.get("paths", [])]
    paths += [c["topicPath"] for c in config.values() if "topicPath" in c]
    paths += [t for c in config.values() for t in c.get("topics", {})]
    assert len(paths) > 30
    for path in paths:
        topic = next(t for t in sorted(TOPICS, key=len, reverse=True) if path.startswith(t))
        fields = [f for f in re.sub(r"\[\d+\]", "", path[len(topic):]).split(".") if f]
        assert _resolve(SCHEMAS[TOPICS[topic]], fields), path


# ---- what is read is checked against the schemas the writer declares

def test_schema_checker_names_the_field():
    from khepera_s2r.schema import Mismatch, compile_schema

    check = compile_schema(SCHEMAS["khepera_s2r.Step"])
    good = plain(synthetic_steps(1))[0] | {"t_ns": 0}
    check(good)
    check(good | {"true_pose": None, "link": None, "distance_to_lamp_m": None})
    for change, where, problem in [
            ({"proximity": [0] * 7}, "proximity", "expected 8 items, got 7"),
            ({"light": [500] * 7 + ["x"]}, "light[7]", "expected an integer, got 'x'"),
            ({"light": [500] * 7 + [True]}, "light[7]", "expected an integer, got True"),
            ({"detector_output": [0.5] * 7 + [float("nan")]}, "detector_output[7]", "a number"),
            ({"command": {"left": 1}}, "command.right", "missing"),
            ({"true_pose": {"x_m": "0.5", "y_m": 0.5, "heading_deg": 0}}, "true_pose.x_m",
             "expected a number, got '0.5'"),
            ({"action": "JUMP"}, "action", "'JUMP' is not one of TL, TR, MF, RM, ST"),
            ({"collision": 1}, "collision", "expected true or false, got 1"),
            ({"hit": 1.0}, "hit", "expected an integer, got 1.0"),
            ({"distance_to_lamp_m": "far"}, "distance_to_lamp_m", "expected a number")]:
        with pytest.raises(Mismatch) as e:
            check(good | change)
        assert (e.value.path, problem in e.value.problem) == (where, True), e.value
    with pytest.raises(Mismatch, match="missing") as e:
        check({k: v for k, v in good.items() if k != "hit"})
    assert e.value.path == "hit"
    with pytest.raises(Mismatch, match="expected an object"):
        check([good])


def test_every_message_written_matches_its_schema(tmp_path):
    """The reader checks against SCHEMAS, so every writer's message must match them."""
    from khepera_s2r.schema import compile_schema

    path = tmp_path / "run.mcap"
    write_run(path, n=60)
    with LogWriter(tmp_path / "gen.mcap", "evolve", {}) as w:
        w.write_generation(0, {"generation": 0, "best_fitness": 0.9, "mean_fitness": 1.0,
                               "median_fitness": 1.0, "mean_score": 0.1, "best_score": 1,
                               "mean_collisions": 2.0, "seconds": 0.5})
        w.write_frame(1, {"proximity": np.zeros(8, int), "light": np.full(8, 500),
                          "label": "ambient"})
    seen = set()
    for p in (path, tmp_path / "gen.mcap"):
        with open(p, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                compile_schema(SCHEMAS[schema.name])(json.loads(message.data))
                seen.add(channel.topic)
    assert seen == {STEP, TF, ARENA, EVENTS, "/khepera/generation", "/khepera/frame"}


@pytest.mark.parametrize("edit, problem", [
    (lambda m: {k: v for k, v in m.items() if k != "t_ns"}, "t_ns: missing"),
    (lambda m: m | {"light": [500] * 7 + ["x"]}, "light[7]: expected an integer, got 'x'"),
    (lambda m: m | {"command": {"left": 1, "right": None}},
     "command.right: expected an integer, got None"),
    (lambda m: m | {"odometry": {"x_m": 0.1, "y_m": 0.2}}, "odometry.heading_deg: missing"),
])
def test_malformed_messages_in_a_sound_file_name_message_and_field(tmp_path, edit, problem):
    path = tmp_path / "odd.mcap"
    with LogWriter(path, "simulate", {}) as w:
        for i, s in enumerate(plain(synthetic_steps(3))):
            msg = {"t_ns": i * 100_000_000, **s}
            # _add, not write_step: as another program, or a hand, might write it
            w._add(STEP, i * 100_000_000, edit(msg) if i == 2 else msg)
    with pytest.raises(InputError) as e:
        read_log(path)
    assert f"{path}: /khepera/step message 3, {problem}" in str(e.value)


def test_a_scene_with_a_malformed_arena_is_refused(tmp_path):
    from khepera_s2r.logbook.messages import scene_update

    path = tmp_path / "scene.mcap"
    with LogWriter(path, "simulate", {}) as w:
        w.write_scene(0, ARENA_DESC | {"lamps": [{"x_m": "left", "y_m": 0.5}]})
    with pytest.raises(InputError, match=r"/arena message 1, entities\[0\]\.spheres\[0\]\.pose"
                                         r"\.position\.x: expected a number, got 'left'"):
        read_log(path)
    scene = scene_update(0, ARENA_DESC)   # sound primitives, but the description they carry:
    scene["entities"][0]["metadata"][0]["value"] = json.dumps({"lamps": [{"x_m": "left"}]})
    with LogWriter(path, "simulate", {}, overwrite=True) as w:
        w._add(ARENA, 0, scene)
    with pytest.raises(InputError, match=r"/arena message 1, arena lamps\[0\]\.y_m: missing"):
        read_log(path)


def test_step_actions_are_the_programs_terminals():
    from khepera_s2r.control.program import TERMINALS
    assert STEP_ACTIONS == TERMINALS   # the log's schema (below control/) names them again


def test_a_log_from_before_the_score_was_named_reads_with_the_new_names(tmp_path):
    # Until 2026-12-22 a generation's score was written as mean_hits and best_hits, whatever
    # the task; such a log reads as if written today.
    from mcap.writer import Writer

    from khepera_s2r.logbook.schemas import GENERATION, METADATA_NAME
    from khepera_s2r.logbook.writer import register_channels

    old = {"generation": 0, "best_fitness": 0.9, "mean_fitness": 1.0, "median_fitness": 1.0,
           "mean_hits": 0.1, "best_hits": 1, "mean_collisions": 2.0, "seconds": 0.5}
    path = tmp_path / "old-evolution.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ids = register_channels(w)
        w.add_metadata(METADATA_NAME, {"kind": "evolve"})
        w.add_message(ids[GENERATION], log_time=1, data=json.dumps(old).encode(), publish_time=1)
        w.finish()
    gen, = read_log(path).generations
    assert gen == {k.replace("_hits", "_score"): v for k, v in old.items()}
