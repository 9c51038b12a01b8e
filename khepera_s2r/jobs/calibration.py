"""Refit the perceptron thresholds for a new room from ``record`` logs; the weights stay as trained.

The detectors are linear units, o = w . x, trained in a dark room. In a new room, with the target
lamps off, the robot's readings tell how the room's light moves their outputs:

- **light shift** (every detector): the room changes the mean light reading of sensor i by
  d_i = mean_room_i - mean_reference_i, which moves a detector's mean output by exactly
  w_light . d / light_scale (the proximity part is unchanged away from walls). The threshold
  moves with it, so a detector decides, on top of the room's light, what it decided on top of
  the dark training room: an obstacle detector keeps its range, however bright the room.
- **contrast** (target detectors ITL ITR ITF ITB): the sensor saturates, so a lamp moves a
  reading r by a factor ((r - bright) / (r_reference - bright))^2 less in a bright room than in
  the training room, and a margin above the ambient that separated a lamp within 40 cm from none
  in the dark would now hide most lamps. The target detectors' margin above the room's mean
  output shrinks by that factor (averaged over the sensors by |weight|).
- **p99 and max guard** (target detectors): a window or a lamp lights the sensors that face it,
  so at some headings the outputs rise far above their mean. The threshold keeps at least the
  training's margin above the 99th percentile of the ambient outputs, shrunk by the contrast as
  well, and is at least the highest ambient output: room light as recorded never fires a target
  detector.
- **labelled frames** (where given: lamp on at a known bearing): if the threshold above
  misdecides one of them, the target detector's threshold becomes the one with the fewest wrong
  decisions over the labelled and ambient frames, the nearest such one to the threshold above.
- **never worse**: a detector whose new threshold misdecides more of the given frames than the
  training's (an ambient frame should fire no detector, a labelled one its side's only) keeps
  the training's threshold, and the report says so in one line.

Shifts are measured from the detectors' base thresholds (those of the training, not of an earlier
calibration), so calibrating a calibration file again is not cumulative. What a threshold cannot
fix is written up in docs/calibration.md.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..control.perceptron import SECTORS, Detectors
from ..control.program import CONDITIONS
from ..errors import InputError
from ..logbook.reader import read_log
from ..logbook.schemas import FRAME_LABELS
from ..robot import profile

LABELS = FRAME_LABELS
AMBIENT, TARGET_LABELS = LABELS[0], LABELS[1:]   # positive for ITL ITR ITF ITB in turn
if TARGET_LABELS != tuple(f"target-{s}" for s in SECTORS):   # pragma: no cover - a bug
    raise ImportError("recording labels and detector sectors disagree")
MIN_FRAMES = 50
METHOD = "light-shift+contrast+p99-max-guard"
GUARD_QUANTILE = 0.99          # the reference keeps its ambient outputs' 99th percentile
TARGETS = range(4, 8)          # ITL ITR ITF ITB among CONDITIONS


@dataclass(frozen=True)
class Recording:
    """The frames of one ``record`` log: proximity and light (N, 8) ints, label per frame."""

    path: str
    proximity: np.ndarray
    light: np.ndarray
    labels: np.ndarray            # (N,) index into LABELS
    truncated: bool
    metadata: dict

    def counts(self) -> dict[str, int]:
        n = np.bincount(self.labels, minlength=len(LABELS))
        return {name: int(k) for name, k in zip(LABELS, n) if k}


def read_recording(path: str | Path) -> Recording:
    """A ``record`` log's frames, checked: kind, frame count, 8 sensors each in range, labels."""
    log = read_log(path)
    if log.kind != "record":
        raise InputError(path, f"a {log.kind or 'unknown'} log, not a record log "
                               "(make one with 'khepera-s2r record')")
    if len(log.frames) < MIN_FRAMES:
        raise InputError(path, f"{len(log.frames)} frames; calibration needs at least "
                               f"{MIN_FRAMES} (record for longer)")
    pr = profile()
    arrays = {"proximity": [], "light": []}
    labels = []
    for i, frame in enumerate(log.frames):   # shapes and types were checked by read_log
        which = f"/khepera/frame message {i + 1}"
        for key, hi in (("proximity", pr.prox_max), ("light", pr.light_max)):
            v = frame[key]
            if not all(0 <= x <= hi for x in v):
                raise InputError(path, f"values {v} are not all in 0..{hi}", f"{which}, {key}")
            arrays[key].append(v)
        label = frame["label"]
        if not label:
            raise InputError(path, f"no label (expected one of {', '.join(LABELS)})", which)
        if label not in LABELS:
            raise InputError(path, f"unknown label {label!r} (expected one of {', '.join(LABELS)})",
                             which)
        labels.append(LABELS.index(label))
    meta = {k: v for k, v in log.metadata.items() if not k.endswith("_version")}
    return Recording(str(path), np.array(arrays["proximity"], np.int64),
                     np.array(arrays["light"], np.int64), np.array(labels, np.int64),
                     log.truncated, meta)


# ---- the refit ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Refit:
    detectors: Detectors          # the new thresholds, with the calibration in meta
    rows: list[dict]              # per detector: thresholds, rule, rates before and after
    frames: dict[str, int]        # label -> frames over all recordings
    warnings: list[str]           # one line per detector that kept the training's threshold
    out: str | None = None        # the file written, once written

    def summary(self) -> dict:
        return {"calibration": self.detectors.meta["calibration"], "detectors": self.rows}


def _reference(det: Detectors, where: str) -> tuple[np.ndarray, ...]:
    """The training room's mean light reading per sensor, and mean and 99th-percentile output
    per detector."""
    ref = det.meta.get("reference")
    try:
        stats = tuple(np.array(ref[k], float) for k in ("light_mean", "output_mean", "output_p99"))
    except (TypeError, KeyError, ValueError):
        stats = ()
    if not stats or any(a.shape != (8,) for a in stats):
        raise InputError(where, "no usable 'reference' (ambient statistics of the training "
                                "room); retrain with 'khepera-s2r train-perceptrons'", "reference")
    return stats


def contrast(det: Detectors, room_light: np.ndarray, ref_light: np.ndarray) -> np.ndarray:
    """Per detector, how much less a lamp moves its output in the room than in the training room:
    the slope of reading = dark - (dark - bright) E / (1 + E) goes as (reading - bright)^2."""
    bright = profile().light_bright
    c = (np.clip(room_light - bright, 0, None) / (ref_light - bright)) ** 2
    w = np.abs(det.weights[:, 8:])
    return w @ c / w.sum(axis=1)


def base_thresholds(det: Detectors) -> np.ndarray:
    """The thresholds a calibration shifts: the training's, even for a calibration file."""
    cal = det.meta.get("calibration")
    if isinstance(cal, dict) and isinstance(cal.get("base_thresholds"), list) \
            and len(cal["base_thresholds"]) == 8:
        return np.array(cal["base_thresholds"], float)
    return det.thresholds.copy()


def _fewest_errors(o: np.ndarray, truth: np.ndarray, start: float) -> float:
    """The threshold with the fewest wrong decisions (o > t) == truth, nearest to ``start``
    among equals. Candidates: midpoints between neighbouring outputs, and one beyond each end."""
    u = np.unique(o)
    cand = np.concatenate([[u[0] - 1e-3], (u[1:] + u[:-1]) / 2, [u[-1] + 1e-3], [start]])
    pos, neg = np.sort(o[truth]), np.sort(o[~truth])
    errors = np.searchsorted(pos, cand, "right") + len(neg) - np.searchsorted(neg, cand, "right")
    best = np.flatnonzero(errors == errors.min())
    return float(cand[best[np.argmin(np.abs(cand[best] - start))]])


def _room_thresholds(det: Detectors, base, out, light, amb, perceptrons: str):
    """From the ambient frames: each detector's threshold by the light shift, the target
    detectors' by the contrast and the p99 and max guards, the rule that set it, and the room's
    statistics (module docstring)."""
    if not amb.any():
        return base.copy(), ["kept (no ambient frames)"] * 8, None
    ref_light, ref_out, ref_p99 = _reference(det, perceptrons)
    room_light = light[amb].mean(axis=0)
    shifted = base + det.weights[:, 8:] @ ((room_light - ref_light) / profile().light_max)
    new, rule = shifted, ["light shift"] * 8
    c = contrast(det, room_light, ref_light)
    p99 = np.quantile(out[amb], GUARD_QUANTILE, axis=0)
    for k in TARGETS:
        options = {"contrast": shifted[k] - (1 - c[k]) * (base[k] - ref_out[k]),
                   "p99 guard": p99[k] + c[k] * (base[k] - ref_p99[k]),
                   "max guard": out[amb, k].max() + 1e-8}   # above it once rounded to 8 digits
        rule[k] = max(options, key=options.get)
        new[k] = options[rule[k]]
    room = {"light_mean": room_light.round(3).tolist(),
            "output_mean": out[amb].mean(axis=0).round(6).tolist(),
            "output_p99": p99.round(6).tolist(), "contrast": c.round(6).tolist()}
    return new, rule, room


def _errors(dec: np.ndarray, amb, labelled, truth) -> np.ndarray:
    """Per detector, the given frames it decides wrong: an ambient frame fires no detector, a
    labelled frame fires its side's target detector only (and says nothing about walls)."""
    wrong = dec[amb].sum(axis=0)
    t = TARGETS.start
    wrong[t:] += (dec[labelled, t:] != truth[labelled, t:]).sum(axis=0)
    return wrong


def _row(k: int, det: Detectors, new, rule, old_dec, new_dec, amb, labelled, truth) -> dict:
    """One detector's line of the report: thresholds, rule, firing and accuracy before and after."""
    row = {"detector": CONDITIONS[k], "old": float(det.thresholds[k]), "new": round(float(new[k]), 8),
           "rule": rule[k], "ambient_firing_before": None, "ambient_firing_after": None,
           "labelled_accuracy_before": None, "labelled_accuracy_after": None}
    if amb.any():
        row["ambient_firing_before"] = float(old_dec[amb, k].mean())
        row["ambient_firing_after"] = float(new_dec[amb, k].mean())
    if k in TARGETS and labelled.any():
        row["labelled_accuracy_before"] = float((old_dec[labelled, k] == truth[labelled, k]).mean())
        row["labelled_accuracy_after"] = float((new_dec[labelled, k] == truth[labelled, k]).mean())
    return row


def refit(det: Detectors, recordings: Sequence[Recording], perceptrons: str,
          created: str | None = None) -> Refit:
    """New thresholds for the room the recordings were made in (see the module docstring);
    ``perceptrons`` names the file ``det`` came from, for messages and provenance."""
    if not recordings:
        raise InputError("calibrate", "no recordings given")
    prox = np.concatenate([r.proximity for r in recordings])
    light = np.concatenate([r.light for r in recordings])
    lab = np.concatenate([r.labels for r in recordings])
    out, old_dec = det.decide(prox, light)
    amb, labelled = lab == 0, lab != 0
    base = base_thresholds(det)
    new, rule, room = _room_thresholds(det, base, out, light, amb, perceptrons)
    truth = np.zeros((len(lab), 8), bool)
    for s in range(4):
        truth[lab == 1 + s, 4 + s] = True
    for k in TARGETS:   # labelled frames
        if labelled.any() and ((out[labelled, k] > new[k]) != truth[labelled, k]).any():
            new[k] = _fewest_errors(out[:, k], truth[:, k], new[k])
            rule[k] = "labelled frames"
    before, after = (_errors(out > t, amb, labelled, truth) for t in (base, new))
    warnings = []
    for k in np.flatnonzero(after > before):   # never worse than uncalibrated on these frames
        warnings.append(f"{CONDITIONS[k]}: kept the training's threshold {base[k]:.3f}: the "
                        f"refit's {new[k]:.3f} ({rule[k]}) misdecides {after[k]} of the "
                        f"{len(lab)} frames given, the training's {before[k]}")
        new[k], rule[k] = base[k], "kept (refit worse)"
    new_dec = out > new
    rows = [_row(k, det, new, rule, old_dec, new_dec, amb, labelled, truth) for k in range(8)]
    frames = {name: int((lab == i).sum()) for i, name in enumerate(LABELS) if (lab == i).any()}
    calibration = {
        "method": METHOD, "perceptrons": perceptrons,
        "created": created or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "recordings": [{"path": r.path, "frames": len(r.labels), "labels": r.counts(),
                        "truncated": r.truncated, "metadata": r.metadata} for r in recordings],
        "frames": frames, "guard_quantile": GUARD_QUANTILE,
        "base_thresholds": base.round(8).tolist(), "room": room,
        "warnings": warnings,
        "detectors": {row["detector"]: {k: v for k, v in row.items() if k != "detector"}
                      for row in rows},
    }
    return Refit(det.with_thresholds(new.round(8), calibration), rows, frames, warnings)


def run(recordings: Sequence[str | Path], out: str | Path,
        perceptrons: str | Path | None = None, created: str | None = None) -> Refit:
    """Read and check every recording, refit, then write ``out`` atomically: a failed run
    leaves an existing file as it was."""
    from ..control.perceptron import default_path

    src = Path(perceptrons) if perceptrons else default_path()
    det = Detectors.carried(src)   # a champion.json: the perceptrons it carries
    recs = [read_recording(p) for p in recordings]
    result = refit(det, recs, str(perceptrons or "calibration/default.json"), created)
    result.detectors.save(out)
    return replace(result, out=str(out))


def _change(before: float | None, after: float | None) -> str:
    if before is None:
        return "-"
    return f"{100 * before:5.1f}% -> {100 * after:5.1f}%"


def text(result: Refit) -> str:
    cal = result.detectors.meta["calibration"]
    frames = ", ".join(f"{k} {v}" for k, v in result.frames.items())
    lines = [f"{len(cal['recordings'])} recording(s), {sum(result.frames.values())} frames "
             f"({frames}); method {cal['method']}"]
    if cal["room"]:
        lines.append("room light mean " + " ".join(f"{v:.0f}" for v in cal["room"]["light_mean"])
                     + "  (training room: dark, about 500)")
    lines.append(f"{'detector':<9}{'old':>8}{'new':>9}  {'ambient firing':<19}"
                 f"{'labelled accuracy':<19}rule")
    for r in result.rows:
        lines.append(f"{r['detector']:<9}{r['old']:>8.3f}{r['new']:>9.3f}  "
                     f"{_change(r['ambient_firing_before'], r['ambient_firing_after']):<19}"
                     f"{_change(r['labelled_accuracy_before'], r['labelled_accuracy_after']):<19}"
                     f"{r['rule']}")
    return "\n".join(lines + result.warnings + ([f"wrote {result.out}"] if result.out else []))
