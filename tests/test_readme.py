"""The README's command blocks run as written. A block is run when the line before its opening
fence is a marker:

    <!-- readme-test: quick -->     run by the fast tests (CI)
    <!-- readme-test: slow -->     run with ``-m slow`` (a paper-scale run, an install)

Each marked block runs with ``bash -e -o pipefail`` in a fresh copy of the clone (so ``runs/`` and
``logs/`` land there, and ``KHEPERA_S2R_HOME`` points at it) with the installed ``khepera-s2r``
first on the PATH, as a user would paste it after ``source .venv/bin/activate``. Blocks without a
marker are not run: they need a robot, a second terminal or a Dask cluster."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MARKER = re.compile(r"<!--\s*readme-test:\s*(quick|slow)\s*-->")
FENCE = re.compile(r"```(\w*)")
TIMEOUT_S = {"quick": 300, "slow": 3600}
# Blocks that fail until a fix lands elsewhere, by a command they contain (strict: once the fix
# is merged the test says so, and the entry goes).
AWAITING: dict[str, str] = {}   # a block's text -> why it is expected to fail (strict xfail)


def marked_blocks(text: str) -> list[tuple[int, str, str]]:
    """(line number of the block, speed, the block's text) for every marked block; a marker not
    right before a shell block is an error."""
    lines, blocks = text.splitlines(), []
    for i, line in enumerate(lines):
        m = MARKER.fullmatch(line.strip())
        if not m:
            continue
        fence = FENCE.fullmatch(lines[i + 1].strip()) if i + 1 < len(lines) else None
        assert fence and fence[1] in ("sh", "bash"), f"README.md:{i + 1}: marker not before a sh block"
        end = next(k for k in range(i + 2, len(lines)) if lines[k].strip() == "```")
        blocks.append((i + 2, m[1], "\n".join(lines[i + 2:end]) + "\n"))
    return blocks


BLOCKS = marked_blocks(README.read_text())


def block_id(block) -> str:
    line, _, text = block
    first = next(ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#"))
    return f"README.md:{line}:{first.split('#')[0].strip()[:50]}"


def params():
    for block in BLOCKS:
        marks = [pytest.mark.slow] if block[1] == "slow" else []
        for needle, why in AWAITING.items():
            if needle in block[2]:
                marks.append(pytest.mark.xfail(reason=why, strict=True))
        yield pytest.param(block, id=block_id(block), marks=marks)


def test_the_readme_marks_its_runnable_blocks():
    speeds = [speed for _, speed, _ in BLOCKS]
    assert speeds.count("quick") >= 2 and speeds.count("slow") >= 1
    assert marked_blocks("<!-- readme-test: quick -->\n```sh\necho hi\n```\n") == [
        (2, "quick", "echo hi\n")]
    with pytest.raises(AssertionError):
        marked_blocks("<!-- readme-test: quick -->\n\n```sh\necho hi\n```\n")


def clone_copy(dest: Path) -> Path:
    """The clone's files, without environments, runs, logs or caches."""
    skip = shutil.ignore_patterns(".git", ".venv*", "runs", "__pycache__", "*.egg-info",
                                  ".pytest_cache", "*.mcap")
    shutil.copytree(ROOT, dest, ignore=skip, symlinks=True)
    return dest


@pytest.mark.parametrize("block", list(params()))
def test_a_readme_block_runs_as_written(tmp_path, block):
    """Exit 0, no traceback, and nothing left running: the block runs in its own session, and
    any process of it still alive after it ends is a failure (and is killed)."""
    line, speed, text = block
    work = clone_copy(tmp_path / "khepera-s2r")
    script, out = tmp_path / "block.sh", tmp_path / "output.txt"
    script.write_text(text)
    env = os.environ | {"KHEPERA_S2R_HOME": str(work),
                        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
                        "MPLBACKEND": "Agg"}
    env.pop("VIRTUAL_ENV", None)
    with open(out, "w") as f:
        proc = subprocess.Popen(["bash", "-e", "-o", "pipefail", str(script)], cwd=work, env=env,
                                stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            code = proc.wait(timeout=TIMEOUT_S[speed])
        except subprocess.TimeoutExpired:
            code = None
        left = _kill_session(proc.pid)
    tail = "\n".join(out.read_text().splitlines()[-15:])
    assert code is not None, f"README.md:{line}: still running after {TIMEOUT_S[speed]} s\n{tail}"
    assert code == 0, f"README.md:{line}: exit {code}\n{tail}"
    assert "Traceback" not in out.read_text(), tail
    assert not left, f"README.md:{line}: left processes running: {left}"


def _session(sid: int) -> dict[int, str]:
    """The live processes of session ``sid`` (zombies have ended: only nobody reaped them, as a
    container's init may not), with their command lines."""
    out = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            if os.getsid(int(pid)) != sid:
                continue
            if Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] == "Z":
                continue
            out[int(pid)] = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
        except (ProcessLookupError, PermissionError, FileNotFoundError):
            continue
    return out


def _kill_session(sid: int, grace_s: float = 3.0) -> list[str]:
    """Kill whatever is left of session ``sid`` (the block's shell and its children) after a
    grace period in which helpers that end with their parent (multiprocessing's resource
    tracker, say) may go by themselves; return the command lines that were still running."""
    deadline = time.monotonic() + grace_s
    while (left := _session(sid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in left:
        try:
            os.kill(pid, 9)
        except ProcessLookupError:
            pass
    return list(left.values())
