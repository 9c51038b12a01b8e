"""``khepera-s2r evolve``: run or resume an evolution with a progress bar and leave its results
in a folder: champion.json, history.csv, fitness.png, hits_collisions.png, trajectory.png,
evolution.mcap and checkpoint.json.

Killed at any moment (``kill -9`` included), a run resumes and ends where it would have ended:
every file is written to a hidden temporary beside it, synced and renamed over it, so each holds
its old content or its new one; the checkpoint is written before a generation's other files and
at the start; everything else is rebuilt from it on resume; stale temporaries are removed."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..control.perceptron import Detectors
from ..control.program import CONDITIONS
from ..errors import InputError
from ..evolve.checkpoint import CHECKPOINT
from ..evolve.executors import dask_executor, local_pool
from ..evolve.lives import REFERENCE, assess
from ..evolve.loop import Evolution
from ..evolve.settings import Settings
from ..files import TEMPORARY, claim_folder, replacing, write_atomic
from ..logbook.writer import LogWriter
from ..sim.arena import Arena
from ..tasks import TASKS

HISTORY_FIELDS = ["generation", "best_fitness", "mean_fitness", "median_fitness", "mean_score",
                  "best_score", "mean_collisions", "seconds"]
HELD_OUT_TRIALS = 20


def run(settings: Settings, arena: Arena, detectors: Detectors, out: Path, workers: int = 1,
        scheduler: str | None = None, resume: bool = False, progress: bool = True,
        between=None, live=None) -> dict:
    """``between(evo)``, if given, is called after each generation (the benchmark lives its anchor
    there). ``live``: a ``live.Live`` server that gets each generation as it ends, at the log
    time evolution.mcap gives it, then the champion's replay as the log is written."""
    out = Path(out)
    evo = Evolution(settings, arena, detectors, out)
    if resume:
        evo.resume()
    else:
        claim_folder(out)
        if (out / CHECKPOINT).exists():
            raise InputError(out, f"already holds an evolution; resume it with --resume {out} "
                                  "or choose another --out")
        if out.exists() and any(not p.match(TEMPORARY) for p in out.iterdir()):
            raise InputError(out, "exists and is not empty; choose a new or empty --out folder")
        out.mkdir(parents=True, exist_ok=True)
        evo.start()
    for stale in out.glob(TEMPORARY):   # left by a run killed while writing
        stale.unlink(missing_ok=True)
    evo.checkpoint()      # from here on the folder can be resumed (with these generations)
    _write_history(evo, out)
    client = None
    if scheduler:
        client, evo.executor, evo.workers = dask_executor(scheduler)
    elif workers > 1:
        evo.executor, evo.workers = local_pool(workers), workers
    bar = _progress(settings, evo, progress)
    score = TASKS[settings.task].score_name
    watch = LogWriter(None, "evolve", tee=live) if live else None
    shown = 0
    try:
        while True:
            for t, gen in list(_generations(evo))[shown:] if watch else ():
                watch.write_generation(t, gen)
            shown = len(evo.history)
            if evo.done():
                break
            row = evo.step()
            _write_history(evo, out)
            if between is not None:
                between(evo)
            bar.update(1)
            bar.set_postfix_str(f"best {row.best_fitness:.3f} mean {row.mean_fitness:.3f} "
                                f"{score} {row.mean_score:.1f}/{row.best_score}")
        bar.close()
        return finish(evo, out, live)
    finally:
        bar.close()
        if client is not None:
            client.close()
        elif evo.executor is not None:
            evo.executor.shutdown()


def _progress(settings, evo, enabled):
    from ..progress import progress_bar
    return progress_bar(total=settings.generations, initial=evo.generation, unit="gen", disable=not enabled,
                desc="evolve", dynamic_ncols=True)


def _write_history(evo: Evolution, out: Path) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, HISTORY_FIELDS, extrasaction="ignore", lineterminator="\n")
    score = TASKS[evo.settings.task].score_name   # the columns say what the score counts
    buf.write(",".join(k.replace("score", score) for k in HISTORY_FIELDS) + "\n")
    for row in evo.history:
        w.writerow(asdict(row))
    write_atomic(out / "history.csv", buf.getvalue())


def finish(evo: Evolution, out: Path, live=None) -> dict:
    """Champion file, pictures and the evolution log, from a finished evolution."""
    s = evo.settings
    champ, det, last = evo.champion()
    validation = None
    if s.vary != "none" or s.validate_dynamic:   # chosen on validation lives, tested on a third set
        champ, det, validation = evo.select()
    held = assess([champ], det, evo.arena, s.steps, s.seed, HELD_OUT_TRIALS,
                  s.period_s, evo.executor, evo.workers, vary=s.vary, task=s.task,
                  envelope=s.envelope, collision_price=s.collision_price)
    score = TASKS[s.task].score_name
    champion = {
        "format": "khepera-s2r.champion", "version": __version__, "program": str(champ),
        "depth": champ.depth, "size": champ.size,
        "fitness": last.best_fitness, "generation": last.generation, "settings": asdict(s), "arena": evo.arena.describe(),
        "perceptrons": (coevolved(evo, det) if evo.coevolves else det).to_json(),
        "task": s.task,
        "held_out": {"trials": HELD_OUT_TRIALS, f"mean_{score}": float(held["score"].mean()),
                     "mean_collisions": float(held["collisions"].mean())},
    }
    if validation is None:
        res = evo.replay(len(evo.history) - 1)   # its life in the last generation, re-lived
        champion[score], champion["collisions"] = int(res.score[0]), int(res.collisions[0])
    else:   # fitness, hits and collisions: its mean over the validation lives
        champion.update({"fitness": validation["fitness"], score: validation[f"mean_{score}"],
                         "collisions": validation["mean_collisions"], "validation": validation})
    if s.varies("lamps"):
        champion["held_out"]["layouts"] = "random lamps in the open (test set)"
    if s.varies("robot"):
        champion["held_out"]["robots"] = "each life's own, drawn from the envelope in settings"
    write_atomic(out / "champion.json", json.dumps(champion, indent=1) + "\n")
    _plots(evo, out)
    _log(evo, out, live)
    return champion


def coevolved(evo: Evolution, det: Detectors) -> Detectors:
    """The champion's own perceptrons, as a perceptron file has them: the trained ones' training,
    this run's provenance, and the dark room's statistics (``reference``) remade for these
    weights, which a room calibration measures against."""
    from ..seeding import child
    from .train import ambient_reference

    base = evo.detectors
    meta = {k: v for k, v in base.meta.items() if k not in ("reference", "calibration")}
    changed = [name for name, a, b, u, v in zip(CONDITIONS, base.weights, det.weights,
                                                base.thresholds, det.thresholds)
               if not (np.array_equal(a, b) and u == v)]
    meta["coevolved"] = {"seed": evo.settings.seed, "generations": len(evo.history),
                         "arena": evo.arena.name, "changed": changed}
    reference = ambient_reference(det, evo.arena, child(np.random.SeedSequence(evo.settings.seed),
                                                        REFERENCE))
    return replace(det, meta=meta | {"reference": reference, "calibration": None})


def _plots(evo: Evolution, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import draw_arena

    h = evo.history
    gen = [r.generation for r in h]

    def curves(name: str, title: str, ylabel: str, series: dict) -> None:
        fig, ax = plt.subplots(figsize=(7, 4))
        for label, key in series.items():
            ax.plot(gen, [getattr(r, key) for r in h], label=label)
        ax.set(xlabel="generation", ylabel=ylabel, title=title)
        ax.legend()
        fig.tight_layout()
        with replacing(out / name) as tmp:
            fig.savefig(tmp, dpi=100)
        plt.close(fig)

    curves("fitness.png", "Fitness per generation", "fitness (lower is better)",
           {"best": "best_fitness", "mean": "mean_fitness"})
    score = TASKS[evo.settings.task].score_name
    curves("hits_collisions.png", f"{score.capitalize()} and collisions per generation", "per life",
           {f"mean {score}": "mean_score", f"best {score}": "best_score",
            "mean collisions": "mean_collisions"})

    picks = sorted({0, len(h) // 2, len(h) - 1})
    fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 4.4), squeeze=False)
    for ax, g in zip(axes[0], picks):
        res = evo.replay(g)
        path = res.paths[0]
        draw_arena(ax, evo.room(g).describe())   # the lamp layout this life saw
        ax.plot(path[:, 0], path[:, 1], lw=0.8, label="path")
        ax.plot(*path[0, :2], "o", color="green", label="start")
        ax.plot(*path[-1, :2], "s", color="red", label="end")
        ax.set_aspect("equal")
        ax.set_title(f"generation {g}: {int(res.score[0])} {score}, {int(res.collisions[0])} collisions",
                     fontsize=9)
    fig.suptitle("Best of the first, a middle and the last generation")
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=9,
               frameon=False)
    with replacing(out / "trajectory.png") as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _generations(evo: Evolution):
    """(log time, record) of each generation: the time the evolution has taken."""
    t = 0
    for row in evo.history:
        t += int(row.seconds * 1e9) + 1
        yield t, {k: getattr(row, k) for k in HISTORY_FIELDS}


def _log(evo: Evolution, out: Path, live=None) -> None:
    """evolution.mcap: per-generation statistics, then a replay of the champion's life (teed to
    ``live``, which was shown the generations as they ended)."""
    from .simulate import simulate

    path = out / "evolution.mcap"
    prog, det, pose, seed = evo.trial(len(evo.history) - 1)
    meta = {"program": str(prog), "settings": asdict(evo.settings), "arena": evo.arena.name,
            "perceptrons": evo.detectors.meta.get("training", {}), "seed": evo.settings.seed}
    with replacing(path) as tmp, LogWriter(tmp, "evolve", meta, overwrite=True) as log:
        t = 0
        for t, gen in _generations(evo):
            log.write_generation(t, gen)
        if live:
            log.tee(live)
        # the replay's clock starts after the evolution's
        simulate(prog, det, evo.room(len(evo.history) - 1), pose, seed, evo.settings.steps,
                 evo.settings.period_s, log=log, t0_ns=t, task=evo.settings.task)
