"""``khepera-s2r record`` against the fake robot behind a real pseudo-terminal: frames at the
control period with their label, the robot spinning in place (or kept still) and stopped at the
end; labels are those calibration knows."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from processes import reaped
from khepera_s2r.fake.pty import PtyFakeRobot
from khepera_s2r.fake.settings import FakeSettings
from khepera_s2r.jobs.calibration import LABELS
from khepera_s2r.jobs.record import SPIN_SPEED
from khepera_s2r.jobs.summary import summarize
from khepera_s2r.logbook.reader import read_log
from khepera_s2r.logbook.schemas import FRAME
from khepera_s2r.robot import profile

START = (0.5, 0.5, 0.0)


@pytest.fixture
def bot():
    with PtyFakeRobot(FakeSettings(seed=7, pose=START, line_time=False)).start() as b:
        yield b


def record_cli(port, out, *extra, seconds=2, label="ambient"):
    return subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "record", "--port", port,
                           "--seconds", str(seconds), "--label", label, "--out", str(out),
                           *extra], capture_output=True, text=True, timeout=60)


def stopped(fake, seconds: float = 0.3) -> bool:
    before = fake.pose
    time.sleep(seconds)
    return fake.speeds == (0.0, 0.0) and fake.pose == before


def test_a_spin_recording_turns_in_place_and_stops(bot, tmp_path):
    out = tmp_path / "F.mcap"
    r = record_cli(bot.path, out, "--motion", "spin")
    assert r.returncode == 0, r.stderr
    assert stopped(bot.fake)
    x, y, heading = bot.fake.pose
    log = read_log(out)
    n = len(log.frames)
    assert r.stdout == f"recorded {n} frames labelled 'ambient' into {out}\n"
    assert n <= 21 and {f["label"] for f in log.frames} == {"ambient"}
    assert all(len(f["proximity"]) == len(f["light"]) == 8 for f in log.frames)
    # one frame a period, on its schedule: a late one is followed by a short gap, a very late
    # one by a lost period (a busy host's)
    gaps = np.diff([f["t_ns"] for f in log.frames]) / 1e9
    assert gaps.min() > 0.05 and np.median(gaps) == pytest.approx(0.1, abs=0.01)
    assert n + sum(round(g / 0.1) - 1 for g in gaps) >= 19
    assert log.metadata["label"] == "ambient" and log.metadata["motion"] == "spin"
    assert not log.truncated and log.message_counts[FRAME] == n
    assert summarize(log)["frames"] == {"count": n, "labels": {"ambient": n}}
    # in place, at (vr - vl) / wheel base for as long as it spun by the robot's clock (from the
    # spin's D to the stop's, at least the recording's 2 s), within the rotation noise
    p = profile()
    rate = math.degrees(2 * SPIN_SPEED * p.speed_unit_m_s / p.wheel_base_m)
    drives = [tick for tick, letter in bot.fake.heard if letter == "D"]
    spun = (drives[-1] - drives[0]) * p.prox_refresh_s
    assert (x, y) == pytest.approx(START[:2], abs=1e-9) and spun >= 1.9
    assert (spun - 0.05) * rate * (1 - p.rotation_noise) < heading < (spun + 0.05) * rate * (1 + p.rotation_noise)


def test_a_spin_recorded_with_its_pose_carries_the_odometry_in_the_arena(bot, tmp_path):
    """``--pose`` names where the robot was put; each frame's odometry (the encoders read every
    step) then places it in the arena, as fit-room needs; a still recording's stands."""
    out = tmp_path / "posed.mcap"
    r = record_cli(bot.path, out, "--motion", "spin", "--pose", "0.5,0.5,0")
    assert r.returncode == 0, r.stderr
    log = read_log(out)
    odo = [f["odometry"] for f in log.frames]
    assert log.metadata["pose"] == "0.5,0.5,0" and None not in odo
    assert all((o["x_m"], o["y_m"]) == pytest.approx((0.5, 0.5), abs=1e-6) for o in odo)
    turn = np.degrees(np.unwrap(np.radians([o["heading_deg"] for o in odo])))
    assert abs(turn[0]) < 10 and (np.diff(turn) >= 0).all() and turn[-1] > 45
    # the odometry's turn and the robot's true one agree within the rotation noise
    assert turn[-1] == pytest.approx(bot.fake.pose[2], rel=2 * profile().rotation_noise, abs=5)
    still = tmp_path / "still-posed.mcap"
    r = record_cli(bot.path, still, "--pose", "0.2,0.3,45")
    assert r.returncode == 0, r.stderr
    assert {tuple(f["odometry"].values()) for f in read_log(still).frames} == {(0.2, 0.3, 45.0)}
    r = record_cli(bot.path, tmp_path / "bad.mcap", "--pose", "0.2,north")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "expected X,Y,DEG" in r.stderr


def test_a_still_recording_keeps_the_pose(bot, tmp_path):
    out = tmp_path / "still.mcap"
    r = record_cli(bot.path, out, "--motion", "still", "--label", "target-front")
    assert r.returncode == 0, r.stderr
    assert stopped(bot.fake) and bot.fake.pose == START
    log = read_log(out)
    assert 19 <= len(log.frames) <= 21
    assert {f["label"] for f in log.frames} == {"target-front"}
    assert log.metadata["motion"] == "still"


@pytest.mark.parametrize("label", ["bogus", "Ambient", ""])
def test_an_unknown_label_is_refused_before_the_port_is_touched(bot, tmp_path, label):
    out = tmp_path / "bad.mcap"
    r = record_cli(bot.path, out, label=label)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (f"khepera-s2r: error: --label: {label!r} is not one of "
                        f"{', '.join(LABELS)}\n")
    assert not out.exists() and bot.fake.commands == 0


def test_an_existing_output_is_refused_and_the_robot_left_alone(bot, tmp_path):
    out = tmp_path / "taken.mcap"
    out.write_bytes(b"keep me")
    r = record_cli(bot.path, out, "--motion", "spin")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "already exists" in r.stderr
    assert out.read_bytes() == b"keep me"
    assert stopped(bot.fake) and bot.fake.pose == START


def test_a_missing_port_is_one_line(tmp_path):
    out = tmp_path / "none.mcap"
    r = record_cli("/dev/does-not-exist", out)
    assert r.returncode == 3
    assert r.stderr == ("khepera-s2r: error: cannot open serial port /dev/does-not-exist: "
                        "No such file or directory\n")
    assert not out.exists()


def test_sigterm_stops_a_recording_and_keeps_its_frames(bot, tmp_path):
    out = tmp_path / "term.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "khepera_s2r.cli", "record", "--port",
                             bot.path, "--seconds", "30", "--label", "ambient", "--motion",
                             "spin", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with reaped(proc):
        deadline = time.monotonic() + 30
        while bot.fake.commands < 30:   # the link's opening, the spin command, a dozen frames
            assert time.monotonic() < deadline, "record never got going"
            time.sleep(0.02)
        assert bot.fake.speeds == (-SPIN_SPEED, SPIN_SPEED)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=10)
    assert proc.returncode == 0 and stderr == ""
    assert stopped(bot.fake)
    log = read_log(out)
    assert not log.truncated and len(log.frames) >= 9
    assert stdout == f"recorded {len(log.frames)} frames labelled 'ambient' into {out}\n"
