"""What a log says, as plain data (``summarize``, for ``review --json``) and as table rows
(``rows``): its steps and period, the poses (true or odometry), collisions and hits, the lamp
distance, the link's totals, the warnings grouped by text, the generations, the frames."""

from __future__ import annotations

import re
from collections import Counter

import numpy as np

from ..logbook.reader import Log
from ..logbook.schemas import LEVELS

WARNING = LEVELS["WARNING"]


def _secs(t_ns: int, t0: int) -> float:
    return (t_ns - t0) / 1e9


def control_period_s(log: Log) -> float | None:
    t = np.array([s["t_ns"] for s in log.steps], dtype=np.int64)
    return float(np.median(np.diff(t))) / 1e9 if len(t) > 1 else None


def poses(log: Log) -> tuple[np.ndarray, str]:
    """(n, 3) x, y, heading_deg per step (NaN where unknown) from the true pose when the log has
    one, else from odometry; and which of the two it is."""
    key = "true_pose" if any(s["true_pose"] for s in log.steps) else "odometry"
    out = np.full((len(log.steps), 3), np.nan)
    for i, s in enumerate(log.steps):
        p = s[key]
        if p:
            out[i] = p["x_m"], p["y_m"], p["heading_deg"]
    return out, key


def summarize(log: Log) -> dict:
    steps = log.steps
    t0 = steps[0]["t_ns"] if steps else (log.start_ns or 0)
    known = any(s["true_pose"] for s in steps)
    out = {
        "path": log.path, "kind": log.kind, "metadata": log.metadata,
        "duration_s": _secs(log.end_ns, log.start_ns) if log.start_ns is not None else 0.0,
        "control_steps": len(steps), "control_period_s": control_period_s(log),
        "message_counts": dict(sorted(log.message_counts.items())),
        "true_pose_known": known, "collisions": None, "hits": None, "hit_lamps": None,
        "time_to_first_hit_s": None, "distance_to_lamp_m": None, "link": None,
        "truncated": log.truncated, "recovered_bytes": log.recovered_bytes,
        "total_bytes": log.total_bytes, "problem": log.problem,
        "generations": None, "frames": None,
    }
    if known:  # collisions and hits are only known where the simulator knows the pose
        hits = [s for s in steps if s["hit"] >= 0]
        out |= {"collisions": sum(bool(s["collision"]) for s in steps), "hits": len(hits),
                "hit_lamps": [s["hit"] for s in hits],
                "time_to_first_hit_s": _secs(hits[0]["t_ns"], t0) if hits else None}
    dist = [(s["t_ns"], s["distance_to_lamp_m"]) for s in steps
            if s["distance_to_lamp_m"] is not None]
    if dist:
        d = [v for _, v in dist]
        out["distance_to_lamp_m"] = {"start": d[0], "min": min(d), "end": d[-1],
                                     "min_at_s": _secs(dist[int(np.argmin(d))][0], t0)}
    links = [s["link"] for s in steps if s["link"]]
    if links:  # running totals: the last one holds the run's count
        out["link"] = {k: links[-1][k] for k in ("round_trips", "retries", "errors")} | {
            "latency_ms_p95": max(x["latency_ms_p95"] for x in links),
            "latency_ms_max": max(x["latency_ms_max"] for x in links),
            "repairs": links[-1].get("repairs"), "line_use": links[-1].get("line_use")}
    by_level = Counter(e["level"] for e in log.events)
    notable: dict[tuple, dict] = {}
    for e in log.events:  # grouped by text with its numbers blanked ("collision at step #")
        if LEVELS.get(e["level"], 0) >= WARNING:
            key = (e["level"], re.sub(r"\d+(\.\d+)?", "#", e["text"]))
            n = notable.setdefault(key, {"level": e["level"], "text": e["text"], "count": 0,
                                         "first_s": _secs(e["t_ns"], t0)})
            n["count"] += 1
    out["events"] = {"count": len(log.events), "by_level": dict(by_level),
                     "warnings": list(notable.values())}
    if log.generations:
        g = log.generations
        out["generations"] = {
            "count": len(g), "best_fitness_first": g[0]["best_fitness"],
            "best_fitness_last": g[-1]["best_fitness"],
            "best_score_last": g[-1]["best_score"], "seconds": sum(x["seconds"] for x in g)}
    if log.frames:
        out["frames"] = {"count": len(log.frames),
                         "labels": dict(Counter(f["label"] for f in log.frames))}
    return out


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def summary_rows(s: dict) -> list[tuple[str, str]]:
    d, link, g = s["distance_to_lamp_m"], s["link"], s["generations"]
    rows = [("kind", s["kind"]), ("duration s", _fmt(s["duration_s"], 4)),
            ("control steps", _fmt(s["control_steps"])),
            ("control period s", _fmt(s["control_period_s"]))]
    rows += [(f"messages {t}", str(n)) for t, n in s["message_counts"].items()]
    rows += [("true pose known", _fmt(s["true_pose_known"])),
             ("collisions", _fmt(s["collisions"])), ("hits", _fmt(s["hits"])),
             ("first hit s", _fmt(s["time_to_first_hit_s"])),
             ("lamp distance start m", _fmt(d and d["start"])),
             ("lamp distance min m", _fmt(d and d["min"])),
             ("lamp distance end m", _fmt(d and d["end"])),
             # the last step's totals: deploy's own line also counts the stop sent after it
             ("link round trips to last step", _fmt(link and link["round_trips"])),
             ("link retries", _fmt(link and link["retries"])),
             # garbled, timed-out or stale replies (stale ones, drained before a command,
             # cost no retry) and exchanges given up
             ("link bad or stale replies", _fmt(link and link["errors"])),
             ("link worst latency ms", _fmt(link and link["latency_ms_max"])),
             ("link speed repairs", _fmt(link and link["repairs"])),
             ("link line use", _fmt(link and link["line_use"])),
             ("events", _fmt(s["events"]["count"])),
             ("events WARNING or worse", _fmt(sum(w["count"] for w in s["events"]["warnings"])))]
    if g:
        rows += [("generations", _fmt(g["count"])),
                 ("best fitness first", _fmt(g["best_fitness_first"], 4)),
                 ("best fitness last", _fmt(g["best_fitness_last"], 4)),
                 ("best score last", _fmt(g["best_score_last"]))]
    if s["frames"]:
        rows.append(("frames", _fmt(s["frames"]["count"])))
    trunc = "no"
    if s["truncated"]:
        trunc = f"yes, {s['recovered_bytes']} of {s['total_bytes']} bytes recovered"
    rows.append(("truncated", trunc))
    return rows


