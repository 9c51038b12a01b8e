"""The eight condition detectors of the neurogenetic program: single-layer perceptrons over the 16
sensor inputs (8 proximity values / 1023, 8 light values / 525), output o = w . x, decision
o > threshold; their files. They are trained on simulated frames (``jobs.train``); the
thresholds are what a room calibration refits. Sectors around the heading, in the order of
IOL IOR IOF IOB and ITL ITR ITF ITB: ``SECTORS``.
"""

from __future__ import annotations

import json
from functools import lru_cache
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from ..compiled import jit

from ..errors import InputError
from ..files import Fields, load_json, write_atomic
from ..robot import profile
from .program import CONDITIONS

FORMAT = "khepera-s2r.perceptrons"
SECTORS = ("left", "right", "front", "back")   # order of IOL IOR IOF IOB and ITL ITR ITF ITB
SILENCE = {"target": "IT", "obstacle": "IO"}   # --silence KIND: detectors by name prefix


@lru_cache(maxsize=None)
def _scale() -> np.ndarray:
    """Input = frame / scale, per input (computed once: the masks are the evolution's hot path)."""
    pr = profile()
    scale = np.repeat([float(pr.prox_max), float(pr.light_max)], 8)
    scale.flags.writeable = False
    return scale


def inputs(proximity: np.ndarray, light: np.ndarray) -> np.ndarray:
    """The 16 perceptron inputs (N, 16) from integer frames (N, 8) and (N, 8)."""
    return np.concatenate([proximity, light], axis=-1) / _scale()


@jit
def _dot(x, weights, j):
    """Detector j's output for inputs x (16,): from 0, in the inputs' order (no BLAS, whose
    order depends on the batch)."""
    o = 0.0
    for i in range(x.shape[0]):
        o += x[i] * weights[j, i]
    return o


@jit
def _outputs(x, weights):
    out = np.empty((x.shape[0], weights.shape[0]))
    for k in range(x.shape[0]):
        for j in range(weights.shape[0]):
            out[k, j] = _dot(x[k], weights, j)
    return out


@jit
def _masks(proximity, light, scale, weights, thresholds, out):
    """Robot k's decisions as a mask, by its own weights[k] (R, 8, 16) and thresholds[k], or by
    the one set all share (R = 1): the same sums either way."""
    x = np.empty(16)
    for k in range(proximity.shape[0]):
        r = k if weights.shape[0] > 1 else 0
        for i in range(8):
            x[i], x[8 + i] = proximity[k, i] / scale[i], light[k, i] / scale[8 + i]
        mask = 0
        for j in range(8):
            if _dot(x, weights[r], j) > thresholds[r, j]:
                mask |= 1 << j
        out[k] = mask


@dataclass(frozen=True)
class Detectors:
    weights: np.ndarray        # (8, 16)
    thresholds: np.ndarray     # (8,)
    meta: dict = field(default_factory=dict, compare=False)   # reference, training, calibration

    def __post_init__(self):   # float arrays, as the compiled decisions take them
        object.__setattr__(self, "weights", np.asarray(self.weights, float))
        object.__setattr__(self, "thresholds", np.asarray(self.thresholds, float))

    def outputs(self, x: np.ndarray) -> np.ndarray:
        """o = w . x for inputs (N, 16) -> (N, 8), summed in the inputs' order, so that a batch
        of robots and a single robot get the same bits."""
        return _outputs(np.atleast_2d(np.asarray(x, float)), self.weights)

    def decide(self, proximity: np.ndarray, light: np.ndarray):
        """Outputs (N, 8) and decisions (N, 8) bool for integer frames."""
        o = self.outputs(inputs(np.atleast_2d(proximity), np.atleast_2d(light)))
        return o, o > self.thresholds

    def masks(self, proximity: np.ndarray, light: np.ndarray) -> np.ndarray:
        """Decisions packed as an 8-bit mask per robot (bit k = CONDITIONS[k]): ``decide`` in
        one compiled loop, the hot path of evolution."""
        if proximity.ndim != 2:
            proximity, light = np.atleast_2d(proximity), np.atleast_2d(light)
        out = np.empty(len(proximity), np.uint8)
        _masks(proximity, light, _scale(), self.weights[None], self.thresholds[None], out)
        return out

    # a batch's detectors: one set shared by every robot (``PerRobot``: a set each)
    def take(self, robots) -> "Detectors":
        return self

    def tile(self, k: int) -> "Detectors":
        return self

    def key(self) -> tuple[bytes, bytes]:
        """What decides: two sets with the same key decide every frame alike."""
        return self.weights.tobytes(), self.thresholds.tobytes()

    def silenced(self, kind: str) -> "Detectors":
        """These detectors with the target (ITx) or obstacle (IOx) ones never firing: the
        ablation that tells a light seeker from a wall follower. Not for saving."""
        if kind not in SILENCE:
            raise InputError("--silence", f"{kind!r} is not one of {', '.join(SILENCE)}")
        th = self.thresholds.astype(float).copy()
        th[[k for k, c in enumerate(CONDITIONS) if c.startswith(SILENCE[kind])]] = np.inf
        return replace(self, thresholds=th)

    def with_thresholds(self, thresholds, calibration: dict) -> "Detectors":
        meta = dict(self.meta, calibration=calibration)
        return replace(self, thresholds=np.asarray(thresholds, float), meta=meta)

    # -- files ------------------------------------------------------------------------------------
    def to_json(self) -> dict:
        pr = profile()
        return {"format": FORMAT, "version": 1, "detectors": list(CONDITIONS),
                "inputs": {"proximity_scale": pr.prox_max, "light_scale": pr.light_max,
                           "order": "proximity S0..S7, then light S0..S7"},
                "weights": self.weights.round(8).tolist(),
                "thresholds": self.thresholds.round(8).tolist(), **self.meta}

    def save(self, path: str | Path) -> None:
        write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def from_json(cls, data, where: str) -> "Detectors":
        f = Fields(data, where)
        if f.data.get("format") != FORMAT:
            raise f.error("format", f"expected {FORMAT!r}: not a perceptron/calibration file")
        if f.data.get("detectors") != list(CONDITIONS):
            raise f.error("detectors", f"expected {list(CONDITIONS)}")
        pr = profile()
        ins = f.table("inputs")
        if (ins.number("proximity_scale"), ins.number("light_scale")) != (pr.prox_max, pr.light_max):
            raise ins.error("proximity_scale", "normalisation differs from this robot's profile")
        w = f.data.get("weights")
        if not (isinstance(w, list) and len(w) == 8 and all(isinstance(r, list) for r in w)):
            raise f.error("weights", "expected 8 lists of 16 numbers")
        weights = np.array([Fields({"w": r}, where, f"weights[{i}]").numbers("w", 16)
                            for i, r in enumerate(w)])
        thresholds = np.array(f.numbers("thresholds", 8))
        meta = {k: v for k, v in f.data.items()
                if k not in {"format", "version", "detectors", "inputs", "weights", "thresholds"}}
        return cls(weights, thresholds, meta)

    @classmethod
    def load(cls, path: str | Path) -> "Detectors":
        return cls.from_json(load_json(path), str(path))

    @classmethod
    def carried(cls, path: str | Path) -> "Detectors":
        """The perceptrons of a perceptron file, or those a champion.json carries (its
        ``perceptrons``: the ones it was evolved with)."""
        return carried_by(path) or cls.load(path)


@dataclass(frozen=True)
class PerRobot:
    """A set of detectors per robot of a batch (a co-evolved population's, or programs that
    each carry their own), deciding exactly as each set alone would; ``of`` gives back the one
    set when all are the same, and the batch keeps the shared hot path."""

    sets: tuple[Detectors, ...]

    def __post_init__(self):
        object.__setattr__(self, "weights", np.stack([d.weights for d in self.sets]))
        object.__setattr__(self, "thresholds", np.stack([d.thresholds for d in self.sets]))

    @staticmethod
    def of(sets) -> "Detectors | PerRobot":
        sets = tuple(sets)
        if all(d is sets[0] or d.key() == sets[0].key() for d in sets):
            return sets[0]
        return PerRobot(sets)

    def masks(self, proximity: np.ndarray, light: np.ndarray) -> np.ndarray:
        out = np.empty(len(proximity), np.uint8)
        _masks(proximity, light, _scale(), self.weights, self.thresholds, out)
        return out

    def take(self, robots) -> "Detectors | PerRobot":
        return PerRobot.of(self.sets[i] for i in robots)

    def tile(self, k: int) -> "PerRobot":
        return PerRobot(self.sets * k)

    def silenced(self, kind: str) -> "PerRobot":
        return PerRobot(tuple(d.silenced(kind) for d in self.sets))


def default_path() -> Path:
    from ..paths import CALIBRATION, data_file
    return data_file(CALIBRATION, "default.json")


def load_detectors(perceptrons: str | Path | None = None,
                   calibration: str | Path | None = None) -> Detectors:
    """The detectors a command uses: ``--calibration`` (a perceptron file whose thresholds were
    refit for a room) wins over ``--perceptrons``; with neither, calibration/default.json."""
    det = Detectors.load(perceptrons or default_path())
    if calibration is None:
        return det
    cal = Detectors.load(calibration)
    if perceptrons is not None and not np.allclose(cal.weights, det.weights):
        raise InputError(calibration, "its weights differ from --perceptrons: it was calibrated "
                         "for other perceptrons")
    return cal


def carried_by(path: str | Path) -> Detectors | None:
    """The perceptrons a champion.json carries; None for any other file."""
    if not str(path).lower().endswith(".json"):
        return None
    data = load_json(path)
    if isinstance(data, dict) and "program" in data and "perceptrons" in data:
        return Detectors.from_json(data["perceptrons"], f"{path}: perceptrons")
    return None


def detectors_source(program_file: str | Path, perceptrons=None) -> str:
    """Where ``program_detectors`` takes the perceptrons from, as a log's metadata says it."""
    if perceptrons is not None:
        return str(perceptrons)
    if carried_by(program_file) is not None:
        return f"{program_file}: perceptrons"
    return "calibration/default.json"


def program_detectors(program_file: str | Path, perceptrons=None, calibration=None) -> Detectors:
    """The detectors a program runs with: ``--perceptrons`` when given (``load_detectors``, with
    any ``--calibration``); else those a champion.json carries (the ones it was evolved with, or
    evolved together with it: ``evolve --function-set coevolve``), whose weights a
    ``--calibration`` must have; else ``load_detectors``'s (calibration/default.json)."""
    carried = None if perceptrons is not None else carried_by(program_file)
    if carried is None:
        return load_detectors(perceptrons, calibration)
    if calibration is None:
        return carried
    cal = Detectors.load(calibration)
    if not np.allclose(cal.weights, carried.weights):
        raise InputError(calibration, f"its weights differ from the perceptrons {program_file} "
                         "carries: it was calibrated for other perceptrons (calibrate "
                         f"--perceptrons {program_file})")
    return cal
