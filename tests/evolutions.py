"""What the evolution tests share: a run's history without its wall-clock column, a run
"killed" after its first generation (only its checkpoint survives) and then resumed, and the
three ways of running one evolution that must give the same bits."""

from __future__ import annotations

import csv
from pathlib import Path

from khepera_s2r.evolve.loop import Evolution
from khepera_s2r.jobs.evolution import run


def history(folder: Path) -> list[dict]:
    """history.csv's rows, all but the seconds a generation took."""
    with open(folder / "history.csv") as f:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


def resumed_after_one_generation(settings, arena, detectors, out: Path) -> dict:
    evo = Evolution(settings, arena, detectors, out)
    out.mkdir()
    evo.start()
    evo.step()
    return run(settings, arena, detectors, out, resume=True, progress=False)


def three_ways(settings, arena, detectors, tmp: Path) -> dict:
    """The run on one worker (in tmp/a), on two (b) and resumed after one generation (c): checks
    that the champions and histories agree, and returns the first champion."""
    a = run(settings, arena, detectors, tmp / "a", workers=1, progress=False)
    b = run(settings, arena, detectors, tmp / "b", workers=2, progress=False)
    c = resumed_after_one_generation(settings, arena, detectors, tmp / "c")
    assert a == b == c
    assert history(tmp / "a") == history(tmp / "b") == history(tmp / "c")
    return a
