"""How good is a program, and how does it do it? Mean hits and collisions on held-out trials
(the fixed arena, or new lamp layouts in the open), beside random programs of the same language;
the same programs with their target or obstacle detectors silenced (the ablation that tells a
light seeker from a wall follower); the median time to the first hit and the distance to the
nearest lamp over time (the paper's Figure 8), both from starts at least FAR_START_M from every lamp."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control.perceptron import PerRobot
from ..control.variation import ramped_half_and_half
from ..hardware.linetime import KHEPERA_BAUDS, plan_step
from ..files import save_figures
from ..seeding import rng
from ..tasks import TASKS
from .executors import local_pool
from .lives import OPEN_START_M, assess
from .settings import varies

RANDOM_STREAM = 1_000_002
FAR_START_M = OPEN_START_M
TRANSFER_BAUD = KHEPERA_BAUDS[0]   # the slowest link a Khepera is set to: the longest period


def _first_hit_s(first_hit: np.ndarray, far: np.ndarray, period_s: float) -> float | None:
    """Median seconds to the first lamp hit over the far starts (a life without a hit counts as
    never); None when there is no far start, or the task hits no lamps."""
    if not far.any() or first_hit is None:
        return None
    t = np.where(first_hit[far] >= 0, first_hit[far] * period_s, np.inf)
    return float(np.median(t))


def assessment(programs, names, detectors, arena, steps: int, seed: int, trials: int = 20,
               n_random: int = 100, workers: int = 1, vary: str = "none",
               silence: tuple[str, ...] = (), period_s: float = 0.1, task: str = "lamps",
               mode: str = "kinematic", envelope=None, own=None) -> dict:
    """``own``: each program's detectors (a champion's carried ones), else ``detectors``, which
    the random programs always have."""
    rand = ramped_half_and_half(rng(np.random.SeedSequence(seed), RANDOM_STREAM), n_random) if n_random else []
    pool = local_pool(workers) if workers > 1 else None
    own = list(own) if own is not None else [detectors] * len(programs)
    variants = [(None, own + [detectors] * len(rand))] + [
        (kind, [d.silenced(kind) for d in own]) for kind in silence]
    curves = {}
    rows = []
    score = TASKS[task].score_name   # rows name the task's count by its own name: hits, cells
    try:
        r = None
        for kind, dets in variants:
            suffix = f" ({kind} silenced)" if kind else ""
            progs = list(programs) + (rand if not suffix else [])
            r = assess(progs, PerRobot.of(dets), arena, steps, seed, trials, period_s, pool,
                       workers, vary=vary, track=True, task=task, mode=mode, envelope=envelope)
            far = r["start_distance"] >= FAR_START_M
            for i, (name, p) in enumerate(zip(names, programs)):
                rows.append({"name": name + suffix, "program": str(p), "silenced": kind,
                             f"mean_{score}": float(r["score"][i].mean()),
                             "mean_collisions": float(r["collisions"][i].mean()),
                             "median_first_hit_s": _first_hit_s(None if r["first_hit"] is None
                                                                 else r["first_hit"][i], far, period_s),
                             score: r["score"][i].tolist(), "collisions": r["collisions"][i].tolist()})
                if far.any():
                    curves[name + suffix] = r["distance"][i, far].mean(axis=0)
            if not suffix and rand:
                k = len(programs)
                random_row = {"name": f"{n_random} random programs", "program": None, "silenced": None,
                              f"mean_{score}": float(r["score"][k:].mean()),
                              "mean_collisions": float(r["collisions"][k:].mean()),
                              "median_first_hit_s": _first_hit_s(None if r["first_hit"] is None
                                                                 else r["first_hit"][k:].ravel(),
                                                                 np.tile(far, n_random), period_s),
                              f"best_random_mean_{score}": float(r["score"][k:].mean(axis=1).max())}
                if far.any():
                    curves[random_row["name"]] = r["distance"][k:, far].mean(axis=(0, 1))
        if rand:
            rows.append(random_row)
    finally:
        if pool:
            pool.shutdown()
    far_starts = int((r["start_distance"] >= FAR_START_M).sum())
    return {"arena": arena.name, "task": task, "score": score,
            "layouts": "random lamps in the open" if varies(vary, "lamps") else "fixed",
            "robots": _robots(envelope),
            "steps": steps, "trials": trials, "seed": seed, "far_starts": far_starts, "rows": rows,
            "distance_curves": {k: v.round(4).tolist() for k, v in curves.items()}, "period_s": period_s,
            "mode": mode}


def _robots(envelope) -> str:
    return "the profile's" if envelope is None else "each life's own, from the envelope " + \
        ", ".join(f"{k} {v:g}" for k, v in envelope._asdict().items())


def _where(result: dict) -> str:
    """The arena, its layouts and its robots, as a table's heading says them."""
    where = (f"{result['arena']} with new lamp layouts in the open" if result["layouts"] != "fixed"
             else result["arena"])
    return where + ("" if result.get("robots", "the profile's") == "the profile's"
                    else ", every life a robot of its own from the envelope")


def assessment_text(result: dict) -> str:
    where = _where(result)
    how = "" if result["mode"] == "kinematic" and result["period_s"] == 0.1 else \
        f", {result['mode']} mode at {result['period_s']:g} s"
    lines = [f"{result['trials']} held-out trials of {result['steps']} steps in {where} "
             f"(seed {result['seed']}{how}); first hit over the {result['far_starts']} starts "
             f">= {FAR_START_M:.1f} m from every lamp",
             f"{'program':<48} {'mean ' + result['score']:>10} {'mean collisions':>16} {'median first hit':>17}"]
    for row in result["rows"]:
        name = row["name"] if len(row["name"]) <= 48 else "..." + row["name"][-45:]
        t = row["median_first_hit_s"]
        first = "-" if t is None else ("never" if not np.isfinite(t) else f"{t:.1f} s")
        lines.append(f"{name:<48} {row['mean_' + result['score']]:>10.2f} {row['mean_collisions']:>16.2f} "
                     f"{first:>17}")
    return "\n".join(lines)


def transfer(programs, names, detectors, arena, steps: int, seed: int, trials: int = 20,
             workers: int = 1, vary: str = "none", period_s: float = 0.1,
             task: str = "lamps", envelope=None, own=None) -> dict:
    """The same held-out lives (starts, seeds, layouts) in three worlds: the kinematic mode at
    ``period_s`` (what evolution sees), the dynamic mode at ``period_s``, and the kinematic mode
    at the period the deploy plan runs at the slowest baud, for the same seconds of life (fewer
    steps); with an ``envelope`` (--vary robot) a fourth, the kinematic mode with every life on a
    robot of its own. No random programs: hundreds of dynamic lives would cost minutes."""
    seconds = steps * period_s
    plan = plan_step(period_s, TRANSFER_BAUD, seconds)
    slow_steps = max(1, round(seconds / plan.period_s))
    worlds = {"kinematic": ("kinematic", period_s, steps, None),
              "dynamic": ("dynamic", period_s, steps, None),
              "deploy_period": ("kinematic", plan.period_s, slow_steps, None)}
    if envelope is not None:   # the kinematic world again, every life on a robot of its own
        worlds["robots"] = ("kinematic", period_s, steps, envelope)
    runs = {key: assessment(programs, names, detectors, arena, n, seed, trials, 0, workers, vary,
                            period_s=p, task=task, mode=mode, envelope=env, own=own)
            for key, (mode, p, n, env) in worlds.items()}
    score = TASKS[task].score_name
    rows = []
    for i, (name, prog) in enumerate(zip(names, programs)):
        row = {"name": name, "program": str(prog)}
        base = runs["kinematic"]["rows"][i]
        for key, run in runs.items():
            r = run["rows"][i]
            row[key] = {k: r[k] for k in (f"mean_{score}", "mean_collisions", score, "collisions")}
            if key != "kinematic":
                row[key] |= {f"{k}_ratio": None if not base[f"mean_{k}"] else
                             r[f"mean_{k}"] / base[f"mean_{k}"] for k in (score, "collisions")}
        rows.append(row)
    return {"arena": arena.name, "task": task, "score": score,
            "layouts": runs["kinematic"]["layouts"], "trials": trials, "seed": seed, "seconds": seconds,
            "worlds": {k: {"mode": m, "period_s": p, "steps": n, "robots": _robots(env)}
                       for k, (m, p, n, env) in worlds.items()},
            "deploy_baud": TRANSFER_BAUD, "rows": rows}


def transfer_text(result: dict) -> str:
    w, score = result["worlds"], result["score"]
    short = score[:5]   # a column's width: "hits", "cells"
    where = _where(result)
    heads = [f"dynamic {w['dynamic']['period_s']:g} s",
             f"{w['deploy_period']['period_s']:g} s, {result['deploy_baud']}-baud plan"]
    others = ["dynamic", "deploy_period"] + (["robots"] if "robots" in w else [])
    if "robots" in w:
        heads.append("robots from the envelope")
    pct = lambda v: "-" if v is None else f"{v:.0%}"   # noqa: E731
    lines = [f"{result['trials']} held-out lives of {result['seconds']:g} s in {where} (seed "
             f"{result['seed']}), the same lives in each world; {w['deploy_period']['steps']} steps "
             f"at {w['deploy_period']['period_s']:g} s; ratios to kinematic",
             (f"{'':<36} {'kinematic ' + format(w['kinematic']['period_s'], 'g') + ' s':^14} |"
              + "".join(f"{h:^26} |" for h in heads))[:-2].rstrip(),
             (f"{'program':<36} {short:>7}{'coll':>7} |"
              + f"{short:>7}{'coll':>7}{short + '%':>6}{'coll%':>6} |" * len(heads))[:-2]]
    for row in result["rows"]:
        name = row["name"] if len(row["name"]) <= 36 else "..." + row["name"][-33:]
        k = row["kinematic"]
        line = f"{name:<36} {k['mean_' + score]:>7.2f}{k['mean_collisions']:>7.2f} |"
        for c in (row[key] for key in others):
            line += (f"{c['mean_' + score]:>7.2f}{c['mean_collisions']:>7.2f}"
                     f"{pct(c[score + '_ratio']):>6}{pct(c['collisions_ratio']):>6} |")
        lines.append(line[:-2])
    return "\n".join(lines)


def distance_plot(result: dict, out_dir: str | Path, force: bool = False) -> list[str]:
    """The paper's Figure 8: distance to the nearest lamp over time, mean over the far starts."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    curves = result["distance_curves"]
    rows = result["rows"]
    # One panel per variant (as given, then each silenced kind), the same program in the same
    # colour and line style in each, the random programs' mean in grey in every panel for scale;
    # the legend below the panels, where it covers no curve.
    kinds = [None] + list(dict.fromkeys(r["silenced"] for r in rows if r["silenced"]))
    names = [r["name"] for r in rows if r["silenced"] is None and r["program"] is not None]
    randoms = [r["name"] for r in rows if r["program"] is None and r["name"] in curves]
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.6 * len(kinds) + 1.4, 4.2), sharey=True,
                             squeeze=False)
    styles = ("-", "--", "-.", ":")

    def short(name: str) -> str:
        return f"{Path(name).parent.name}/{Path(name).stem}" if "/" in name else name

    for ax, kind in zip(axes[0], kinds):
        suffix = f" ({kind} silenced)" if kind else ""
        drawn = [(i, name, curves[name + suffix]) for i, name in enumerate(names)
                 if name + suffix in curves]
        for i, name, curve in drawn:
            ax.plot(np.arange(len(curve)) * result["period_s"], curve, lw=1.4,
                    color=f"C{i % 10}", ls=styles[i % 4], label=short(name))
        same = [f"{short(a)} and {short(b)}" for k, (_, a, ca) in enumerate(drawn)
                for _, b, cb in drawn[k + 1:] if np.allclose(ca, cb, atol=1e-4)]
        for name in randoms:
            curve = curves[name]
            ax.plot(np.arange(len(curve)) * result["period_s"], curve, lw=1, color="gray",
                    label=name)
        ax.set(xlabel="time (s)", ylim=(0, None))
        # a line hidden under another one is named in the title
        ax.set_title("\n".join(["as given" if kind is None else f"{kind} detectors silenced"]
                               + [f"({pair} coincide)" for pair in same]), fontsize=10)
        if not curves:
            ax.text(0.5, 0.5, f"no start >= {FAR_START_M:.1f} m from every lamp", ha="center",
                    transform=ax.transAxes)
    axes[0][0].set_ylabel("distance to the nearest lamp (m)")
    layouts = "new layouts" if result["layouts"] != "fixed" else "fixed"
    fig.suptitle(f"Mean over {result['far_starts']} starts >= {FAR_START_M:.1f} m from every lamp "
                 f"({result['arena']}, {layouts})", fontsize=10)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.tight_layout(rect=(0, 0.02 + 0.05 * -(-len(labels) // 4), 1, 1))
    if labels:
        fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8,
                   frameon=False)
    return save_figures([(fig, out / "distance.png")], force)
