"""The review's PNG plots: sensor traces and wheel commands, the distance to the lamp (the paper's
Figure 8), the trajectory (Figure 7), fitness per generation; and the arena from above
(``draw_arena``, ``arena_png``), which evolve's pictures and the camera's film share."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..files import claim_folder, save_figures
from ..logbook.messages import box_corners
from ..logbook.reader import Log
from ..logbook.schemas import STEP_ACTIONS
from ..robot import profile
from ..tasks import TASKS
from .summary import poses


def _times(log: Log) -> np.ndarray:
    t = np.array([s["t_ns"] for s in log.steps], dtype=np.int64)
    return (t - t[0]) / 1e9 if len(t) else t.astype(float)


def draw_arena(ax, arena: dict | None) -> None:
    """Walls, boxes, cylinders and lamps (gold when lit) of an arena description onto
    matplotlib axes, in metres."""
    from matplotlib.patches import Circle, Polygon
    if not arena:
        return
    for kind, color in (("walls", "saddlebrown"), ("boxes", "slategray")):
        for b in arena.get(kind, []):
            ax.add_patch(Polygon(box_corners(b), closed=True, color=color))
    for c in arena.get("cylinders", []):
        ax.add_patch(Circle((c["x_m"], c["y_m"]), c["radius_m"], color="dimgray"))
    for i, lp in enumerate(arena.get("lamps", [])):
        on = lp.get("on", True)
        ax.add_patch(Circle((lp["x_m"], lp["y_m"]), max(lp.get("radius_m", 0), 0.012),
                            facecolor="gold" if on else "lightgray", edgecolor="black"))
        ax.annotate(f"L{i}", (lp["x_m"], lp["y_m"]), textcoords="offset points", xytext=(6, 6),
                    fontsize=7)


def arena_png(arena: dict, path: str | Path) -> None:
    """The arena from above, with its room lights listed, as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5))
    draw_arena(ax, arena)
    w, h = arena["size_m"]
    ax.set(xlim=(-0.05, w + 0.05), ylim=(-0.05, h + 0.05), aspect="equal", xlabel="x (m)",
           ylabel="y (m)", title=f"{arena['name']} (ambient {arena.get('ambient', 0)})")
    for li in arena.get("lights", []):
        if li["kind"] == "point":
            ax.plot(li["x_m"], li["y_m"], "x", color="orange")
            ax.annotate(f"light z={li['z_m']} m", (li["x_m"], li["y_m"]), fontsize=7)
        else:
            a = math.radians(li["heading_deg"])
            c = np.array([w / 2, h / 2])
            ax.annotate("window", c + 0.45 * np.array([math.cos(a), math.sin(a)]) * [w, h],
                        xytext=c, arrowprops={"arrowstyle": "<-", "color": "orange"}, fontsize=8)
    out: list = []
    _savefig(fig, Path(path), out)
    save_figures(out, force=True)   # the command claimed the path


def _savefig(fig, path: Path, out: list) -> None:
    fig.tight_layout()
    out.append((fig, path))


def plot_logs(logs: list[Log], names: list[str], plots_dir: str | Path,
              force: bool = False) -> list[str]:
    """Write the PNGs (none if one exists, unless ``force``); returns their paths."""
    import matplotlib
    matplotlib.use("Agg")

    out_dir = claim_folder(plots_dir)
    out: list = []
    with_steps = [(log, name) for log, name in zip(logs, names) if log.steps]
    for log, name in with_steps:
        _plot_sensors_and_commands(log, name, out_dir, out)
    _plot_distance(with_steps, out_dir, out)
    if with_steps:
        _plot_paths(with_steps, out_dir, out)
    for log, name in zip(logs, names):
        if log.generations:
            _plot_evolution(log, name, out_dir, out)
    return save_figures(out, force)


def _plot_sensors_and_commands(log: Log, name: str, out_dir: Path, out: list[str]) -> None:
    import matplotlib.pyplot as plt

    sensor_names = profile().sensor_names
    t = _times(log)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, key, title in ((axes[0], "proximity", "proximity (0..1023, higher = closer)"),
                           (axes[1], "light", "light (lower = brighter)")):
        v = np.array([s[key] for s in log.steps])
        for i in range(v.shape[1]):
            ax.plot(t, v[:, i], lw=0.8, label=sensor_names[i])
        ax.set_title(f"{name}: {title}")
    axes[0].legend(ncol=8, fontsize=7, loc="upper right")
    axes[1].set_xlabel("time (s)")
    _savefig(fig, out_dir / f"{name}_sensors.png", out)

    # one panel per wheel: drawn on one, a turn on the spot (5, -5) hides a wheel behind the other
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True,
                             gridspec_kw={"height_ratios": (1, 1, 1.4)})
    for ax, wheel, color in ((axes[0], "left", "tab:blue"), (axes[1], "right", "tab:orange")):
        ax.step(t, [s["command"][wheel] for s in log.steps], where="post", color=color)
        ax.axhline(0, color="gray", lw=0.5)
        ax.set_ylabel(f"{wheel} wheel")
    axes[0].set_title(f"{name}: wheel commands and actions")
    axes[1].sharey(axes[0])
    axes[2].scatter(t, [STEP_ACTIONS.index(s["action"]) for s in log.steps], s=4)
    axes[2].set_yticks(range(len(STEP_ACTIONS)), STEP_ACTIONS)
    axes[2].set_xlabel("time (s)")
    _savefig(fig, out_dir / f"{name}_commands.png", out)


def _plot_distance(with_steps, out_dir: Path, out: list[str]) -> None:
    """Figure 8: distance to the target over time, with the mean of several trials."""
    import matplotlib.pyplot as plt

    dist = [(name, _times(log), np.array([np.nan if s["distance_to_lamp_m"] is None
                                          else s["distance_to_lamp_m"] for s in log.steps]))
            for log, name in with_steps]
    dist = [d for d in dist if np.isfinite(d[2]).any()]
    if dist:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for name, t, d in dist:
            ax.plot(t, d, lw=1, alpha=0.7 if len(dist) > 1 else 1, label=name)
        if len(dist) > 1:
            end = min(t[-1] for _, t, _ in dist)
            grid = np.linspace(0, end, max(2, max(len(t) for _, t, _ in dist)))
            curves = np.array([np.interp(grid, t, d) for _, t, d in dist])  # gaps stay NaN
            have = np.isfinite(curves).sum(axis=0)
            mean = np.where(have > 0, np.nansum(curves, axis=0) / np.maximum(have, 1), np.nan)
            ax.plot(grid, mean, color="black", lw=2.5, label=f"mean of {len(dist)}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("distance to nearest lit lamp (m)")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
        _savefig(fig, out_dir / "distance.png", out)


def _plot_paths(with_steps, out_dir: Path, out: list[str]) -> None:
    """Figure 7: the path over the arena, one panel per log; with several, also over each other."""
    import matplotlib.pyplot as plt

    n = len(with_steps)
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 5), squeeze=False)
    for ax, (log, name) in zip(axes[0], with_steps):
        draw_arena(ax, log.scene)
        xyh, source = poses(log)
        ax.plot(xyh[:, 0], xyh[:, 1], lw=1, color="tab:blue", label=f"path ({source})")
        ok = np.flatnonzero(np.isfinite(xyh[:, 0]))
        if len(ok):
            ax.plot(*xyh[ok[0], :2], "o", color="green", label="start")
            ax.plot(*xyh[ok[-1], :2], "s", color="red", label="end")
        hits = [i for i, s in enumerate(log.steps) if s["hit"] >= 0]
        if hits:
            ax.plot(xyh[hits, 0], xyh[hits, 1], "*", ms=12, color="orange", label="hit")
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=4)
    _savefig(fig, out_dir / "trajectory.png", out)
    if n > 1:  # the paths over each other (a real run filmed and its simulation, say)
        fig, ax = plt.subplots(figsize=(6, 6))
        draw_arena(ax, with_steps[0][0].scene)
        for log, name in with_steps:
            xyh, source = poses(log)
            ax.plot(xyh[:, 0], xyh[:, 1], lw=1.2, label=f"{name} ({source})")
        ax.set(aspect="equal", title="paths", xlabel="x (m)", ylabel="y (m)")
        ax.legend(fontsize=8)
        _savefig(fig, out_dir / "paths.png", out)


def _score_name(log: Log) -> str:
    """What a generation's score counts, from the run's settings: hits, cells (a log without
    settings, or with settings that do not say, keeps the word score)."""
    try:
        task = json.loads(log.metadata.get("settings", "null"))["task"]
    except (ValueError, TypeError, KeyError):
        return "score"
    return TASKS[task].score_name if task in TASKS else "score"


def _plot_evolution(log: Log, name: str, out_dir: Path, out: list[str]) -> None:
    import matplotlib.pyplot as plt

    g = log.generations
    gen = [x["generation"] for x in g]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for key in ("best_fitness", "mean_fitness", "median_fitness"):
        axes[0].plot(gen, [x[key] for x in g], label=key.replace("_", " "))
    axes[0].set_ylabel("fitness")
    axes[0].set_title(f"{name}: evolution")
    axes[0].legend(fontsize=8)
    score = _score_name(log)
    for key in ("best_score", "mean_score", "mean_collisions"):
        axes[1].plot(gen, [x[key] for x in g], label=key.replace("_", " ").replace("score", score))
    axes[1].set_xlabel("generation")
    axes[1].legend(fontsize=8)
    _savefig(fig, out_dir / f"{name}_evolution.png", out)
