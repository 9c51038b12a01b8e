"""Reviewing logs: summaries (one and several side by side), plots, the top-down video, repair
of a cut log, bad input. The logs are real MCAP files written by the logbook."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from khepera_s2r.errors import InputError
from khepera_s2r.jobs import review
from khepera_s2r.logbook.schemas import STEP
from khepera_s2r.logbook.writer import LogWriter

from synthetic_log import plain, synthetic_steps, write_run

PNG = b"\x89PNG\r\n\x1a\n"


def test_summary_of_a_simulated_life(tmp_path):
    path = tmp_path / "life.mcap"
    steps = write_run(path, n=120)
    result = review.run([str(path)])
    json.dumps(result)  # --json needs plain data
    s = result["logs"][0]
    first_hit = next(x["step"] for x in steps if x["hit"] >= 0)
    assert (s["kind"], s["name"], s["control_steps"]) == ("simulate", "life", 120)
    assert s["control_period_s"] == pytest.approx(0.1)
    assert s["duration_s"] == pytest.approx(11.9)
    assert s["collisions"] == 1 and s["hits"] == 1 and s["hit_lamps"] == [0]
    assert s["time_to_first_hit_s"] == pytest.approx(first_hit * 0.1)
    d = [x["distance_to_lamp_m"] for x in steps if x["distance_to_lamp_m"] is not None]
    assert s["distance_to_lamp_m"]["start"] == pytest.approx(d[0])
    assert s["distance_to_lamp_m"]["min"] == pytest.approx(min(d))
    assert s["link"]["round_trips"] == 240 and s["link"]["retries"] == 119 // 50
    assert s["link"]["latency_ms_max"] == max(x["link"]["latency_ms_max"] for x in steps)
    assert s["events"]["warnings"] == [{"level": "WARNING", "text": f"control period overrun "
                                        f"by {39 % 17} ms", "count": 3,
                                        "first_s": pytest.approx(3.9)}]
    assert s["message_counts"]["/khepera/step"] == 120 and not s["truncated"]
    text = review.text(result)
    assert "control period overrun" in text and "x3" in text
    assert any(line.split()[:2] == ["hits", "1"] for line in text.splitlines())


def test_real_robot_log_has_no_hits_to_claim(tmp_path):
    path = tmp_path / "deploy.mcap"
    write_run(path, n=40, kind="deploy", true_pose=False)
    s = review.run([str(path)], plots_dir=str(tmp_path / "plots"))["logs"][0]
    assert not s["true_pose_known"]
    assert s["collisions"] is None and s["hits"] is None and s["time_to_first_hit_s"] is None
    assert (tmp_path / "plots" / "trajectory.png").read_bytes().startswith(PNG)  # from odometry


def test_several_logs_side_by_side_with_plots_and_video(tmp_path):
    paths = []
    for i, n in enumerate((90, 70)):
        paths.append(str(tmp_path / f"trial{i}.mcap"))
        write_run(tmp_path / f"trial{i}.mcap", n=n)
    result = review.run(paths, plots_dir=str(tmp_path / "plots"), video=str(tmp_path / "v.mp4"))
    header, *rows = review.text(result).splitlines()
    assert header.split() == ["trial0", "trial1"]
    assert next(r for r in rows if r.startswith("control steps")).split()[2:] == ["90", "70"]
    names = {p.split("/")[-1] for p in result["plots"]}
    assert names == {"trial0_sensors.png", "trial0_commands.png", "trial1_sensors.png",
                     "trial1_commands.png", "distance.png", "trajectory.png", "paths.png"}
    for p in result["plots"]:
        img = cv2.imread(p)
        assert img is not None and img.shape[0] > 200 and img.std() > 5

    info = result["video_info"]
    assert info["frames"] == 90 and info["fps"] == pytest.approx(10.0)
    cap = cv2.VideoCapture(str(tmp_path / "v.mp4"))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 90 and frames[0].shape[1] == 2 * frames[0].shape[0]
    # Lamp 0 is lit (yellow, BGR ~ (0, 210, 255)) until the robot hits it, then drawn grey.
    def yellow(frame):
        b, g, r = (frame[..., k].astype(int) for k in range(3))
        return int(((r > 200) & (g > 150) & (b < 80)).sum())
    hit = next(s["step"] for s in synthetic_steps(90) if s["hit"] >= 0)
    assert yellow(frames[hit - 5]) > 20 and yellow(frames[-1]) == 0
    assert np.abs(frames[0].astype(int) - frames[30].astype(int)).sum() > 0  # the robot moves


def test_evolution_log(tmp_path):
    path = tmp_path / "evolve.mcap"
    with LogWriter(path, "evolve", {"population": 100}) as w:
        for g in range(5):
            w.write_generation(g * 10**9, {"generation": g, "best_fitness": 10.0 * g + 1,
                                           "mean_fitness": 3.0 * g, "median_fitness": 2.0 * g,
                                           "mean_score": 0.1 * g, "best_score": g,
                                           "mean_collisions": 5.0 - g, "seconds": 2.0})
    result = review.run([str(path)], plots_dir=str(tmp_path / "plots"))
    g = result["logs"][0]["generations"]
    assert (g["count"], g["best_fitness_first"], g["best_fitness_last"]) == (5, 1.0, 41.0)
    assert [p.split("/")[-1] for p in result["plots"]] == ["evolve_evolution.png"]
    assert "best fitness last" in review.text(result)
    with pytest.raises(InputError, match="nothing to render"):
        review.run([str(path)], video=str(tmp_path / "v.mp4"))


def test_cut_log_is_reported_and_repaired(tmp_path):
    whole = tmp_path / "whole.mcap"
    write_run(whole, n=150)
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    result = review.run([str(cut)], repair_to=str(tmp_path / "fixed.mcap"))
    s = result["logs"][0]
    assert s["truncated"] and s["recovered_bytes"] <= s["total_bytes"] == len(data) // 2
    assert "recovered" in review.text(result)
    fixed = review.run([str(tmp_path / "fixed.mcap")])["logs"][0]
    assert not fixed["truncated"] and fixed["control_steps"] == s["control_steps"] > 0
    with pytest.raises(InputError, match="exactly one"):
        review.run([str(cut), str(whole)], repair_to=str(tmp_path / "again.mcap"))


def test_bad_input(tmp_path):
    junk = tmp_path / "notes.mcap"
    junk.write_text("not a log")
    with pytest.raises(InputError, match="not an MCAP file"):
        review.run([str(junk)])
    with pytest.raises(InputError):
        review.run([])


@pytest.mark.parametrize("plots", [False, True])
def test_malformed_steps_are_one_line_with_and_without_plots(tmp_path, plots):
    """A sound MCAP file whose step messages lack fields or carry the wrong types."""
    path = tmp_path / "odd.mcap"
    steps = plain(synthetic_steps(5))
    with LogWriter(path, "simulate", {}) as w:
        for i, st in enumerate(steps):
            msg = {"t_ns": i * 10**8, **st}
            if i == 3:
                msg = msg | {"proximity": ["near"] * 8}
            if i == 4:
                del msg["command"]
            w._add(STEP, i * 10**8, msg)
    r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "review", str(path),
                        *(["--plots", str(tmp_path / "plots")] if plots else [])],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr
    assert r.stderr == (f"khepera-s2r: error: {path}: /khepera/step message 4, proximity[0]: "
                        "expected an integer, got 'near'\n")
    assert not (tmp_path / "plots").exists()


def test_logs_written_by_simulate_deploy_and_record(tmp_path):
    """The project's own writers, end to end: a simulated life, a deploy and a calibration
    recording on the fake robot, reviewed side by side, then the simulated life cut in half."""
    from khepera_s2r.cli import main

    prog = "khepera_s2r/control/programs/light_seeker.sexp"
    url = "khepera-sim://?arena=paper&seed=3&pose=0.5,0.5,30&line-time=off"
    sim, dep, rec = (tmp_path / f"{k}.mcap" for k in ("simulate", "deploy", "record"))
    assert main(["simulate", prog, "--seed", "3", "--pose", "0.5,0.5,30", "--steps", "200",
                 "--log", str(sim)]) == 0
    assert main(["deploy", prog, "--port", url, "--seconds", "2", "--seed", "3", "--baud", "38400",
                 "--log", str(dep)]) == 0
    assert main(["record", "--port", url, "--seconds", "1", "--label", "ambient",
                 "--out", str(rec)]) == 0
    result = review.run([str(sim), str(dep), str(rec)], plots_dir=str(tmp_path / "plots"))
    s, d, r = result["logs"]
    assert (s["kind"], s["control_steps"], s["true_pose_known"]) == ("simulate", 200, True)
    assert d["kind"] == "deploy" and 15 <= d["control_steps"] <= 21 and d["true_pose_known"]
    assert d["link"]["round_trips"] > 0 and d["distance_to_lamp_m"]["start"] is not None
    assert r["kind"] == "record" and r["message_counts"]["/khepera/frame"] >= 8
    assert (tmp_path / "plots" / "distance.png").read_bytes().startswith(PNG)
    data = sim.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    half = review.run([str(cut)])["logs"][0]
    assert half["truncated"] and 0 < half["control_steps"] < 200
