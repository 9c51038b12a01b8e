"""The declared dependency floors are the versions CI tests: every ``>=`` in pyproject.toml is
pinned, at exactly that version, in ``.ci/constraints-min.txt``, which ``.ci/run`` installs into
a second environment to run the fast tests. And where the floor of ``tomli`` (the TOML reader
before Python 3.11) is installed, it reads every TOML file of the project as ``tomllib`` does."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from khepera_s2r.files import load_toml

ROOT = Path(__file__).resolve().parent.parent
REQUIREMENT = re.compile(r"([A-Za-z0-9_.-]+)(\[[a-z,]+\])?>=([0-9][0-9A-Za-z.]*)(;.*)?\Z")


def declared_floors() -> dict[str, str]:
    project = load_toml(ROOT / "pyproject.toml")["project"]
    reqs = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        reqs += extra
    floors: dict[str, str] = {}
    for req in reqs:
        m = REQUIREMENT.fullmatch(req.replace(" ", ""))
        assert m, f"{req!r}: every dependency has a floor (name>=version), and only that"
        name = m[1].lower()
        assert floors.setdefault(name, m[3]) == m[3], f"{name}: two different floors"
    return floors


def pinned() -> dict[str, str]:
    pins = {}
    for line in (ROOT / ".ci" / "constraints-min.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"{line!r}: the constraints pin exact versions"
            pins[name.strip().lower()] = version.strip()
    return pins


def test_every_floor_is_pinned_for_the_minimum_versions_ci():
    floors, pins = declared_floors(), pinned()
    assert {"pybullet", "numpy", "mcap", "zstandard", "pytest", "dask"} <= set(floors)
    for name, version in floors.items():
        assert pins.get(name) == version, f"{name}: floor {version}, CI pins {pins.get(name)}"
    # the only pin beyond the floors: dask[distributed] requires its own release of distributed
    assert set(pins) - set(floors) == {"distributed"} and pins["distributed"] == pins["dask"]


def test_mcap_floor_has_what_the_log_writer_calls():
    """mcap gained ``Writer.flush`` in 1.5; with 1.4 every log write failed."""
    from mcap.writer import Writer
    assert callable(getattr(Writer, "flush", None))


def test_the_installed_tomli_reads_the_projects_toml_files_as_tomllib_does():
    tomli = pytest.importorskip("tomli")
    files = sorted([*ROOT.glob("hardware/*.toml"), *ROOT.glob("khepera_s2r/sim/arenas/*.toml"),
                    ROOT / "pyproject.toml"])
    assert len(files) >= 5
    for path in files:
        with open(path, "rb") as f:
            got = tomli.load(f)
        if sys.version_info >= (3, 11):
            import tomllib
            assert got == tomllib.loads(path.read_text()), path
        else:
            assert got == load_toml(path), path
