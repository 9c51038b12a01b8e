"""Where a test session keeps its paper-scale runs, evolved once and read by every test that
needs them. A module of its own, not conftest: with a conftest.py in several test folders,
``import conftest`` finds whichever was loaded last."""

from __future__ import annotations

from pathlib import Path


def shared_run(tmp_path_factory, name: str) -> Path:
    """Where the session keeps the run ``name`` (made by conftest's ``_evolved``, or published
    there by the README's install block, which runs first and evolves the default run by the same
    command)."""
    return tmp_path_factory.getbasetemp() / "shared-runs" / name
