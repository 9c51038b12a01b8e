"""Watching a run live: the Foxglove SDK's server beside the log, seen by a real client (the
``websockets`` package speaking Foxglove's WebSocket protocol: advertise, subscribe, binary
message frames of opcode 1, u32 subscription id, u64 log time, payload), on a free port.
The client itself is foxglove_client.py's."""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
from khepera_s2r.control.perceptron import load_detectors  # noqa: E402
from khepera_s2r.control.program import Program  # noqa: E402
from khepera_s2r.errors import InputError  # noqa: E402
from khepera_s2r.jobs.evolution import run  # noqa: E402
from khepera_s2r.evolve.settings import Settings  # noqa: E402
from khepera_s2r.jobs.deploy import deploy  # noqa: E402
from khepera_s2r.jobs.simulate import simulate  # noqa: E402
from khepera_s2r.live import Live, parse_address  # noqa: E402
from khepera_s2r.logbook.reader import read_log  # noqa: E402
from khepera_s2r.logbook.schemas import TOPICS  # noqa: E402
from khepera_s2r.logbook.writer import LogWriter  # noqa: E402
from khepera_s2r.sim.arena import load_arena  # noqa: E402
from foxglove_client import (PAUSE, PLAY, Viewer, assert_saw_the_log, by_topic,  # noqa: E402
                             file_messages, free_port, playback, refused_requests)

PROGRAMS = Path(__file__).resolve().parents[2] / "khepera_s2r" / "control" / "programs"
AVOIDER = PROGRAMS / "avoider.sexp"


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "khepera_s2r.cli", *map(str, args)]


def run_cli(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout)


def line_of(proc: subprocess.Popen, start: str, timeout: float = 60) -> str:
    """Read ``proc``'s stderr (in a thread: a pipe's buffered lines hide from select) to the
    first line that starts with ``start``."""
    if not hasattr(proc, "lines"):
        proc.lines = queue.Queue()

        def read():
            for line in proc.stderr:
                proc.lines.put(line)
            proc.lines.put("")
        threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + timeout
    while True:
        line = proc.lines.get(timeout=max(0.0, deadline - time.monotonic()))
        assert line, f"ended before printing {start!r}"
        if line.startswith(start):
            return line


# --------------------------------------------------------------------------- fast tests

def test_the_scene_a_late_viewer_gets_is_the_logs():
    from khepera_s2r import live
    from khepera_s2r.logbook import schemas
    assert live._ARENA == schemas.ARENA


def test_addresses():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:8765") == ("::1", 8765)
    for bad in ("", "localhost:", "x:99999", "80a"):
        with pytest.raises(InputError, match=r"\[HOST:\]PORT"):
            parse_address(bad)
    r = run_cli("simulate", AVOIDER, "--live", "localhost:")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "[HOST:]PORT" in r.stderr


def test_the_layout_works_for_a_connection_as_for_a_file():
    """A server advertises the log's channels before any run: every topic the shipped layout's
    panels read (the 3D panel's publish tool aside, which this server refuses) is one of them."""
    import re
    layout = json.loads((PROGRAMS.parent.parent / "foxglove_layout.json").read_text())
    read = set()
    for config in layout["configById"].values():
        config = {k: v for k, v in config.items() if k != "publish"}
        read |= {m.group(0) for m in re.finditer(r"(?<=\")/[a-z_/]+(?=[.\"\[])",
                                                  json.dumps(config))}
    with Live("127.0.0.1:0") as live:
        viewer = Viewer(live.port, subscribe=False)
        viewer.wait(lambda: len(viewer.channels) == len(TOPICS), what="the log's channels")
        viewer.close()
    advertised = {ch["topic"] for ch in viewer.channels.values()}
    assert advertised == set(TOPICS)
    assert {"/arena", "/khepera/step", "/khepera/generation"} <= read <= advertised


def test_a_live_simulate_shows_what_it_logs_and_refuses_every_request(tmp_path):
    """The viewer gets every message of the log, channel by channel; its requests to publish,
    set parameters or call a service are refused and the life goes on to its end."""
    arena, det = load_arena("paper"), load_detectors()
    path = tmp_path / "sim.mcap"
    with Live("127.0.0.1:0") as live:
        viewer = Viewer(live.port)
        viewer.wait_subscribed()
        refused_requests(viewer)
        with LogWriter(path, "simulate", tee=live) as log:
            res = simulate(Program.load(AVOIDER), det, arena, (0.3, 0.3, 45.0),
                           np.random.SeedSequence(3), 40, log=log)
        assert res["steps"] == 40
        assert_saw_the_log(viewer, path)
        viewer.close()
    assert read_log(path).message_counts["/khepera/step"] == 40


def test_a_live_deploy_to_the_fake_robot_shows_what_it_logs(tmp_path):
    with Live("127.0.0.1:0") as live:
        viewer = Viewer(live.port)
        viewer.wait_subscribed()
        path = tmp_path / "deploy.mcap"
        res = deploy(Program.load(AVOIDER), load_detectors(),
                     "khepera-sim://?seed=3&pose=0.3,0.3,45&line-time=off", 38400, 2.0, 0.1,
                     path, {}, load_arena("paper"), 3, echo=lambda *_: None, live=live)
        assert res["end"] == "finished" and res["steps"] >= 15
        assert_saw_the_log(viewer, path)
        viewer.close()


def test_a_live_evolution_shows_each_generation_and_the_champions_replay(tmp_path):
    """Each generation as it ends, at the log time evolution.mcap gives it, then the replay
    as the log is written: the same messages as the file."""
    with Live("127.0.0.1:0") as live:
        viewer = Viewer(live.port)
        viewer.wait_subscribed()
        run(Settings(population=6, generations=2, steps=30, seed=4), load_arena("paper"),
            load_detectors(), tmp_path / "evo", progress=False, live=live)
        assert_saw_the_log(viewer, tmp_path / "evo" / "evolution.mcap")
        viewer.close()
    assert sum(t == "/khepera/generation" for t, _, _ in viewer.messages) == 2


def test_a_late_viewer_is_sent_the_arena_and_the_fake_robots_true_pose():
    """fake-robot --live: the scene (written once, before anyone watched) when the viewer
    subscribes, then /tf each 20 ms tick; SIGTERM ends it as ever (exit 0)."""
    port = free_port()
    proc = subprocess.Popen(cli("fake-robot", "--pose", "0.3,0.3,45", "--live", port),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line_of(proc, "live: open the connection ws://localhost:")
        time.sleep(0.5)
        viewer = Viewer(port)
        viewer.wait(lambda: sum(t == "/tf" for t, _, _ in viewer.messages) >= 20, what="/tf")
        seen = by_topic(viewer.messages)
        assert len(seen["/arena"]) == 1
        times = [t for t, _ in seen["/tf"]]
        assert all(b - a == 20_000_000 for a, b in zip(times, times[1:]))
        pose = json.loads(seen["/tf"][0][1])["translation"]
        assert (pose["x"], pose["y"]) == pytest.approx((0.3, 0.3), abs=1e-3)
        viewer.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


def test_a_taken_port_is_one_line_and_exit_2_before_anything_is_written(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        for args in (("simulate", AVOIDER, "--log", tmp_path / "sim.mcap"),
                     ("deploy", AVOIDER, "--port", "khepera-sim://?line-time=off",
                      "--log", tmp_path / "deploy.mcap")):
            r = run_cli(*args, "--live", port)
            assert r.returncode == 2 and r.stdout == "", r.stderr
            assert r.stderr.count("\n") == 1 and "Address already in use" in r.stderr
    assert os.listdir(tmp_path) == []


def test_every_address_says_so():
    """--live 0.0.0.0:PORT says in one line that anyone on the network can watch; the life
    watched is lived on the wall clock, the same life."""
    began = time.monotonic()
    r = run_cli("simulate", AVOIDER, "--steps", 10, "--live", "0.0.0.0:0", "--json")
    assert time.monotonic() - began >= 1.0   # 10 steps of 0.1 s, on the wall clock
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "anyone on the network can watch" in lines[0]
    # stdout stays the command's own, and watched on the wall clock the life is the same
    assert json.loads(r.stdout) == json.loads(run_cli("simulate", AVOIDER, "--steps", 10,
                                                      "--json").stdout)


def test_without_the_sdk_live_says_how_to_install_it():
    code = ("import sys; sys.modules['foxglove'] = None; from khepera_s2r.cli import main; "
            f"sys.exit(main(['simulate', {str(AVOIDER)!r}, '--live']))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 4 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "pip install 'khepera-s2r[live]'" in r.stderr


def test_review_serves_a_log_at_its_own_pace_with_the_players_time_range(tmp_path):
    path = tmp_path / "sim.mcap"
    r = run_cli("simulate", AVOIDER, "--steps", 20, "--seed", 3, "--log", path)
    assert r.returncode == 0, r.stderr
    logged = file_messages(path)
    start, end = min(t for _, t, _ in logged), max(t for _, t, _ in logged)
    port = free_port()
    proc = subprocess.Popen(cli("review", path, "--serve", port), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line_of(proc, "serving ")
        viewer = Viewer(port)
        viewer.wait(lambda: viewer.info, what="serverInfo")
        assert {"playbackControl", "time"} <= set(viewer.info["capabilities"])
        assert not set(viewer.info["capabilities"]) & {"clientPublish", "parameters", "services"}
        range_ = [viewer.info[k]["sec"] * 10**9 + viewer.info[k]["nsec"]
                  for k in ("dataStartTime", "dataEndTime")]
        assert range_ == [start, end]
        began = time.monotonic()
        viewer.wait_subscribed()
        assert_saw_the_log(viewer, path)
        took = time.monotonic() - began
        assert took >= 0.9 * (end - start) / 1e9   # at the log's pace, not at once
        # the app's player: a seek to the start at 4x plays the log again, a pause holds it
        n = len(viewer.messages)
        viewer.ws.send(playback(PLAY, 4.0, seek=start))
        viewer.wait(lambda: len(viewer.messages) >= n + len(logged), what="the log again")
        assert by_topic(viewer.messages[n:]) == by_topic(logged)
        viewer.ws.send(playback(PLAY, 1.0, seek=start))
        viewer.wait(lambda: len(viewer.messages) >= n + len(logged) + 5, what="a third play")
        viewer.ws.send(playback(PAUSE))
        time.sleep(0.5)
        held = len(viewer.messages)
        time.sleep(1.0)
        assert len(viewer.messages) == held < n + 2 * len(logged)
        viewer.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "steps" in out   # the summary came first


# --------------------------------------------------------------------------- slow: the period

def deploy_through_the_fake(tmp_path, name: str, watched: bool, seconds: float = 60):
    """A deploy through the pacing fake robot (``fake-robot`` at 38400 baud, as README
    Workflow 3), with or without a viewer subscribed to every channel; returns completed steps,
    overruns and the median period (s) of the log."""
    fake = subprocess.Popen(cli("fake-robot", "--pose", "0.3,0.3,45", "--seed", 3,
                                "--baud", 38400), stdout=subprocess.PIPE, text=True)
    viewer = None
    try:
        pty = fake.stdout.readline().split()[1]
        log = tmp_path / f"{name}.mcap"
        port = free_port()
        live = ("--live", port) if watched else ()
        proc = subprocess.Popen(cli("deploy", PROGRAMS / "light_seeker.sexp", "--port", pty,
                                    "--baud", 38400, "--seconds", seconds, "--seed", 3,
                                    "--log", log, *live),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if watched:
            line_of(proc, "live: open the connection")
            viewer = Viewer(port)
        out, err = proc.communicate(timeout=seconds + 60)
        assert proc.returncode == 0, err
    finally:
        fake.send_signal(signal.SIGTERM)
        fake.communicate(timeout=20)
    last = out.splitlines()[-1]
    steps, overruns = int(last.split()[2]), int(last.split()[4])
    t = np.array([s["t_ns"] for s in read_log(log).steps]) / 1e9
    if viewer:
        got = sum(topic == "/khepera/step" for topic, _, _ in viewer.messages)
        viewer.close()
        assert got >= 0.95 * steps   # it watched the run, not a part of it
    return steps, overruns, float(np.median(np.diff(t)))


@pytest.mark.slow
def test_a_viewer_does_not_slow_a_60_s_deploy(tmp_path):
    """Three deploys side by side, so that they share the host's load: one with a viewer
    subscribed to every channel, two without. The watched run's completed steps, overruns and
    median period are within the unwatched runs' spread (or the host's noise floor: a step, an
    overrun, half a millisecond)."""
    with ThreadPoolExecutor(3) as pool:
        runs = list(pool.map(lambda k: deploy_through_the_fake(tmp_path, f"run{k}", k == 1),
                             range(3)))
    print("\n" + "\n".join(f"{'watched  ' if k == 1 else 'unwatched'}: {s} steps, {o} overruns, "
                           f"median period {m * 1e3:.2f} ms" for k, (s, o, m) in enumerate(runs)))
    (s0, o0, m0), (s1, o1, m1), (s2, o2, m2) = runs
    assert abs(s1 - (s0 + s2) / 2) <= max(abs(s0 - s2), 2)
    assert o1 <= max(o0, o2) + max(abs(o0 - o2), 2)
    assert abs(m1 - (m0 + m2) / 2) <= max(abs(m0 - m2), 0.0005)
