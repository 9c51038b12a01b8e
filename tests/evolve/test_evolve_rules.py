"""The README's rules of the evolution, each checked where it can fail: Koza's 90/10 choice of
crossover points, the operator rates 0.1 / 0.8 / 0.1 with parents from the best half, the start
rule (20 cm from lamps, 10 cm from solids), and champion.json's fitness through the formula.

The rates are checked statistically: a rate p estimated from n independent draws has a standard
deviation sqrt(p (1 - p) / n); every tolerance below is 4.5 of those (a correct rule fails one
time in about 150,000 for a new seed), and the seeds are fixed, so the test is deterministic."""

import json
import math

import numpy as np
import pytest

from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.control.variation import crossover, ramped_half_and_half
from khepera_s2r.errors import InputError
from khepera_s2r.evolve import loop
from khepera_s2r.evolve.fitness import fitness
from khepera_s2r.evolve.lives import lamp_layout, start_pose
from khepera_s2r.evolve.loop import next_generation
from khepera_s2r.jobs.evolution import run
from khepera_s2r.evolve.settings import Settings
from khepera_s2r.files import load_toml
from khepera_s2r.sim.arena import load_arena

SIGMAS = 4.5


def tolerance(p: float, n: int) -> float:
    return SIGMAS * math.sqrt(p * (1 - p) / n)


# --- Koza's 90/10 point choice -------------------------------------------------------------------

def test_crossover_points_are_internal_nine_times_in_ten():
    """Parents with one internal node (the root) and two leaves: a child that keeps its own root
    had a leaf chosen as its point, anything else had the root chosen; a leaf point is either
    leaf with equal chance."""
    a, b = Program.parse("(IOL MF TL)"), Program.parse("(IOR TR ST)")
    rng = np.random.default_rng(2024)
    n = 20_000
    leaf_a = leaf_b = first_leaf = 0
    for _ in range(n):
        c, d = crossover(a, b, rng)
        if str(c).startswith("(IOL"):
            leaf_a += 1
            first_leaf += not str(c).startswith("(IOL MF")   # MF was the point
        leaf_b += str(d).startswith("(IOR")
    for leaves in (leaf_a, leaf_b):
        assert abs(leaves / n - 0.1) < tolerance(0.1, n), leaves / n
    # among a's leaf points, MF (the first) and TL (the second) half each
    assert abs(first_leaf / leaf_a - 0.5) < tolerance(0.5, leaf_a)


# --- the operator rates and the parents ----------------------------------------------------------

def test_operators_are_drawn_at_the_papers_rates_from_the_best_half(monkeypatch):
    """One big generation bred from 40 ranked programs, the real operators counted as they are
    called: reproductions are what is left of the offspring (one child each, crossover two,
    mutation one, the elite first; the last crossover may overshoot by one child)."""
    ranked = ramped_half_and_half(np.random.default_rng(1), 40)
    best_half = {str(p) for p in ranked[:20]}
    calls = {"crossover": [], "mutate": []}

    def counted(name, real):
        def op(*args, **kw):
            calls[name].append(args[:2] if name == "crossover" else args[:1])
            return real(*args, **kw)
        return op

    monkeypatch.setattr(loop, "crossover", counted("crossover", loop.crossover))
    monkeypatch.setattr(loop, "mutate", counted("mutate", loop.mutate))
    s = Settings(population=20_001, generations=2, steps=10, seed=5)
    out = next_generation(ranked, s, 0)
    assert len(out) == s.population and out[0] == ranked[0]
    cx, mu = len(calls["crossover"]), len(calls["mutate"])
    repro_low = s.population - 1 - 2 * cx - mu          # without, or with, the overshoot
    ops = cx + mu + repro_low
    for count, p in ((cx, 0.8), (mu, 0.1), (repro_low, 0.1)):
        assert abs(count / ops - p) < tolerance(p, ops) + 1 / ops, (count, ops, p)
    parents = [str(x) for args in calls["crossover"] + calls["mutate"] for x in args]
    assert set(parents) <= best_half                    # never a program of the worse half
    # drawn uniformly: each of the 20 parents about 1/20 of the draws
    share = np.array([parents.count(p) for p in sorted(best_half)]) / len(parents)
    assert np.abs(share - 1 / 20).max() < tolerance(1 / 20, len(parents))


# --- the start rule ------------------------------------------------------------------------------

CLUTTERED = """
size_m = [1.0, 1.0]
[[box]]
x_m = 0.5
y_m = 0.5
width_m = 0.3
depth_m = 0.06
angle_deg = 30
[[cylinder]]
x_m = 0.25
y_m = 0.6
radius_m = 0.04
[[lamp]]
x_m = 0.15
y_m = 0.85
[[lamp]]
x_m = 0.8
y_m = 0.3
"""


def solid_clearance(arena_desc: dict, x: float, y: float) -> float:
    """Distance from (x, y) to the nearest wall, box or cylinder, computed here from the arena
    file's numbers (not with the simulator's geometry)."""
    w, h = arena_desc["size_m"]
    d = [x, w - x, y, h - y]
    for box in arena_desc.get("box", []):
        a = math.radians(box["angle_deg"])
        dx, dy = x - box["x_m"], y - box["y_m"]
        u, v = dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)
        qu, qv = abs(u) - box["width_m"] / 2, abs(v) - box["depth_m"] / 2
        d.append(math.hypot(max(qu, 0), max(qv, 0)) + min(max(qu, qv), 0))
    for cyl in arena_desc.get("cylinder", []):
        d.append(math.hypot(x - cyl["x_m"], y - cyl["y_m"]) - cyl["radius_m"])
    return min(d)


@pytest.mark.parametrize("which", ["paper", "cluttered"])
def test_start_poses_keep_20_cm_from_lamps_and_10_cm_from_solids(tmp_path, which):
    if which == "paper":
        path = "paper"
        desc = {"size_m": [1.0, 1.0], "lamp": [{"x_m": 0.15, "y_m": 0.85}, {"x_m": 0.85, "y_m": 0.15}]}
    else:
        path = tmp_path / "cluttered.toml"
        path.write_text(CLUTTERED)
        desc = load_toml(path)
    arena = load_arena(path)
    poses = np.array([start_pose(arena, np.random.SeedSequence(k)) for k in range(400)])
    lamps = np.array([[lp["x_m"], lp["y_m"]] for lp in desc["lamp"]])
    to_lamp = np.hypot(poses[:, None, 0] - lamps[None, :, 0],
                       poses[:, None, 1] - lamps[None, :, 1]).min(axis=1)
    to_solid = np.array([solid_clearance(desc, x, y) for x, y, _ in poses])
    assert to_lamp.min() >= 0.2 and to_solid.min() >= 0.1 - 1e-9
    # the rule, not a wider one: some starts come close to both limits
    assert to_lamp.min() < 0.23 and to_solid.min() < 0.12
    assert np.ptp(poses[:, 2]) > 300   # headings all round


def test_an_arena_without_room_for_its_lamps_is_bad_input():
    with pytest.raises(InputError, match=r"^arena paper: no room for 2 lamps 0.15 m from walls "
                                         r"and 2.0 m apart$"):
        lamp_layout(load_arena("paper"), np.random.SeedSequence(0), apart_m=2.0)


# --- champion.json -------------------------------------------------------------------------------

@pytest.mark.parametrize("price", [None, 0.1])
def test_champion_json_fitness_is_its_hits_and_collisions_through_the_formula(tmp_path, price):
    s = Settings(population=10, generations=3, steps=300, seed=3, collision_price=price)
    run(s, load_arena("paper"), load_detectors(), tmp_path / "r", progress=False)
    champ = json.loads((tmp_path / "r" / "champion.json").read_text())
    assert champ["settings"]["steps"] == s.steps
    assert isinstance(champ["hits"], int) and isinstance(champ["collisions"], int)
    assert champ["fitness"] == pytest.approx(
        float(fitness(champ["collisions"], champ["hits"], s.steps, price)), abs=1e-12)
    assert champ["settings"]["collision_price"] == price
    # and it is the best fitness of the last generation, as history.csv has it
    last = (tmp_path / "r" / "history.csv").read_text().splitlines()[-1].split(",")
    assert float(last[1]) == pytest.approx(champ["fitness"], abs=1e-9)
