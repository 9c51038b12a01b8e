"""The generational loop with the paper's parameters, checkpointed after every generation.

Every random draw is named by (generation, purpose, individual) under the run's seed (see
``seeding``), so a resumed run, or one spread over any number of workers, ends exactly where an
uninterrupted single-core run does.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from ..control.perceptron import Detectors, load_detectors
from ..control.program import MAX_DEPTH, Program, crossover, mutate, ramped_half_and_half
from ..errors import InputError
from ..files import load_json, write_atomic
from ..schema import Mismatch, compile_schema
from ..seeding import child, rng
from ..sim.arena import Arena, arena_from_description, load_arena
from ..tasks import REARM_RADIUS_M, TASKS
from .executors import evaluate_population
from .fitness import Life, Results, evaluate

# purposes of random streams below a generation
POSE, LIFE, OPS = 0, 1, 2
INIT, HELD_OUT = 1_000_000, 1_000_001   # streams outside any generation
CHECKPOINT = "checkpoint.json"


@dataclass(frozen=True)
class Settings:
    population: int = 100
    generations: int = 100
    steps: int = 2000
    seed: int = 0
    period_s: float = 0.1
    keep: float = 0.5            # the best half are the parents ...
    reproduction: float = 0.1    # ... drawn uniformly for these operators
    crossover: float = 0.8
    mutation: float = 0.1
    max_depth: int = MAX_DEPTH
    init_min_depth: int = 2
    init_max_depth: int = 6
    task: str = "lamps"          # what a life is scored on (khepera_s2r.tasks)

    def __post_init__(self):
        for name, lo in (("population", 2), ("generations", 1), ("steps", 1), ("seed", 0)):
            if getattr(self, name) < lo:
                raise InputError("settings", f"must be at least {lo}", name)
        if abs(self.reproduction + self.crossover + self.mutation - 1.0) > 1e-9:
            raise InputError("settings", "reproduction + crossover + mutation must add up to 1")
        if not 0 < self.keep <= 1:
            raise InputError("settings", "must be in (0, 1]", "keep")
        if self.task not in TASKS:
            raise InputError("settings", f"{self.task!r} is not one of {', '.join(TASKS)}", "task")


def start_pose(arena: Arena, ss: np.random.SeedSequence, clearance_m: float = 0.1) -> np.ndarray:
    """A random start pose at least ``clearance_m`` from every solid and outside the re-arm
    radius of every lamp, so a life never starts in contact or on a target."""
    g = np.random.Generator(np.random.PCG64(ss))
    geo = arena.geometry()
    lamps = np.array([[lp.x_m, lp.y_m] for lp in arena.lamps]).reshape(-1, 2)
    for _ in range(10_000):
        x, y = g.uniform(0, arena.width_m), g.uniform(0, arena.height_m)
        if geo.signed_distance(np.array([x]), np.array([y]))[0].min() < clearance_m:
            continue
        if len(lamps) and np.hypot(lamps[:, 0] - x, lamps[:, 1] - y).min() < REARM_RADIUS_M:
            continue
        return np.array([x, y, g.uniform(-180, 180)])
    raise InputError(f"arena {arena.name}", "no free start pose found (10 cm from every solid, "
                                            "20 cm from every lamp)")


def generation_trials(settings: Settings, arena: Arena, g: int):
    root = np.random.SeedSequence(settings.seed)
    pose = start_pose(arena, child(root, g, POSE))
    seeds = [child(root, g, LIFE, i) for i in range(settings.population)]
    return pose, seeds


def held_out_trials(seed: int, arena: Arena, trials: int):
    """Start poses and life seeds that evolution never sees."""
    root = np.random.SeedSequence(seed)
    return [(start_pose(arena, child(root, HELD_OUT, k, POSE)), child(root, HELD_OUT, k, LIFE))
            for k in range(trials)]


def next_generation(ranked: list[Program], settings: Settings, g: int) -> list[Program]:
    """Elitism, then the best ``keep`` fraction as parents drawn uniformly for reproduction,
    subtree crossover and subtree mutation."""
    r = rng(np.random.SeedSequence(settings.seed), g, OPS)
    parents = ranked[:max(1, int(round(settings.keep * len(ranked))))]
    out = [ranked[0]]
    probs = np.array([settings.reproduction, settings.crossover, settings.mutation])
    while len(out) < settings.population:
        op = r.choice(3, p=probs)
        a = parents[r.integers(len(parents))]
        if op == 0:
            out.append(a)
        elif op == 1:
            b = parents[r.integers(len(parents))]
            out.extend(crossover(a, b, r, settings.max_depth))
        else:
            out.append(mutate(a, r, settings.max_depth))
    return out[:settings.population]


@dataclass
class Generation:
    """One generation's statistics (a row of history.csv)."""

    generation: int
    best_fitness: float
    mean_fitness: float
    median_fitness: float
    mean_hits: float
    best_hits: int
    mean_collisions: float
    seconds: float
    best_index: int
    best_program: str

    @classmethod
    def of(cls, g: int, res: Results, programs: list[Program], seconds: float) -> "Generation":
        b = int(np.argsort(res.fitness, kind="stable")[0])
        return cls(g, float(res.fitness[b]), float(res.fitness.mean()), float(np.median(res.fitness)),
                   float(res.hits.mean()), int(res.hits.max()), float(res.collisions.mean()),
                   round(seconds, 3), b, str(programs[b]))


class Evolution:
    """Runs (or resumes) an evolution in ``out``; ``on_generation`` is told of each one."""

    def __init__(self, settings: Settings, arena: Arena, detectors: Detectors, out: Path,
                 executor=None, workers: int = 1):
        self.settings, self.arena, self.detectors = settings, arena, detectors
        self.out, self.executor, self.workers = Path(out), executor, workers
        self.life = Life(arena, settings.steps, settings.period_s, task=settings.task)
        self.history: list[Generation] = []
        self.population: list[Program] = []
        self.generation = 0
        self.last: tuple[list[Program], Results] | None = None

    def start(self) -> None:
        s = self.settings
        init = rng(np.random.SeedSequence(s.seed), INIT)
        self.population = ramped_half_and_half(init, s.population, s.init_min_depth, s.init_max_depth)
        self.generation = 0

    def resume(self) -> None:
        """Population, history and generation from the checkpoint, which must have been written
        with these settings (``generations`` aside: a run may be extended or cut short)."""
        path = self.out / CHECKPOINT
        data = read_checkpoint(self.out)
        saved = replace(_saved_settings(data, path), generations=self.settings.generations)
        if saved != self.settings:
            diff = [f.name for f in fields(Settings)
                    if getattr(saved, f.name) != getattr(self.settings, f.name)]
            raise InputError(path, f"was written with other settings ({', '.join(diff)})")
        if data["arena"] != self.arena.describe() or data["detectors"] != self.detectors.to_json():
            raise InputError(path, "was written for another arena or other perceptrons")
        self.population = [Program.parse(t, f"{path}: population[{i}]")
                           for i, t in enumerate(data["population"])]
        self.history = [Generation(**row) for row in data["history"]]
        self.generation = data["next_generation"]
        if self.generation > self.settings.generations:
            raise InputError(f"--generations {self.settings.generations}",
                             f"the run in {self.out} has already done {self.generation}")

    def done(self) -> bool:
        return self.generation >= self.settings.generations

    def step(self) -> Generation:
        """Evaluate the current generation, record it, breed the next, checkpoint."""
        g, s = self.generation, self.settings
        t0 = time.perf_counter()
        pose, seeds = generation_trials(s, self.arena, g)
        res = evaluate_population(self.population, self.detectors, self.life, pose, seeds,
                                  self.executor, self.workers)
        ranked = [self.population[i] for i in np.argsort(res.fitness, kind="stable")]
        row = Generation.of(g, res, self.population, time.perf_counter() - t0)
        self.history.append(row)
        self.last = (self.population, res)
        # bred even after the last generation, so a finished run can be extended exactly
        self.population = next_generation(ranked, s, g)
        self.generation = g + 1
        self.checkpoint()
        return row

    def checkpoint(self) -> None:
        data = {"format": "khepera-s2r.checkpoint", "settings": asdict(self.settings),
                "arena": self.arena.describe(), "detectors": self.detectors.to_json(),
                "next_generation": self.generation,
                "population": [str(p) for p in self.population],
                "history": [asdict(h) for h in self.history]}
        write_atomic(self.out / CHECKPOINT, json.dumps(data) + "\n")

    def champion(self) -> tuple[Program, Generation]:
        """The best of the last generation (the elite line), with its statistics."""
        last = self.history[-1]
        return Program.parse(last.best_program), last

    def trial(self, g: int) -> tuple[Program, np.ndarray, np.random.SeedSequence]:
        """Generation g's best with the start pose and life seed it was evaluated with, so it
        can be re-lived exactly."""
        row = self.history[g]
        pose, seeds = generation_trials(self.settings, self.arena, g)
        return Program.parse(row.best_program), pose, seeds[row.best_index]

    def replay(self, g: int) -> Results:
        prog, pose, seed = self.trial(g)
        return evaluate([prog], self.detectors, self.life, pose, [seed], record=(0,))


_TYPE = {"int": {"type": "integer"}, "float": {"type": "number"}, "str": {"type": "string"},
         "bool": {"type": "boolean"}}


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
    try:
        _CHECK(data)
    except Mismatch as e:
        raise InputError(path, e.problem, e.path or None) from None
    if data["next_generation"] != len(data["history"]):
        raise InputError(path, f"{len(data['history'])} generations in the history",
                         "next_generation")
    return data


def _saved_settings(data: dict, path: Path) -> Settings:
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
    saved = _saved_settings(data, path)
    wrong = [f"--{k.replace('_', '-')} {v} (the run has {getattr(saved, k)})"
             for k, v in given.items() if k != "generations" and getattr(saved, k) != v]
    if arena is not None and load_arena(arena).describe() != data["arena"]:
        wrong.append(f"--arena {arena} (the run has arena {data['arena'].get('name')!r})")
    if perceptrons is not None and load_detectors(perceptrons).to_json() != data["detectors"]:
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


def assess(programs: list[Program], detectors: Detectors, arena: Arena, steps: int,
           seed: int, trials: int = 20, period_s: float = 0.1, executor=None,
           workers: int = 1, task: str = "lamps") -> dict[str, np.ndarray]:
    """The task's count (``hits``) and collisions (programs, trials) on held-out start poses and
    seeds."""
    life = Life(arena, steps, period_s, task=task)
    hits = np.zeros((len(programs), trials), int)
    cols = np.zeros((len(programs), trials), int)
    for k, (pose, ss) in enumerate(held_out_trials(seed, arena, trials)):
        res = evaluate_population(programs, detectors, life, pose, [ss] * len(programs),
                                  executor, workers)
        hits[:, k], cols[:, k] = res.hits, res.collisions
    return {"hits": hits, "collisions": cols}
