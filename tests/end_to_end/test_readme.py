"""The command blocks of README.md and docs/*.md run as written. Every ``sh`` or ``bash`` block
has a marker on the line before its opening fence:

    <!-- readme-test: quick -->            run by the fast tests (CI, twice)
    <!-- readme-test: slow -->             run with ``-m slow`` (a paper-scale run's outputs, an install)
    <!-- readme-test: manual: REASON -->   not run; the reason is required (the physical robot,
                                           a Dask cluster, a second terminal ...)

A block without one fails a fast test that names the page and the line. Each run block runs with
``bash -e -o pipefail`` in a fresh copy of the clone (so ``runs/`` and ``logs/`` land there, and
``KHEPERA_S2R_HOME`` points at it) with the installed ``khepera-s2r`` first on the PATH, as a user
would paste it after ``source .venv/bin/activate``: exit 0, no traceback, nothing left running.
A block whose lines another block runs, in order, is run there (``covered_by``). The blocks that
drive the fake robot, which runs in real time, run side by side (``side_by_side_blocks``).

A block that reads a paper-scale run's folder without running ``evolve`` itself (``runs/evolve-seed0/``,
``runs/paper-seed0/``, ``runs/vary-seed0/``, ``runs/avoid-seed0/``, ``runs/coevolve-seed0/``) gets
that folder copied into its copy of the clone from the session fixture that evolves it once by the
same command (``FIXTURES``, keyed on the folder names the pages use; ``default_run``, ``paper_run``,
``lamps_run``, ``avoid_run`` and ``coevolve_run`` in tests/conftest.py). Such a block must be slow.

Where a page shows what a block prints, a ``text`` block follows it (after any prose, before the
next shell block) with the marker ``<!-- readme-output -->`` on the line before its fence: each of
its lines must be a line of the block's output, in order, compared exactly apart from runs of
spaces (so only for deterministic output)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKER = re.compile(r"<!--\s*readme-test:\s*(quick|slow|manual)\s*(?::(.*?))?-->")
OUTPUT = re.compile(r"<!--\s*readme-output\s*-->")
FENCE = re.compile(r"```(\w*)")
SHELLS = ("sh", "bash")
TIMEOUT_S = {"quick": 300, "slow": 3600}
# a folder the pages read -> the session fixture (tests/conftest.py) that evolves it
FIXTURES = {"runs/evolve-seed0": "default_run", "runs/paper-seed0": "paper_run",
            "runs/vary-seed0": "lamps_run", "runs/avoid-seed0": "avoid_run",
            "runs/coevolve-seed0": "coevolve_run"}
# Blocks that fail until a fix lands elsewhere, by a command they contain (strict: once the fix
# is merged the test says so, and the entry goes).
AWAITING: dict[str, str] = {}   # a block's text -> why it is expected to fail (strict xfail)


@dataclass
class Block:
    where: str        # page:line of the block's opening fence
    speed: str        # quick, slow or manual
    text: str
    expect: list[str] = field(default_factory=list)   # lines its output must hold, in order

    def fixtures(self) -> list[tuple[str, str]]:
        """(folder, fixture) for each paper-scale run the block reads and does not evolve."""
        if re.search(r"^\s*khepera-s2r evolve\b", self.text, re.M):
            return []
        return [(folder, name) for folder, name in FIXTURES.items() if folder in self.text]


def parse(text: str, page: str) -> tuple[list[Block], list[str]]:
    """The page's shell blocks, and its problems (an unmarked block, a manual one without a
    reason, a marker before no shell block, an output block after no run block)."""
    lines, blocks, problems = text.splitlines(), [], []
    last: Block | None = None    # the latest shell block, whose output a text block may show
    i = 0
    while i < len(lines):
        fence = FENCE.fullmatch(lines[i].strip())
        if not fence:
            if MARKER.fullmatch(lines[i].strip()) or OUTPUT.fullmatch(lines[i].strip()):
                nxt = FENCE.fullmatch(lines[i + 1].strip()) if i + 1 < len(lines) else None
                if not nxt:
                    problems.append(f"{page}:{i + 1}: a marker not right before a fence")
            i += 1
            continue
        end = next((k for k in range(i + 1, len(lines)) if lines[k].strip() == "```"), len(lines))
        body = "\n".join(lines[i + 1:end]) + "\n"
        before = lines[i - 1].strip() if i else ""
        marker, output = MARKER.fullmatch(before), OUTPUT.fullmatch(before)
        if fence[1] in SHELLS:
            if not marker:
                problems.append(f"{page}:{i + 1}: a {fence[1]} block without a readme-test marker")
                last = None
            elif marker[1] == "manual" and not (marker[2] or "").strip():
                problems.append(f"{page}:{i}: a manual block needs a reason (manual: REASON)")
                last = None
            else:
                last = Block(f"{page}:{i + 1}", marker[1], body)
                blocks.append(last)
                if marker[1] == "quick" and last.fixtures():
                    problems.append(f"{page}:{i + 1}: a quick block reads a paper-scale run "
                                    f"({last.fixtures()[0][0]}): mark it slow")
        elif marker:
            problems.append(f"{page}:{i}: a readme-test marker before a {fence[1] or 'plain'} block")
        elif output:
            if last is None or last.speed == "manual" or fence[1] != "text":
                problems.append(f"{page}:{i}: readme-output must be a text block after a run block")
            else:
                last.expect += [ln for ln in body.splitlines() if ln.strip()]
        i = end + 1
    return blocks, problems


def all_blocks() -> tuple[list[Block], list[str]]:
    blocks, problems = [], []
    for page in PAGES:
        b, p = parse(page.read_text(), str(page.relative_to(ROOT)))
        blocks += b
        problems += p
    return blocks, problems


BLOCKS = [b for b in all_blocks()[0] if b.speed != "manual"]


def test_every_shell_block_is_marked():
    _, problems = all_blocks()
    assert not problems, "\n".join(problems)
    speeds = [b.speed for b in BLOCKS]
    assert speeds.count("quick") >= 2 and speeds.count("slow") >= 1


def test_the_parser_finds_what_it_must():
    page = ("<!-- readme-test: quick -->\n```sh\necho hi\n```\nprose\n"
            "<!-- readme-output -->\n```text\nhi\n```\n"
            "```bash\nls\n```\n<!-- readme-test: manual -->\n```sh\nx\n```\n"
            "<!-- readme-test: quick -->\n\n```sh\necho\n```\n"
            "<!-- readme-test: quick -->\n```sh\nassess runs/vary-seed0/champion.json\n```\n")
    blocks, problems = parse(page, "p.md")
    assert [(b.where, b.speed, b.text, b.expect) for b in blocks[:1]] == [
        ("p.md:2", "quick", "echo hi\n", ["hi"])]
    assert problems == ["p.md:10: a bash block without a readme-test marker",
                        "p.md:13: a manual block needs a reason (manual: REASON)",
                        "p.md:17: a marker not right before a fence",
                        "p.md:19: a sh block without a readme-test marker",
                        "p.md:23: a quick block reads a paper-scale run (runs/vary-seed0): mark it slow"]
    assert Block("", "slow", "khepera-s2r evolve --out runs/vary-seed0\n").fixtures() == []


def test_output_lines_are_found_in_order():
    out = "a  1\r\nprogress\rb 2\nc 3\n"
    assert missing_output(["a 1", "b 2"], out) is None
    assert missing_output(["b 2", "a 1"], out) == "a 1"
    assert missing_output(["b 3"], out) == "b 3"


def missing_output(expect: list[str], output: str) -> str | None:
    """The first expected line not found, in order, among the output's lines (progress bars
    rewrite a line with CR, so CR ends a line too; runs of spaces compare equal)."""
    norm = lambda s: " ".join(s.split())   # noqa: E731
    got = iter(norm(ln) for ln in re.split(r"\r\n|\r|\n", output))
    for line in expect:
        if not any(norm(line) == g for g in got):
            return line
    return None


def covered_by(block: Block, blocks: list[Block]) -> Block | None:
    """Another block that runs this one's lines, in order, in a run of its own that happens
    whenever this one's would (a quick one, or both slow): a page that repeats another's command
    (the README's quick path and its docs page) runs it once. A block whose output is shown is
    never covered."""
    mine = [ln.strip() for ln in block.text.splitlines() if ln.strip()]
    for other in blocks:
        if other is block or (other.speed, block.speed) == ("slow", "quick") or block.expect:
            continue
        theirs = iter(ln.strip() for ln in other.text.splitlines())
        if all(any(ln == t for t in theirs) for ln in mine):
            return other
    return None


def test_a_block_another_runs_is_run_once():
    one, two = Block("a:1", "slow", "x  # a\n"), Block("b:1", "slow", "cd r\nx  # a\ny\n")
    assert covered_by(one, [one, two]) is two and covered_by(two, [one, two]) is None
    assert covered_by(Block("a:1", "quick", "x  # a\n"), [two]) is None    # slow runs less often
    assert covered_by(Block("a:1", "slow", "y\nx  # a\n"), [two]) is None  # not in its order
    assert covered_by(Block("a:1", "slow", "x  # a\n", ["out"]), [two]) is None


def params():
    for block in BLOCKS:
        marks = [pytest.mark.slow] if block.speed == "slow" else []
        if (other := covered_by(block, BLOCKS)) is not None:
            marks.append(pytest.mark.skip(reason=f"its lines run in {other.where}"))
        for needle, why in AWAITING.items():
            if needle in block.text:
                marks.append(pytest.mark.xfail(reason=why, strict=True))
        lines = [ln for ln in block.text.splitlines() if ln.strip() and not ln.startswith("#")]
        first = next((ln for ln in lines if "khepera-s2r" in ln), lines[0])
        yield pytest.param(block, id=f"{block.where}:{first.split('#')[0].strip()[:50]}", marks=marks)


def clone_copy(dest: Path) -> Path:
    """The clone's files, without environments, runs, logs or caches (the committed test data's
    recordings are MCAP files too, and stay)."""
    skip = shutil.ignore_patterns(".git", ".venv*", "runs", "__pycache__", "*.egg-info",
                                  ".pytest_cache")

    def ignore(folder: str, names: list[str]) -> set[str]:
        logs = Path(folder) == ROOT / "logs"
        return set(skip(folder, names)) | {n for n in names if logs and n != ".gitkeep"}
    shutil.copytree(ROOT, dest, ignore=ignore, symlinks=True)
    return dest


def real_time(block: Block) -> bool:
    """A block that drives the fake robot, whose clock is the wall's: it mostly waits."""
    return "fake-robot" in block.text or "khepera-sim://" in block.text


def run_block(block: Block, tmp: Path, folders: dict[str, Path]) -> tuple[int | None, str, list, Path]:
    """Run the block in a fresh copy of the clone holding ``folders`` (a run folder -> the
    fixture's copy): its exit code (None if it timed out), its output, what it left running,
    and the copy."""
    work = clone_copy(tmp / "khepera-s2r")
    for folder, source in folders.items():
        shutil.copytree(source, work / folder)
    script, out = tmp / "block.sh", tmp / "output.txt"
    script.write_text(block.text)
    env = os.environ | {"KHEPERA_S2R_HOME": str(work),
                        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
                        "MPLBACKEND": "Agg"}
    env.pop("VIRTUAL_ENV", None)
    with open(out, "w") as f:
        proc = subprocess.Popen(["bash", "-e", "-o", "pipefail", str(script)], cwd=work, env=env,
                                stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            code = proc.wait(timeout=TIMEOUT_S[block.speed])
        except subprocess.TimeoutExpired:
            code = None
        left = _kill_session(proc.pid)
    return code, out.read_text(), left, work


@pytest.fixture(scope="session")
def side_by_side_blocks(request, tmp_path_factory):
    """The selected real-time blocks, all started at the first one's need, by node id: side by
    side they take about the wall time of the longest."""
    chosen = [i for i in request.session.items
              if getattr(i, "originalname", None) == "test_a_block_runs_as_written"
              and real_time(i.callspec.params["block"]) and not i.get_closest_marker("skip")]
    folders = {i.nodeid: {folder: request.getfixturevalue(fixture)
                          for folder, fixture in i.callspec.params["block"].fixtures()}
               for i in chosen}
    with ThreadPoolExecutor(max(len(chosen), 1)) as pool:
        yield {i.nodeid: pool.submit(run_block, i.callspec.params["block"],
                                     tmp_path_factory.mktemp("block"), folders[i.nodeid])
               for i in chosen}


@pytest.mark.parametrize("block", list(params()))
def test_a_block_runs_as_written(tmp_path, request, block):
    """Exit 0, no traceback, the output the page shows, and nothing left running: the block runs
    in its own session, and any process of it still alive after it ends is a failure (and is
    killed). Blocks that drive the fake robot run side by side (``side_by_side_blocks``)."""
    if real_time(block):
        code, text, left, work = request.getfixturevalue("side_by_side_blocks")[
            request.node.nodeid].result()
    else:
        code, text, left, work = run_block(block, tmp_path, {
            folder: request.getfixturevalue(fixture) for folder, fixture in block.fixtures()})
    tail = "\n".join(text.splitlines()[-15:])
    assert code is not None, f"{block.where}: still running after {TIMEOUT_S[block.speed]} s\n{tail}"
    assert code == 0, f"{block.where}: exit {code}\n{tail}"
    assert "Traceback" not in text, tail
    assert not left, f"{block.where}: left processes running: {left}"
    missing = missing_output(block.expect, text)
    assert missing is None, f"{block.where}: the page shows {missing!r}; the block printed\n{text[-3000:]}"
    _publish(block, work, request)


def _publish(block: Block, work: Path, request) -> None:
    """A block that evolved by the default command hands its run to the session (the
    ``default_run`` fixture): the same seed gives the same bits, so it is not evolved twice."""
    if not re.search(r"khepera-s2r evolve$", block.text, re.M):
        return
    from shared_runs import shared_run
    dest = shared_run(request.getfixturevalue("tmp_path_factory"), "evolve-seed0")
    if (work / "runs/evolve-seed0/champion.json").exists() and not dest.exists():
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(work / "runs/evolve-seed0", dest)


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
