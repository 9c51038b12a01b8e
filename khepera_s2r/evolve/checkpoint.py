"""What an evolution keeps in checkpoint.json after every generation and reads back to resume: its
settings, arena, perceptrons, population and history (a ``Generation`` row each), checked against
``CHECKPOINT_SCHEMA`` on reading."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from ..control.perceptron import Detectors
from ..control.program import Program
from ..errors import InputError
from ..files import load_json, write_atomic
from ..logbook.schemas import renamed_score
from ..schema import Mismatch, compile_schema
from ..sim.arena import Arena, arena_from_description, load_arena
from .fitness import Results
from .settings import Settings

CHECKPOINT = "checkpoint.json"


@dataclass
class Generation:
    """One generation's statistics (a row of history.csv). ``score`` is the task's count:
    lamp hits, or cells visited for ``avoid`` (history.csv names it so)."""

    generation: int
    best_fitness: float
    mean_fitness: float
    median_fitness: float
    mean_score: float
    best_score: float             # an int, but a mean over the lives with --trials K
    mean_collisions: float
    seconds: float
    best_index: int
    best_program: str

    @classmethod
    def of(cls, g: int, res: Results, programs: list[Program], seconds: float) -> "Generation":
        b = int(np.argsort(res.fitness, kind="stable")[0])
        return cls(g, float(res.fitness[b]), float(res.fitness.mean()), float(np.median(res.fitness)),
                   float(res.score.mean()), res.score.max().item(), float(res.collisions.mean()),
                   round(seconds, 3), b, str(programs[b]))


def write_checkpoint(out: Path, settings: Settings, arena: Arena, detectors: Detectors,
                     next_generation: int, population: list[Program],
                     history: list[Generation], extra: dict | None = None) -> None:
    """``extra``: a co-evolution's function sets (``evolve.function_set``)."""
    data = {"format": "khepera-s2r.checkpoint", "settings": asdict(settings),
            "arena": arena.describe(), "detectors": detectors.to_json(),
            "next_generation": next_generation,
            "population": [str(p) for p in population],
            "history": [asdict(h) for h in history], **(extra or {})}
    write_atomic(Path(out) / CHECKPOINT, json.dumps(data) + "\n")


_TYPE = {"int": {"type": "integer"}, "float": {"type": "number"}, "str": {"type": "string"},
         "bool": {"type": "boolean"},
         "float | None": {"anyOf": [{"type": "number"}, {"type": "null"}]}}


def _record(cls) -> dict:
    """The JSON Schema of a dataclass of plain fields, as written by ``asdict``."""
    props = {f.name: _TYPE.get(str(f.type), {}) for f in fields(cls)}
    return {"type": "object", "properties": props, "required": list(props)}


CHECKPOINT_SCHEMA = {"type": "object", "required": ["settings", "arena", "detectors",
                                                    "next_generation", "population", "history"],
                     "properties": {
                         "format": {"type": "string", "enum": ["khepera-s2r.checkpoint"]},
                         "settings": {"type": "object"}, "arena": {"type": "object"},
                         "detectors": {"type": "object"}, "next_generation": {"type": "integer"},
                         "population": {"type": "array", "items": {"type": "string"}},
                         "history": {"type": "array", "items": _record(Generation)}}}
_CHECK = compile_schema(CHECKPOINT_SCHEMA)
_SETTINGS_CHECK = compile_schema(_record(Settings) | {"required": []})  # missing: the default


def read_checkpoint(out: Path) -> dict:
    """The checkpoint in ``out``, checked against CHECKPOINT_SCHEMA and for consistency."""
    path = Path(out) / CHECKPOINT
    if Path(out).is_dir() and not path.exists():
        raise InputError(path, "missing: nothing to resume (a run stopped before its first "
                               "checkpoint starts again with --out)")
    data = load_json(path)
    history = data.get("history") if isinstance(data, dict) else None
    for row in history if isinstance(history, list) else ():   # a malformed one: the schema says so
        renamed_score(row)
    try:
        _CHECK(data)
    except Mismatch as e:
        raise InputError(path, e.problem, e.path or None) from None
    if data["next_generation"] != len(data["history"]):
        raise InputError(path, f"{len(data['history'])} generations in the history",
                         "next_generation")
    return data


def saved_settings(data: dict, path: Path) -> Settings:
    raw = data["settings"]
    try:
        _SETTINGS_CHECK(raw)
        unknown = sorted(set(raw) - {f.name for f in fields(Settings)})
        if unknown:
            raise InputError(path, "unknown setting", f"settings.{unknown[0]}")
        settings = Settings(**raw)
    except Mismatch as e:
        raise InputError(path, e.problem, f"settings.{e.path}") from None
    except InputError as e:
        raise InputError(path, e.problem, f"settings.{e.field}" if e.field else "settings") from None
    if len(data["population"]) != settings.population:
        raise InputError(path, f"{len(data['population'])} programs, not settings.population",
                         "population")
    return settings


def resume_settings(out: Path, given: dict, arena: str | None = None,
                    perceptrons: str | None = None) -> tuple[Settings, Arena, Detectors]:
    """What ``evolve --resume OUT`` runs with: the checkpoint's settings, arena and perceptrons.
    An option given beside --resume (``given``: settings by name) must agree with them, except
    ``generations``, which may extend a run (or end it sooner, but not before where it is)."""
    path = Path(out) / CHECKPOINT
    data = read_checkpoint(out)
    saved = saved_settings(data, path)
    wrong = [f"--{k.removesuffix('_s').replace('_', '-')} {v} (the run has {getattr(saved, k)})"
             for k, v in given.items() if k != "generations" and getattr(saved, k) != v]
    if arena is not None and load_arena(arena).describe() != data["arena"]:
        wrong.append(f"--arena {arena} (the run has arena {data['arena'].get('name')!r})")
    if perceptrons is not None and Detectors.carried(perceptrons).to_json() != data["detectors"]:
        wrong.append(f"--perceptrons {perceptrons} (the run has other perceptrons)")
    if wrong:
        verb = "contradicts" if len(wrong) == 1 else "contradict"
        raise InputError(f"--resume {out}", f"{'; '.join(wrong)} {verb} its checkpoint; leave "
                                            f"{'it' if len(wrong) == 1 else 'them'} out to resume")
    generations = given.get("generations", saved.generations)
    if generations < data["next_generation"]:
        raise InputError(f"--generations {generations}",
                         f"the run in {out} has already done {data['next_generation']}")
    return (replace(saved, generations=generations),
            arena_from_description(data["arena"], f"{path}: arena"),
            Detectors.from_json(data["detectors"], f"{path}: detectors"))
