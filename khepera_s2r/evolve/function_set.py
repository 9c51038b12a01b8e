"""The co-evolved function set (``evolve --function-set coevolve``), the paper's future work: every
individual carries its program and its own eight perceptrons, which start as the trained ones and
vary by operators of their own. A crossover child takes each perceptron (16 weights and a
threshold) from one of its two parents; any child but the elite may have one perceptron mutated
by Gaussian noise. These draws come from a stream of their own (``SETS``), so the programs'
variation draws exactly what a run with the fixed set draws."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..control.perceptron import Detectors
from ..errors import InputError
from ..files import Fields
from ..seeding import rng

SETS = 4   # the purpose of the function sets' stream below a generation (lives.POSE .. LAYOUT: 0-3)

# A child's chance of a mutated perceptron, and that noise's standard deviation relative to the
# perceptron's RMS weight (the trained ones': about 0.5 to 1.0), on each weight and the threshold
SET_MUTATION, SIGMA = 0.2, 0.1
DIGITS = 8   # what champion.json keeps (``Detectors.to_json``): a set is varied at that precision


def breed_sets(ranked: list[Detectors], lineage: list[tuple[int, int]], seed: int,
               g: int) -> list[Detectors]:
    """The children's sets, from their parents' in ``ranked`` (the programs' order) by
    ``lineage``: (first parent, the other parent of a crossover or -1) per child, child 0 the
    elite."""
    r = rng(np.random.SeedSequence(seed), g, SETS)
    out = [ranked[lineage[0][0]]]
    for first, other in lineage[1:]:
        child = ranked[first]
        if other >= 0:
            take = r.random(8) < 0.5
            if take.any():
                w, t = child.weights.copy(), child.thresholds.copy()
                w[take], t[take] = ranked[other].weights[take], ranked[other].thresholds[take]
                child = replace(child, weights=w, thresholds=t)
        if r.random() < SET_MUTATION:
            child = mutate_set(child, r)
        out.append(child)
    return out


def mutate_set(det: Detectors, r: np.random.Generator) -> Detectors:
    """One perceptron, chosen uniformly, with Gaussian noise on its weights and threshold."""
    j = int(r.integers(8))
    sd = SIGMA * float(np.sqrt(np.mean(det.weights[j] ** 2)))
    noise = r.normal(0.0, sd, 17)
    w, t = det.weights.copy(), det.thresholds.copy()
    w[j] = np.round(w[j] + noise[:16], DIGITS)
    t[j] = np.round(t[j] + noise[16], DIGITS)
    return replace(det, weights=w, thresholds=t)


def sets_json(sets: list[Detectors]) -> list[dict]:
    """The sets as a checkpoint keeps them (floats as Python writes them: read back, the same bits)."""
    return [{"weights": d.weights.tolist(), "thresholds": d.thresholds.tolist()} for d in sets]


def sets_from_json(rows, base: Detectors, where: str, n: int) -> list[Detectors]:
    """``sets_json``'s rows (n of them) as detectors with ``base``'s metadata."""
    if not isinstance(rows, list) or len(rows) != n:
        raise InputError(where, f"expected a list of {n} function sets")
    out = []
    for i, row in enumerate(rows):
        f = Fields(row, where, f"[{i}]")
        w = f.data.get("weights")
        if not (isinstance(w, list) and len(w) == 8):
            raise f.error("weights", "expected 8 lists of 16 numbers")
        weights = [Fields({"w": v}, where, f"[{i}].weights[{j}]").numbers("w", 16)
                   for j, v in enumerate(w)]
        thresholds = f.numbers("thresholds", 8)
        out.append(replace(base, weights=np.array(weights), thresholds=np.array(thresholds)))
    return out
