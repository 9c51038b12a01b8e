"""``khepera-s2r bench --tracking``: frames per second of the tracker (video decoding included)
on one core, on a 640x480 film of a scripted drive round the arena."""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ..logbook.writer import LogWriter
from .film import film_log
from .model import RIGS
from .setup import load_tracking
from .track import track_video


def scripted_log(path: Path, seconds: float = 12.0, period_s: float = 0.1) -> None:
    """A simulate-kind log of a robot driving a figure of eight (no simulator needed)."""
    arena = {"name": "paper", "size_m": [1.0, 1.0], "walls": [], "lamps": [
        {"x_m": 0.15, "y_m": 0.85, "on": True, "radius_m": 0.015},
        {"x_m": 0.85, "y_m": 0.15, "on": True, "radius_m": 0.015}]}
    with LogWriter(path, "simulate", {"program": "figure of eight"}) as log:
        log.write_scene(0, arena)
        for k in range(int(seconds / period_s) + 1):
            a = 2 * math.pi * k * period_s / seconds
            x, y = 0.5 + 0.3 * math.sin(a), 0.5 + 0.2 * math.sin(2 * a)
            dx, dy = 0.3 * math.cos(a), 0.4 * math.cos(2 * a)
            pose = {"x_m": x, "y_m": y, "heading_deg": math.degrees(math.atan2(dy, dx))}
            log.write_step(int(k * period_s * 1e9), {
                "step": k, "proximity": [0] * 8, "light": [500] * 8,
                "detector_output": [0.0] * 8, "detector_decision": [False] * 8, "action": "MF",
                "command": {"left": 5, "right": 5}, "odometry": pose, "true_pose": pose,
                "link": None, "collision": False, "hit": -1, "distance_to_lamp_m": None})


def tracking_benchmark(seconds: float = 12.0) -> dict:
    import cv2
    setup = load_tracking()
    with tempfile.TemporaryDirectory() as tmp:
        log, video = Path(tmp) / "run.mcap", Path(tmp) / "run.mp4"
        scripted_log(log, seconds)
        film_log(log, video, RIGS["overhead"], setup, seed=0, lead_s=0.0, tail_s=0.0)
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            t0 = time.perf_counter()
            tr = track_video(video, setup, RIGS["overhead"].lens(), progress=False)
            wall = time.perf_counter() - t0
        finally:
            cv2.setNumThreads(threads)
    n = len(tr.t_s)
    fps = n / wall
    return {"frames": n, "frames_per_s": fps, "tracked_fraction": float(np.mean(tr.tracked))}
