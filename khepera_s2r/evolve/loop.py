"""The generational loop with the paper's parameters, checkpointed after every generation.

Every random draw is named by (generation, purpose, individual) under the run's seed (see
``seeding``), so a resumed run, or one spread over any number of workers, ends exactly where an
uninterrupted single-core run does.
"""

from __future__ import annotations

import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from ..control.perceptron import Detectors, PerRobot
from ..control.program import Program
from ..control.variation import crossover, mutate, ramped_half_and_half
from ..errors import InputError
from ..seeding import rng
from ..sim.arena import Arena
from ..tasks import TASKS
from .checkpoint import CHECKPOINT, Generation, read_checkpoint, saved_settings, write_checkpoint
from .executors import evaluate_population, expected_costs
from .fitness import Life, Results, evaluate
from .function_set import breed_sets, sets_from_json, sets_json
from .lives import INIT, OPS, VALIDATION_TRIALS, assess, generation_lives, validation_lives
from .settings import Settings

# Champion selection: the distinct best programs of the last SELECT_FROM generations and the top of
# the final ranking, at most CANDIDATES, scored on VALIDATION_TRIALS validation lives; with
# --validate-dynamic the best SHORTLIST of them are lived again in the dynamic mode, where a life
# costs over a hundred kinematic ones (all ten on four lives added two thirds of the default
# run's time, measured once; the best three, a quarter).
SELECT_FROM, CANDIDATES, SHORTLIST = 10, 10, 3


def next_generation(ranked: list[Program], settings: Settings, g: int,
                    lineage: list[tuple[int, int]] | None = None) -> list[Program]:
    """Elitism, then the best ``keep`` fraction as parents drawn uniformly for reproduction,
    subtree crossover and subtree mutation; ``lineage``, when given, gets each child's parents
    (their indices in ``ranked``): the first, and a crossover's other one or -1."""
    r = rng(np.random.SeedSequence(settings.seed), g, OPS)
    parents = ranked[:max(1, int(round(settings.keep * len(ranked))))]
    out, first = [ranked[0]], [(0, -1)]
    probs = np.array([settings.reproduction, settings.crossover, settings.mutation])
    while len(out) < settings.population:
        op = r.choice(3, p=probs)
        ia = r.integers(len(parents))
        a = parents[ia]
        if op == 0:
            out.append(a)
            first.append((int(ia), -1))
        elif op == 1:
            ib = r.integers(len(parents))
            out.extend(crossover(a, parents[ib], r, settings.max_depth))
            first += [(int(ia), int(ib)), (int(ib), int(ia))]   # the second: b's tree, a piece of a's
        else:
            out.append(mutate(a, r, settings.max_depth))
            first.append((int(ia), -1))
    if lineage is not None:
        lineage[:] = first[:settings.population]
    return out[:settings.population]

class Evolution:
    """Runs (or resumes) an evolution in ``out``; ``on_generation`` is told of each one."""

    def __init__(self, settings: Settings, arena: Arena, detectors: Detectors, out: Path,
                 executor=None, workers: int = 1):
        self.settings, self.arena, self.detectors = settings, arena, detectors
        self.out, self.executor, self.workers = Path(out), executor, workers
        self.history: list[Generation] = []
        self.population: list[Program] = []
        # each individual's perceptrons (all the trained ones unless co-evolved), and each
        # generation's best's
        self.sets: list[Detectors] = []
        self.elites: list[Detectors] = []
        self.generation = 0
        self.last: tuple[list[Program], Results] | None = None
        self.costs: np.ndarray | None = None   # each program's expected cost (``parts``)

    def start(self) -> None:
        s = self.settings
        init = rng(np.random.SeedSequence(s.seed), INIT)
        self.population = ramped_half_and_half(init, s.population, s.init_min_depth, s.init_max_depth)
        self.sets = [self.detectors] * s.population
        self.generation = 0

    def resume(self) -> None:
        """Population, history and generation from the checkpoint, which must have been written
        with these settings (``generations`` aside: a run may be extended or cut short)."""
        path, s = self.out / CHECKPOINT, self.settings
        data = read_checkpoint(self.out)
        saved = replace(saved_settings(data, path), generations=self.settings.generations)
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
        if self.coevolves:
            for key, n in (("function_sets", s.population), ("elite_sets", len(self.history))):
                if key not in data:
                    raise InputError(path, "missing", key)
            self.sets = sets_from_json(data["function_sets"], self.detectors,
                                       f"{path}: function_sets", s.population)
            self.elites = sets_from_json(data["elite_sets"], self.detectors, f"{path}: elite_sets",
                                         len(self.history))
        else:
            self.sets = [self.detectors] * s.population
            self.elites = [self.detectors] * len(self.history)
        if self.generation > self.settings.generations:
            raise InputError(f"--generations {self.settings.generations}",
                             f"the run in {self.out} has already done {self.generation}")

    @property
    def coevolves(self) -> bool:
        return self.settings.function_set == "coevolve"

    def done(self) -> bool:
        return self.generation >= self.settings.generations

    def step(self) -> Generation:
        """Evaluate the current generation, record it, breed the next, checkpoint."""
        g, s = self.generation, self.settings
        t0 = time.perf_counter()
        res = self.evaluate_generation(g)
        order = np.argsort(res.fitness, kind="stable")
        ranked = [self.population[i] for i in order]
        row = Generation.of(g, res, self.population, time.perf_counter() - t0)
        self.history.append(row)
        self.elites.append(self.sets[row.best_index])
        self.last = (self.population, res)
        # bred even after the last generation, so a finished run can be extended exactly
        lineage: list[tuple[int, int]] = []
        self.population = next_generation(ranked, s, g, lineage)
        self.sets = (breed_sets([self.sets[i] for i in order], lineage, s.seed, g) if self.coevolves
                     else [self.detectors] * s.population)
        # a child is expected to cost what its first parent cost: the workers' shares by it
        self.costs = expected_costs(res.ray_cost, s.steps)[order][[a for a, _ in lineage]]
        self.generation = g + 1
        self.checkpoint()
        return row

    def evaluate_generation(self, g: int) -> Results:
        """The population's results over generation g's trials (their mean when several)."""
        s = self.settings
        parts = [evaluate_population(self.population, PerRobot.of(self.sets),
                                     Life(room, s.steps, s.period_s, task=s.task, envelope=s.envelope,
                                          collision_price=s.collision_price),
                                     pose, seeds, self.executor, self.workers, costs=self.costs)
                 for room, pose, seeds in generation_lives(s, self.arena, g)]
        if len(parts) == 1:
            return parts[0]
        return Results(*(np.mean([getattr(r, k) for r in parts], axis=0)
                         for k in ("score", "collisions", "fitness")),
                       ray_cost=np.mean([r.ray_cost for r in parts], axis=0))

    def checkpoint(self) -> None:
        extra = {"function_sets": sets_json(self.sets),
                 "elite_sets": sets_json(self.elites)} if self.coevolves else {}
        write_checkpoint(self.out, self.settings, self.arena, self.detectors, self.generation,
                         self.population, self.history, extra)

    def champion(self) -> tuple[Program, Detectors, Generation]:
        """The best of the last generation (the elite line), its perceptrons, its statistics."""
        last = self.history[-1]
        return Program.parse(last.best_program), self.elites[-1], last

    def candidates(self) -> list[tuple[Program, Detectors]]:
        """Distinct individuals (program and perceptrons) for champion selection: the best of
        the last SELECT_FROM generations (newest first), then the final ranking, at most
        CANDIDATES."""
        out, seen = [], set()
        recent = zip(reversed(self.history[-SELECT_FROM:]), reversed(self.elites[-SELECT_FROM:]))
        pool = [(Program.parse(r.best_program), d) for r, d in recent]
        for p, d in pool + list(zip(self.population, self.sets)):
            if (p, d.key()) not in seen:
                seen.add((p, d.key()))
                out.append((p, d))
        return out[:CANDIDATES]

    def select(self) -> tuple[Program, Detectors, dict]:
        """The candidate with the best mean fitness on the validation lives (new lamp layouts with
        --vary lamps, each life's own robot with --vary robot), and its scores. With
        ``validate_dynamic`` the best SHORTLIST are lived again in the dynamic mode on the first
        of those lives, and the champion is the one of them with the best mean over all."""
        s = self.settings
        cands, sets = zip(*self.candidates())
        cands = list(cands)
        lives = validation_lives(s.seed, self.arena, layouts=s.varies("lamps"))
        val = assess(cands, PerRobot.of(sets), self.arena, s.steps, s.seed, VALIDATION_TRIALS,
                     s.period_s, self.executor, self.workers, task=s.task, lives=lives,
                     envelope=s.envelope, collision_price=s.collision_price)
        f = val["fitness"].mean(axis=1)   # each candidate's mean of the task's own fitness
        score = TASKS[s.task].score_name
        dyn = {}
        if s.validate_dynamic:   # the short list again in the other physics, in the same mean
            short = np.argsort(f, kind="stable")[:SHORTLIST]
            d = assess([cands[k] for k in short], PerRobot.of(sets[k] for k in short), self.arena,
                       s.steps, s.seed, s.validate_dynamic, s.period_s, self.executor,
                       self.workers, task=s.task, lives=lives[:s.validate_dynamic], mode="dynamic",
                       envelope=s.envelope, collision_price=s.collision_price)
            both = np.concatenate([val["fitness"][short], d["fitness"]], axis=1).mean(axis=1)
            i = int(np.argsort(both, kind="stable")[0])
            b, fit = int(short[i]), float(both[i])
            dyn = {"dynamic_trials": s.validate_dynamic, "shortlist": short.tolist(),
                   f"dynamic_mean_{score}": float(d["score"][i].mean()),
                   "dynamic_mean_collisions": float(d["collisions"][i].mean()),
                   f"shortlist_dynamic_mean_{score}": d["score"].mean(axis=1).round(3).tolist()}
        else:
            b = int(np.argsort(f, kind="stable")[0])
            fit = float(f[b])
        return cands[b], sets[b], {
            "trials": VALIDATION_TRIALS, "candidates": len(cands), "fitness": fit,
            f"mean_{score}": float(val["score"][b].mean()),
            "mean_collisions": float(val["collisions"][b].mean()),
            f"candidate_mean_{score}": val["score"].mean(axis=1).round(3).tolist(), **dyn}

    def room(self, g: int) -> Arena:
        """The arena (lamp layout) of generation g's first trial."""
        return generation_lives(self.settings, self.arena, g)[0][0]

    def trial(self, g: int) -> tuple[Program, Detectors, np.ndarray, np.random.SeedSequence]:
        """Generation g's best and its perceptrons, with the start pose and life seed it was
        evaluated with, so it can be re-lived exactly."""
        row = self.history[g]
        _, pose, seeds = generation_lives(self.settings, self.arena, g)[0]
        return Program.parse(row.best_program), self.elites[g], pose, seeds[row.best_index]

    def replay(self, g: int) -> Results:
        prog, det, pose, seed = self.trial(g)
        s = self.settings
        life = Life(self.room(g), s.steps, s.period_s, task=s.task, envelope=s.envelope,
                    collision_price=s.collision_price)
        return evaluate([prog], det, life, pose, [seed], record=(0,))
