"""Shared by the tests: the ``khepera-s2r`` command run as a real subprocess, the paper-scale
runs that several slow tests read (each evolved once per test session, by the real command), and
the check of a deterministic run's results against the README's figures."""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import pytest

from shared_runs import shared_run


def _cpu_flags() -> set[str]:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return set()
    return set(next((ln for ln in lines if ln.startswith("flags")), "").split())


# The machine kinds the README's deterministic runs are known to give bit for bit (README,
# Benchmark: the same runs ended the same on an AMD EPYC with AVX2 and an Intel Xeon with AVX-512,
# where numpy's SIMD acos and hypot differ and the kernels keep the C library's). Elsewhere a last
# bit that differs can move an evolution, and the figures are held within a tolerance. Versions of
# numpy, numba or PyBullet are not part of it on purpose: one that moves the bits moves the
# README's figures, and that should fail.
SAME_BITS = platform.machine() in ("x86_64", "AMD64") and "avx2" in _cpu_flags()


class Figures:
    """A deterministic run's results against the README's printed figures: equal as printed where
    the bits are known to match (``SAME_BITS``), within ``tol`` elsewhere (a text only where they
    match). Every figure is printed and compared before ``done`` fails, so one run names every
    figure that moved, with its new value."""

    def __init__(self):
        self.moved: list[str] = []

    def check(self, name: str, got, printed, tol: float = 0.0, fmt: str = ".2f") -> None:
        if isinstance(printed, str):
            same = got == printed or not SAME_BITS
            shown = (got, printed)
        else:
            same = (format(got, fmt) == format(printed, fmt) if SAME_BITS
                    else abs(got - printed) <= tol)
            shown = (format(got, fmt), format(printed, fmt))
        print(f"{name}: {shown[0]} (README {shown[1]}){'' if same else '  MOVED'}")
        if not same:
            self.moved.append(f"{name}: {shown[0]!r}, the README says {shown[1]!r}")

    def done(self) -> None:
        assert not self.moved, "figures that moved:\n" + "\n".join(self.moved)


@pytest.fixture
def figures() -> Figures:
    return Figures()


@pytest.fixture(scope="session")
def same_bits() -> bool:
    return SAME_BITS


@pytest.fixture
def cli():
    """Run ``khepera-s2r ARGS`` (as ``python -m khepera_s2r.cli``) and return the finished process."""
    def run(*args, timeout: float = 60):
        return subprocess.run([sys.executable, "-m", "khepera_s2r.cli", *map(str, args)],
                              capture_output=True, text=True, timeout=timeout)
    return run


def pytest_collection_modifyitems(items):
    # The README's install block (a fresh environment, then `khepera-s2r evolve`) first: its run
    # is the session's `default_run`, which is then not evolved a second time.
    items.sort(key=lambda item: "pip install" not in item.nodeid)


def _evolved(tmp_path_factory, name: str, *args) -> Path:
    """The folder of ``khepera-s2r evolve --out DIR --quiet ARGS``, run once per session."""
    out = shared_run(tmp_path_factory, name)
    if not (out / "champion.json").exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        r = subprocess.run([sys.executable, "-m", "khepera_s2r.cli", "evolve", "--out", str(out),
                            "--quiet", *args], capture_output=True, text=True, timeout=4 * 3600)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    return out


@pytest.fixture(scope="session")
def default_run(tmp_path_factory) -> Path:
    """``khepera-s2r evolve`` with its defaults (``--vary lamps,robot --validate-dynamic 4``,
    seed 0)."""
    return _evolved(tmp_path_factory, "evolve-seed0")


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory) -> Path:
    """``khepera-s2r evolve --vary none``: the paper's run, seed 0."""
    return _evolved(tmp_path_factory, "paper-seed0", "--vary", "none")


@pytest.fixture(scope="session")
def coevolve_run(tmp_path_factory) -> Path:
    """``khepera-s2r evolve --vary none --function-set coevolve``: the paper's run, seed 0, each
    individual with perceptrons of its own."""
    return _evolved(tmp_path_factory, "coevolve-seed0", "--vary", "none",
                    "--function-set", "coevolve")


@pytest.fixture(scope="session")
def lamps_run(tmp_path_factory) -> Path:
    """``khepera-s2r evolve --vary lamps --seed 0``."""
    return _evolved(tmp_path_factory, "evolve-lamps-seed0", "--vary", "lamps", "--seed", "0")


@pytest.fixture(scope="session")
def avoid_run(tmp_path_factory) -> Path:
    """``khepera-s2r evolve --task avoid --seed 0``."""
    return _evolved(tmp_path_factory, "evolve-avoid-seed0", "--task", "avoid", "--seed", "0")
