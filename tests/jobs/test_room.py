"""``khepera-s2r fit-room``: a room identified from its recordings, in the simulator's own terms.
Recordings are real MCAP files of the episode loop's recorder at the simulated robot's pace
(``spin_recording``: what `record --pose --motion spin` writes, odometry and all); the rooms are
made up here (random windows and point lights) or built in. What the fit must give back: the
sources within the tolerances below, the readings anywhere in the arena, and errors on the frames
it did not fit on at the level of the sensors' own noise."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from processes import reaped
from simulated_recordings import PLACES, spin_recording
from khepera_s2r.jobs import room as fit_room
from khepera_s2r.logbook.writer import LogWriter
from khepera_s2r.paths import ROOT
from khepera_s2r.robot import profile
from khepera_s2r.sim.arena import Light, load_arena
from khepera_s2r.sim.light import light_model, unshaded_values

# What the fit gives back of a made-up room (ambient, a window, a point light 5-30 cm beyond a
# wall, 5-40 cm up, intensity 0.8-2), from three 30-s spins: measured on nine such rooms
# (ambient within 0.005, heading 0.3 deg, window 1.3 %, point light 8.5 cm, 6 cm up, 22 %)
AMBIENT, HEADING_DEG, WINDOW, POINT_M, POINT_UP_M, POINT = 0.01, 2.0, 0.05, 0.10, 0.10, 0.30
# ... and its readings over the arena (a grid of places and headings), within these counts of
# the room's own, median and 95th percentile: measured at most 1.1 and 3.3
SAME_MEDIAN, SAME_P95 = 2.0, 5.0


def made_up_room(seed: int):
    g = np.random.default_rng(seed)
    t, off = g.uniform(0.1, 0.9), g.uniform(0.05, 0.3)
    x, y = [(t, -off), (t, 1 + off), (-off, t), (1 + off, t)][g.integers(4)]
    lights = (Light("window", g.uniform(0.5, 2), heading_deg=g.uniform(-180, 180),
                    elevation_deg=g.uniform(0, 60)),
              Light("point", g.uniform(0.8, 2), x_m=x, y_m=y, z_m=g.uniform(0.05, 0.4)))
    return replace(load_arena("paper"), ambient=g.uniform(0.05, 0.5), lights=lights)


def record_room(room, tmp_path, name: str, places=PLACES) -> list[str]:
    return [spin_recording(room, tmp_path / f"{name}-{i}.mcap", pose, seed=i)
            for i, pose in enumerate(places)]


def readings_over_the_arena(arena) -> np.ndarray:
    x, y, h = np.meshgrid(np.linspace(0.1, 0.9, 9), np.linspace(0.1, 0.9, 9),
                          np.radians(np.arange(0, 360, 15)))
    sensors = fit_room.sensors_at(np.stack([x.ravel(), y.ravel(), h.ravel()], axis=1))
    return unshaded_values(light_model(profile(), [], arena.lights, arena.ambient), *sensors)


def horizontal(window: Light) -> float:
    return window.intensity * np.cos(np.radians(window.elevation_deg))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_made_up_room_is_identified_within_the_stated_tolerances(seed, tmp_path):
    room = made_up_room(seed)
    result = fit_room.fit([fit_room.read_spin(p) for p in record_room(room, tmp_path, "r")],
                          load_arena("paper"))
    got = result.arena
    assert sorted(li.kind for li in got.lights) == ["point", "window"]
    win = next(li for li in got.lights if li.kind == "window")
    pt = next(li for li in got.lights if li.kind == "point")
    true_win, true_pt = room.lights
    assert got.ambient == pytest.approx(room.ambient, abs=AMBIENT)
    assert abs((win.heading_deg - true_win.heading_deg + 180) % 360 - 180) < HEADING_DEG
    assert win.elevation_deg == 0 and win.intensity == pytest.approx(horizontal(true_win),
                                                                     rel=WINDOW)
    assert np.hypot(pt.x_m - true_pt.x_m, pt.y_m - true_pt.y_m) < POINT_M
    assert abs(pt.z_m - true_pt.z_m) < POINT_UP_M
    assert pt.intensity == pytest.approx(true_pt.intensity, rel=POINT)
    diff = np.abs(readings_over_the_arena(got) - readings_over_the_arena(room))
    assert np.median(diff) < SAME_MEDIAN and np.quantile(diff, 0.95) < SAME_P95
    assert result.explained and result.frames == (600, 300) and result.places == 3
    e = result.errors["all"]
    assert e["median"] <= e["noise_median"] + 1 and e["p95"] <= e["noise_p95"] + 2


# The built-in bright rooms, fitted (window: daylight at 25 degrees, 1.5 x cos 25 = 1.36 in the
# floor plane; desklamp: a bulb at (1.12, 0.5, 0.15)); the held-out errors (median, p95, and the
# noise's) as docs/calibration.md gives them
BUILT_IN = {
    "window": {"ambient": 0.200337, "lights": [("window", 1.356964, -0.18)],
               "all": (9.1, 19.9, 9.0, 19.9)},
    "desklamp": {"ambient": 0.020147, "lights": [("point", 0.944923, (1.1071, 0.4956, 0.1459))],
                 "all": (12.1, 23.0, 12.1, 23.1)},
    "office": {"ambient": 1.05974, "lights": [], "all": (6.5, 15.5, 6.5, 12.5)},
}


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_the_built_in_rooms_are_identified_as_the_page_says(name, tmp_path, cli):
    paths = record_room(load_arena(name), tmp_path, name)
    out, png = tmp_path / f"{name}-fitted.toml", tmp_path / f"{name}-fitted.png"
    r = cli("fit-room", *paths, "--out", out, "--plot", png)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    fitted = load_arena(out)
    want = BUILT_IN[name]
    assert fitted.ambient == want["ambient"]
    got = []
    for li in fitted.lights:
        where = li.heading_deg if li.kind == "window" else (li.x_m, li.y_m, li.z_m)
        got.append((li.kind, li.intensity, where))
    assert got == want["lights"]
    base = load_arena("paper")
    assert (fitted.lamps, fitted.boxes, fitted.width_m) == (base.lamps, base.boxes, base.width_m)
    line = next(s for s in r.stdout.splitlines() if s.startswith("all "))
    assert tuple(float(v) for v in line.split()[1:]) == want["all"]
    assert "warning" not in r.stdout and r.stdout.endswith(f"wrote {out}\n")
    assert png.stat().st_size > 20_000
    # the fitted room is an arena like any other
    sensed = cli("sense", "--arena", out, "--pose", "0.5,0.5,0", "--no-noise")
    assert sensed.returncode == 0, sensed.stderr


def test_a_room_the_model_cannot_explain_is_said_in_one_line(tmp_path, cli):
    """Two rooms' light at the same place (a lamp switched on between spins, a cloud): no one
    room of ambient, windows and point lights reads both."""
    paths = (record_room(load_arena("window"), tmp_path, "sunny", PLACES[:1])
             + record_room(load_arena("desklamp"), tmp_path, "evening", PLACES[:1]))
    out = tmp_path / "room.toml"
    r = cli("fit-room", *paths, "--out", out)
    assert r.returncode == 0, r.stderr
    warnings = [s for s in r.stdout.splitlines() if s.startswith("warning:")]
    assert len(warnings) == 1 and "do not explain this room" in warnings[0]
    assert "note: recorded at one place" in r.stdout
    assert "# NOT EXPLAINED" in out.read_text()


def write_frames(path, frames, meta, kind="record"):
    with LogWriter(path, kind, meta) as log:
        for i, f in enumerate(frames):
            log.write_frame(i * 100_000_000, f)
    return path


def test_bad_recordings_and_outputs_get_one_line_and_exit_2(tmp_path, cli):
    good = record_room(load_arena("window"), tmp_path, "w", PLACES[:1])[0]
    frame = {"proximity": [0] * 8, "light": [400] * 8, "label": "ambient"}
    posed = {"label": "ambient", "motion": "spin", "pose": "0.5,0.5,0"}
    bad = {
        "without --pose": (write_frames(tmp_path / "a.mcap", [frame] * 40, {"label": "ambient"}),
                           "recorded without --pose"),
        "no odometry": (write_frames(tmp_path / "b.mcap", [frame] * 40, posed),
                        "0 ambient frames with a pose; fit-room needs at least 30"),
        "too short": (write_frames(tmp_path / "c.mcap", [frame | {"odometry": {
            "x_m": 0.5, "y_m": 0.5, "heading_deg": 0.0}}] * 20, posed),
            "20 ambient frames with a pose"),
        "not a recording": (write_frames(tmp_path / "d.mcap", [], {}, "simulate"),
                            "a simulate log, not a record log"),
    }
    for what, (path, message) in bad.items():
        r = cli("fit-room", good, path, "--out", tmp_path / "x.toml")
        assert r.returncode == 2 and message in r.stderr, (what, r.stderr)
        assert len(r.stderr.splitlines()) == 1 and not (tmp_path / "x.toml").exists(), what
    # every output refuses an existing file without --force, before any work
    for flag in ("--out", "--plot"):
        old = tmp_path / f"old{flag}"
        old.write_text("keep")
        args = {"--out": tmp_path / "new.toml", "--plot": tmp_path / "new.png"} | {flag: old}
        r = cli("fit-room", good, *[v for kv in args.items() for v in kv])
        assert r.returncode == 2 and "already exists; pass --force" in r.stderr
        assert old.read_text() == "keep" and not (tmp_path / "new.toml").exists()
    r = cli("fit-room", good, "--out", tmp_path / "old--out", "--force")
    assert r.returncode == 0 and "ambient" in (tmp_path / "old--out").read_text()


@pytest.mark.slow
def test_through_the_fake_robot_in_real_time_the_rooms_come_back_as_the_page_says(tmp_path, cli):
    """docs/fit-room.md's block, in real time: `record --pose --motion spin` through
    khepera-sim:// at the three places (all six spins at once), then fit-room. The frame and the
    encoders are read one after the other as the robot turns, so the heading lags a little: the
    window within 2.5 degrees of the simulated pace's, its intensity within 2 %; both rooms'
    readings over the arena within 1 count (median) and 12 (95th percentile) of their own."""
    procs = {}
    for name in ("window", "desklamp"):
        for i, pose in enumerate(PLACES):
            place = ",".join(f"{v:g}" for v in pose)
            out = tmp_path / f"{name}-{i}.mcap"
            procs[out] = subprocess.Popen(
                [sys.executable, "-m", "khepera_s2r.cli", "record", "--port",
                 f"khepera-sim://?arena={name}&lamps=off&pose={place}", "--pose", place, "--label",
                 "ambient", "--motion", "spin", "--seconds", "30", "--out", str(out)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for out, proc in procs.items():
        with reaped(proc):
            _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    for name in ("window", "desklamp"):
        out = tmp_path / f"{name}.toml"
        r = cli("fit-room", *sorted(tmp_path.glob(f"{name}-?.mcap")), "--out", out)
        assert r.returncode == 0 and "warning" not in r.stdout, r.stdout + r.stderr
        fitted, room = load_arena(out), load_arena(name)
        diff = np.abs(readings_over_the_arena(fitted) - readings_over_the_arena(room))
        assert np.median(diff) < 1 and np.quantile(diff, 0.95) < 12, name
        if name == "window":
            (kind, intensity, heading), = BUILT_IN["window"]["lights"]
            assert fitted.lights[0].kind == kind and len(fitted.lights) == 1
            assert abs(fitted.lights[0].heading_deg - heading) < 2.5
            assert fitted.lights[0].intensity == pytest.approx(intensity, rel=0.02)
            assert fitted.ambient == pytest.approx(BUILT_IN["window"]["ambient"], abs=0.01)


# ---- the routes back to the dark arena's hits (docs/fit-room.md's table) ---------------------------

ROOMS = ("paper", "office", "window", "desklamp", "lab")
ROUTES = ("uncalibrated", "thresholds", "retrained")
PAGE = ROOT / "docs" / "fit-room.md"
# run to run, the recordings through the fake robot differ a little (real time), and so do the
# fitted rooms, thresholds and the seed chosen: the page's figures within these (three runs moved
# a cell by up to 1.85 hits; collisions by up to 0.7, but for the retrained route, where seeds a
# champion finds as many lamps with can differ in collisions: 0.00 to 6.15 in one cell)
HITS_TOL, COLLISIONS_TOL, RETRAINED_COLLISIONS_TOL = 2.5, 2.5, 6.5
SEEDS = 4   # the retraining's seeds, of which the champion's best in the fitted room is kept


def routes(champions: dict[str, Path], work: Path) -> dict:
    """Each room recorded through the fake robot in real time (three 30-s spins, lamps off, all
    rooms at once), then per route the champions' mean hits and collisions over 20 held-out
    lives in the room itself: uncalibrated, `calibrate` on the recordings, and the perceptrons
    retrained in the room `fit-room` identified from the same recordings (`train-perceptrons
    --start CHAMPION --seeds 4 --choose-by CHAMPION`: the champion's own perceptrons, trained
    with four seeds, the one it does best with in the fitted room kept)."""
    procs = []
    for room in ROOMS:
        (work / room).mkdir()
        for i, pose in enumerate(PLACES):
            place = ",".join(f"{v:g}" for v in pose)
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "khepera_s2r.cli", "record", "--port",
                 f"khepera-sim://?arena={room}&lamps=off&pose={place}&seed={i + 1}", "--pose",
                 place, "--label", "ambient", "--motion", "spin", "--seconds", "30", "--out",
                 str(work / room / f"{place}.mcap")],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for proc in procs:
        with reaped(proc):
            _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err

    def khepera(*args):
        r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        return r.stdout

    def scored(program, room, *extra):
        row = json.loads(khepera("assess", program, "--arena", room, "--random", 0, "--trials",
                                 20, "--workers", 1, "--json", *extra))["rows"][0]
        return row["mean_hits"], row["mean_collisions"]

    def routes_in(room: str) -> dict:
        d = work / room
        spins = sorted(d.glob("*.mcap"))
        khepera("calibrate", *spins, "--out", d / "thresholds.json")
        khepera("fit-room", *spins, "--out", d / "room.toml")
        out = {}
        for name, run in champions.items():
            program, retrained = run / "champion.json", d / f"retrained-{name}.json"
            khepera("train-perceptrons", "--arena", d / "room.toml", "--start", program,
                    "--seeds", SEEDS, "--choose-by", program, "--out", retrained)
            out[room, name] = {
                "uncalibrated": scored(program, room),
                "thresholds": scored(program, room, "--calibration", d / "thresholds.json"),
                "retrained": scored(program, room, "--perceptrons", retrained)}
        return out

    # the rooms two at a time: each command is one process on one core, and the figures do not
    # depend on the order (every command is seeded)
    with ThreadPoolExecutor(2) as pool:
        return {k: v for part in pool.map(routes_in, ROOMS) for k, v in part.items()}


def page_routes() -> dict:
    """docs/fit-room.md's routes table: (room, champion) -> route -> (hits, collisions)."""
    out = {}
    for line in PAGE.read_text().splitlines():
        m = re.match(r"\| `(\w+)` \| (default|lamp-varied) \|(.*)\|$", line)
        if m:
            cells = [re.findall(r"([\d.]+) / ([\d.]+)", c)[0] for c in m[3].split("|")]
            out[(m[1], m[2])] = {r: (float(h), float(c)) for r, (h, c) in zip(ROUTES, cells)}
    return out


def test_the_pages_routes_table_is_complete():
    table = page_routes()
    assert sorted(table) == sorted((room, c) for room in ROOMS for c in ("default", "lamp-varied"))


@pytest.mark.slow
def test_the_routes_back_to_the_dark_arenas_hits_are_the_pages(default_run, lamps_run, tmp_path):
    """Prints the table (-s) and holds the page's within HITS_TOL and COLLISIONS_TOL (the
    retrained route's collisions within RETRAINED_COLLISIONS_TOL)."""
    got = routes({"default": default_run, "lamp-varied": lamps_run}, tmp_path)
    for (room, champion), row in sorted(got.items()):
        print(f"| `{room}` | {champion} | " + " | ".join(
            f"{h:.2f} / {c:.2f}" for h, c in (row[r] for r in ROUTES)) + " |")
    for key, row in page_routes().items():
        for route in ROUTES:
            (h, c), (ph, pc) = got[key][route], row[route]
            tol = RETRAINED_COLLISIONS_TOL if route == "retrained" else COLLISIONS_TOL
            assert abs(h - ph) <= HITS_TOL and abs(c - pc) <= tol, (key, route, h, c)


@pytest.mark.slow
def test_one_retraining_is_a_lottery_for_a_champion(default_run, tmp_path, cli):
    """docs/fit-room.md: the default champion with its perceptrons retrained in the dark paper
    itself, from their own weights, by training seed: 7.30, 1.00 and 10.30 hits."""
    program = default_run / "champion.json"
    got = []
    for seed in (0, 1, 2):
        out = tmp_path / f"p{seed}.json"
        r = cli("train-perceptrons", "--arena", "paper", "--start", program, "--seed", seed,
                "--out", out, timeout=300)
        assert r.returncode == 0, r.stderr
        r = cli("assess", program, "--arena", "paper", "--random", 0, "--perceptrons", out,
                "--json", timeout=300)
        got.append(json.loads(r.stdout)["rows"][0]["mean_hits"])
    assert got == [7.30, 1.00, 10.30]
