"""How good is a program? Mean hits and collisions on held-out start poses and seeds, beside
random programs of the same language (the quality check of an evolved champion)."""

from __future__ import annotations

import numpy as np

from ..control.program import ramped_half_and_half
from ..seeding import rng
from ..tasks import TASKS
from .executors import local_pool
from .loop import assess

RANDOM_STREAM = 1_000_002


def assessment(programs, names, detectors, arena, steps: int, seed: int, trials: int = 20,
               n_random: int = 100, workers: int = 1, task: str = "lamps") -> dict:
    rand = ramped_half_and_half(rng(np.random.SeedSequence(seed), RANDOM_STREAM), n_random) if n_random else []
    pool = local_pool(workers) if workers > 1 else None
    try:
        r = assess(list(programs) + rand, detectors, arena, steps, seed, trials,
                   executor=pool, workers=workers, task=task)
    finally:
        if pool:
            pool.shutdown()
    rows = [{"name": name, "program": str(p), "mean_hits": float(r["hits"][i].mean()),
             "mean_collisions": float(r["collisions"][i].mean()),
             "hits": r["hits"][i].tolist(), "collisions": r["collisions"][i].tolist()}
            for i, (name, p) in enumerate(zip(names, programs))]
    if rand:
        k = len(programs)
        rows.append({"name": f"{n_random} random programs", "program": None,
                     "mean_hits": float(r["hits"][k:].mean()),
                     "mean_collisions": float(r["collisions"][k:].mean()),
                     "best_random_mean_hits": float(r["hits"][k:].mean(axis=1).max())})
    return {"arena": arena.name, "task": task, "score": TASKS[task].score_name, "steps": steps,
            "trials": trials, "seed": seed, "rows": rows}


def assessment_text(result: dict) -> str:
    lines = [f"{result['trials']} held-out trials of {result['steps']} steps in {result['arena']} "
             f"(seed {result['seed']})", f"{'program':<40} {'mean ' + result['score']:>10} {'mean collisions':>16}"]
    for row in result["rows"]:
        name = row["name"] if len(row["name"]) <= 40 else "..." + row["name"][-37:]
        lines.append(f"{name:<40} {row['mean_hits']:>10.2f} {row['mean_collisions']:>16.2f}")
    return "\n".join(lines)
