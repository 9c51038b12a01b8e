"""The README's table of exit codes, walked row by row through the real command in a subprocess,
and the bad inputs the error contract names: one line on stderr, the documented code, no
traceback."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from processes import reaped
from khepera_s2r.paths import ROOT

SEEKER = "khepera_s2r/control/programs/light_seeker.sexp"


def khepera(*args, env=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env=None if env is None else os.environ | env, **kw)


def started(*args, **kw) -> subprocess.Popen:
    # SIGINT as from a terminal: a child of a non-interactive shell may inherit it ignored
    return subprocess.Popen([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def one_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def _stamp(path: Path):
    """What tells one write of ``path`` from the next (None while there is none)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_mtime_ns, st.st_ino, st.st_size


def readme_codes() -> dict[int, str]:
    """The exit-code table of the README: code -> meaning."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("### Exit codes"):]
    section = section[: section.index("\n\n", section.index("|---"))]
    return {int(m[1]): m[2] for m in re.finditer(r"^\| `?(\d+)`? \| ([^|]+) \|", section, re.M)}


def test_every_row_of_the_exit_code_table(tmp_path):
    rows = readme_codes()
    assert sorted(rows) == [0, 1, 2, 3, 4, 130, 143]
    walked = set()

    # 0: success
    r = khepera("sense", "--pose", "0.5,0.5,0", "--json")
    assert r.returncode == 0 and r.stderr == "" and json.loads(r.stdout)["light"]
    # 0 as well: deploy and fake-robot stop cleanly on Ctrl-C
    fake = started("fake-robot", "--seed", 1)
    assert fake.stdout.readline().startswith("PORT ")
    fake.send_signal(signal.SIGINT)
    out, err = fake.communicate(timeout=30)
    assert fake.returncode == 0 and err == "" and out.startswith("stopped after ")
    walked.add(0)

    # 1: a bug, which keeps its traceback (a job that divides by zero, in the real main)
    r = subprocess.run([sys.executable, "-c", "import sys, khepera_s2r.cli as c\n"
                        "from khepera_s2r.jobs import arenas\n"
                        "arenas.listing = lambda: 1 / 0\nsys.exit(c.main(['arena']))"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1 and "Traceback" in r.stderr and "ZeroDivisionError" in r.stderr
    walked.add(1)

    # 2: bad input, a file or an argument (usage errors included)
    bad = tmp_path / "bad.sexp"
    bad.write_text("(IOF MF XX)\n")
    for args, words in [(["sense"], ["khepera-s2r sense:", "--pose", "--help"]),
                        (["simulate", SEEKER, "--steps", "abc"], ["--steps", "'abc'"]),
                        (["simulate", bad], ["bad.sexp:1:9", "XX"])]:
        r = khepera(*args)
        assert r.returncode == 2 and r.stdout == ""
        line = one_line(r.stderr)
        assert all(w in line for w in words), line
    walked.add(2)

    # 3: a lost link: a serial port that cannot be opened
    log = tmp_path / "deploy.mcap"
    r = khepera("deploy", SEEKER, "--port", tmp_path / "ttyNONE", "--log", log)
    assert r.returncode == 3 and "cannot open serial port" in one_line(r.stderr)
    walked.add(3)

    # 4: the setup: the clone's data folders are not where KHEPERA_S2R_HOME says
    r = khepera("sense", "--pose", "0.5,0.5,0", env={"KHEPERA_S2R_HOME": str(tmp_path)})
    assert r.returncode == 4 and "KHEPERA_S2R_HOME" in one_line(r.stderr)
    walked.add(4)

    # 130 and 143: Ctrl-C or SIGTERM anywhere else; an evolution so stopped resumes
    out_dir = tmp_path / "run"
    argv = ["evolve", "--population", 6, "--generations", 500, "--steps", 60, "--workers", 1,
            "--quiet", "--out", out_dir]
    for sig, code, said in ((signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")):
        # the signal lands once this process has written a checkpoint of its own (its handlers are
        # set before its first one), however slowly a busy machine starts it
        before = _stamp(out_dir / "checkpoint.json")
        evolve = started(*argv)
        while _stamp(out_dir / "checkpoint.json") == before and evolve.poll() is None:
            time.sleep(0.02)
        evolve.send_signal(sig)
        _, err = evolve.communicate(timeout=60)
        assert evolve.returncode == code and one_line(err) == f"khepera-s2r: {said}"
        walked.add(code)
        argv = ["evolve", "--resume", out_dir, "--quiet", "--workers", 1]

    assert walked == set(rows)


# A SIGTERM landing inside tqdm's constructor: tqdm 4.60 (the floor) then prints a traceback from
# the half-built bar's __del__ (it did in CI twice, in evolve's bar). The signal is made to land
# there, at tqdm's len() of the iterable, in a process of its own: sent there, or already pending
# when the bar began, its Python handler running there (what a signal mask cannot hold back, the
# second time in CI).
SIGNAL_IN_A_BAR = """
import os, signal, sys
from khepera_s2r.progress import progress_bar
from khepera_s2r.cli import Terminated, _terminate
signal.signal(signal.SIGTERM, _terminate)
class Sized:
    def __len__(self):
        {land}
        return 3
try:
    progress_bar(Sized(), disable=True)
except Terminated:
    print("terminated")
"""


@pytest.mark.parametrize("land", ["os.kill(os.getpid(), signal.SIGTERM)", "_terminate(signal.SIGTERM, None)"],
                         ids=["sent", "pending"])
def test_a_signal_while_a_progress_bar_is_built_is_delivered_without_a_traceback(land):
    r = subprocess.run([sys.executable, "-c", SIGNAL_IN_A_BAR.format(land=land)], capture_output=True,
                       text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 0 and r.stdout == "terminated\n" and r.stderr == "", r.stderr


@pytest.mark.parametrize("command", ["deploy", "fake-robot"])
def test_a_background_job_of_a_script_stops_on_sigint(command, tmp_path):
    # `khepera-s2r deploy ... &` in a script: the shell starts the job with SIGINT ignored
    args = {"deploy": ["deploy", SEEKER, "--port", "khepera-sim://?line-time=off", "--baud",
                       38400, "--seconds", 60, "--log", tmp_path / "bg.mcap"],
            "fake-robot": ["fake-robot", "--seed", 1]}[command]
    job = subprocess.Popen([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    with reaped(job):
        if command == "fake-robot":
            assert job.stdout.readline().startswith("PORT ")
        while not (tmp_path / "bg.mcap").exists() and command == "deploy" and job.poll() is None:
            time.sleep(0.05)
        time.sleep(1.0)
        job.send_signal(signal.SIGINT)
        out, err = job.communicate(timeout=30)
    assert job.returncode == 0 and err == "", err
    assert out.splitlines()[-1].startswith(("deploy interrupted: ", "stopped after "))


def test_a_log_torn_before_its_metadata_and_a_port_that_is_no_serial_device(tmp_path):
    log = tmp_path / "life.mcap"
    assert khepera("simulate", SEEKER, "--steps", 5, "--log", log).returncode == 0
    log.write_bytes(log.read_bytes()[:30])
    r = khepera("review", log)
    assert r.returncode == 2
    assert "a torn log: 30 bytes" in one_line(r.stderr) and "not a khepera-s2r log" not in r.stderr
    r = khepera("deploy", SEEKER, "--port", "/dev/null", "--log", tmp_path / "d.mcap")
    assert r.returncode == 3 and "(25" not in r.stderr
    assert one_line(r.stderr).endswith("/dev/null: not a serial device (it takes no serial settings)")


BAD_INPUTS = {
    "pose outside the arena": (["sense", "--pose", "1.5,0.5,0"], "outside arena paper"),
    "pose not finite": (["sense", "--pose", "0.5,nan,0"], "finite"),
    "pose inside a lamp post": (["simulate", SEEKER, "--pose", "0.85,0.15,0"], "overlaps lamp[1]"),
    "fake robot in a wall": (["fake-robot", "--pose", "0.01,0.5,0"], "overlaps wall"),
    "population 1": (["evolve", "--population", "1"], "--population: must be at least 2"),
    "negative steps": (["simulate", SEEKER, "--steps", "-5"], "--steps: must be at least 1"),
    "period 0": (["deploy", SEEKER, "--port", "khepera-sim://", "--period", "0"],
                 "--period: must be a positive number of seconds"),
    "negative seed": (["sense", "--pose", "0.5,0.5,0", "--seed", "-1"], "--seed"),
    "unknown command": (["dance"], "invalid choice: 'dance'"),
    "perceptrons onto a file": (["train-perceptrons", "--out", "calibration/default.json"],
                                "exists; pass --force"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_arguments_exit_2_in_one_line(case):
    args, words = BAD_INPUTS[case]
    r = khepera(*args)
    assert r.returncode == 2 and r.stdout == ""
    assert words in one_line(r.stderr)


# Every option that names a file a command writes, with the rest of a command line that would run.
WRITERS = {
    "train-perceptrons": ["train-perceptrons", "--samples", 50, "--epochs", 1, "--out"],
    "simulate --log": ["simulate", SEEKER, "--steps", 5, "--log"],
    "arena --png": ["arena", "paper", "--png"],
    "deploy --log": ["deploy", SEEKER, "--port", "khepera-sim://", "--seconds", 1, "--log"],
    "record --out": ["record", "--port", "khepera-sim://", "--seconds", 1, "--label", "ambient",
                     "--out"],
    "calibrate --out": ["calibrate", "logs/none.mcap", "--out"],
    "fit-room --out": ["fit-room", "logs/none.mcap", "--out"],
    "fit-room --plot": ["fit-room", "logs/none.mcap", "--out", "OUT", "--plot"],
    "review --video": ["review", "logs/none.mcap", "--video"],
    "review --repair": ["review", "logs/none.mcap", "--repair"],
    "markers --out": ["markers", "--out"],
    "film --out": ["film", "--chessboard", "--out"],
    "track --out": ["track", "none.mp4", "--out"],
    "track --picture": ["track", "none.mp4", "--out", "OUT", "--picture"],
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_every_output_that_exists_is_refused_unless_forced(writer, tmp_path):
    out = tmp_path / "taken"
    out.write_text("keep")
    argv = [tmp_path / "new" if a == "OUT" else a for a in WRITERS[writer]]
    r = khepera(*argv, out)
    assert r.returncode == 2 and r.stdout == ""
    assert one_line(r.stderr) == f"khepera-s2r: error: {out}: already exists; pass --force to replace it"
    assert out.read_text() == "keep" and sorted(p.name for p in tmp_path.iterdir()) == ["taken"]
    for bad, said in ((tmp_path, "is a folder; name a file"),
                      (out / "x.png", f"cannot be made: {out} is a file, not a folder")):
        r = khepera(*argv, bad, "--force")
        assert r.returncode == 2 and one_line(r.stderr).endswith(f"{bad}: {said}")
    assert "--force" in khepera(writer.split()[0], "--help").stdout


def test_folders_that_are_files_and_plots_that_exist(tmp_path):
    log = tmp_path / "life.mcap"
    assert khepera("simulate", SEEKER, "--steps", 5, "--log", log).returncode == 0
    readme = tmp_path / "README.md"
    readme.write_text("keep")
    for argv in (["evolve", "--population", 4, "--generations", 1, "--steps", 10, "--out"],
                 ["evolve", "--resume"],
                 ["review", log, "--plots"], ["assess", SEEKER, "--trials", 1, "--plots"]):
        r = khepera(*argv, readme)
        assert r.returncode == 2 and one_line(r.stderr).endswith(f"{readme}: is a file; name a folder")
        r = khepera(*argv, readme / "sub")
        assert r.returncode == 2 and "is a file, not a folder" in one_line(r.stderr)
    assert readme.read_text() == "keep"
    plots = tmp_path / "plots"
    assert khepera("review", log, "--plots", plots).returncode == 0
    before = {p.name: p.read_bytes() for p in plots.iterdir()}
    r = khepera("review", log, "--plots", plots)
    assert r.returncode == 2 and "already exists; pass --force" in one_line(r.stderr)
    assert {p.name: p.read_bytes() for p in plots.iterdir()} == before
    assert khepera("review", log, "--plots", plots, "--force").returncode == 0


def test_an_out_folder_that_exists_is_not_overwritten(tmp_path):
    (tmp_path / "mine.txt").write_text("keep")
    r = khepera("evolve", "--population", 4, "--generations", 1, "--steps", 10, "--out", tmp_path)
    assert r.returncode == 2 and "not empty" in one_line(r.stderr)
    assert [p.name for p in tmp_path.iterdir()] == ["mine.txt"]


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_perceptron_files_with_non_finite_numbers(tmp_path, value):
    text = (ROOT / "calibration" / "default.json").read_text()
    for where, pattern in (("weights", r'("weights": \[\s*\[\s*)[-0-9.e]+'),
                           ("thresholds", r'("thresholds": \[\s*)[-0-9.e]+')):
        path = tmp_path / f"{where}.json"
        edited = re.sub(pattern, lambda m: m[1] + value, text, count=1)
        assert edited != text
        path.write_text(edited)
        r = khepera("simulate", SEEKER, "--steps", 5, "--perceptrons", path)
        assert r.returncode == 2 and where in one_line(r.stderr) and str(path) in r.stderr


def test_a_bad_file_leaves_nothing_half_written(tmp_path):
    log = tmp_path / "life.mcap"
    r = khepera("simulate", SEEKER, "--steps", 5, "--pose", "0.5,0.5,0", "--log", log)
    assert r.returncode == 0, r.stderr
    before = log.read_bytes()
    r = khepera("simulate", SEEKER, "--steps", 5, "--log", log)
    assert r.returncode == 2 and "already exists" in one_line(r.stderr)
    assert log.read_bytes() == before
    assert sorted(p.name for p in Path(tmp_path).iterdir()) == ["life.mcap"]
