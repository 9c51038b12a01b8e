"""``khepera-s2r bench``: robot move steps per second, every figure measured in one run and given
as a ratio to the plain PyBullet loop a user would write first (one URDF robot per world, 100 Hz
physics, one ray per IR sensor). Rows: that loop, the simulator's dynamic and kinematic modes on
one robot, the dynamic mode's batch of 100, the batched kinematic world at each batch size asked
for, the worker pool, and optionally a paper-scale evolution. All robots run the same programs (random ones, or a given
population) under the default sensor models with noise; each row the fastest of a few rounds
that alternate the rows, and the evolution against the plain loop lived between its generations.
``--profile`` shows where a batched step's time goes; ``--tracking`` and ``--log-reading`` time
the overhead camera's tracker and the reading of an hour's log."""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from ..control.perceptron import load_detectors
from ..control.variation import ramped_half_and_half
from ..errors import InputError
from ..evolve.executors import evaluate_population, expected_costs, local_pool, parts
from ..evolve.fitness import Life, evaluate
from ..evolve.lives import start_pose
from ..evolve.settings import Settings
from ..seeding import child, rng
from ..sim.arena import load_arena
from ..sim.world import warm_up
from .bench_lives import (DYNAMIC_BATCH, DYNAMIC_STEPS, N_SINGLE, RAYS_A_CALL, batch_of,
                          batched_loop, dynamic_batch_loop, load_programs, plain_loop, profile_batch,
                          ray_cast_costs, ray_counts, simulator_loop)
from .evolve import with_envelope


def _timed(fn, *args) -> tuple[float, float]:
    """Steps per CPU second of this process and per wall second, of ``fn(*args)`` steps."""
    w, c = time.perf_counter(), time.process_time()
    done = fn(*args)
    return done / (time.process_time() - c), done / (time.perf_counter() - w)


def _cpu_evaluate(*args) -> float:
    """CPU seconds a worker spends on one ``evaluate``."""
    t0 = time.process_time()
    evaluate(*args)
    return time.process_time() - t0


# Rounds of the table and of the pool row: on a shared (virtual) machine the same work takes a
# quarter more or less from one second to the next, and twice as long for seconds to minutes at
# a time (measured); the fastest of a few alternating rounds is steadier, and every row gets it
TABLE_ROUNDS = 3
POOL_ROUNDS = 5


def _pool(programs, det, arena, pose, steps, n, workers) -> dict:
    """One process against a pool of workers on the same batch, alternately, ``POOL_ROUNDS``
    times each (the best kept): steps per wall second, and CPU seconds (the workers' summed) per
    robot-step. The pool splits the robots as an evolution does (``executors.parts``): by what
    each one's rays cost in the previous evaluation (here the one process's first), and, for comparison,
    interleaved. On a loaded machine the wall clock says how much of the cores the pool got;
    the CPU ratio says what the split costs, and so the most the pool can give on free cores.
    The workers are started, and have imported everything, before the clock starts."""
    progs, seeds = batch_of(programs, n)
    poses = np.broadcast_to(np.asarray(pose, float), (n, 3))
    life = Life(arena, steps)
    wall, cpu = {"one": 0.0, "pool": 0.0, "interleaved": 0.0}, {"one": np.inf, "pool": np.inf}
    splits = {"interleaved": parts(n, workers)}
    with local_pool(workers) as pool:
        for f in [pool.submit(time.sleep, 1.0) for _ in range(workers)]:   # every worker up ...
            f.result()
        evaluate_population(progs, det, Life(arena, 2), pose, seeds, pool, workers)   # ... and warm
        for _ in range(POOL_ROUNDS):
            w, c = time.perf_counter(), time.process_time()
            cost = evaluate(progs, det, life, poses, seeds).ray_cost
            wall["one"] = max(wall["one"], n * steps / (time.perf_counter() - w))
            cpu["one"] = min(cpu["one"], time.process_time() - c)
            splits.setdefault("pool", parts(n, workers, expected_costs(cost, steps)))
            for name, split in splits.items():
                w = time.perf_counter()   # evaluate_population's split, timed inside the workers
                done = [pool.submit(_cpu_evaluate, [progs[i] for i in p], det, life, poses[p],
                                    [seeds[i] for i in p]) for p in split]
                used = sum(f.result() for f in done)
                wall[name] = max(wall[name], n * steps / (time.perf_counter() - w))
                if name == "pool":
                    cpu["pool"] = min(cpu["pool"], used)
    return {**wall, "cpu_ratio": cpu["pool"] / cpu["one"]}


# ---- the command ------------------------------------------------------------------------------

def run(steps: int, robots: list[int], programs_file: str | None = None, workers: int = 2,
        profile: bool = False, evolve: bool = False, tracking: bool = False,
        log_reading: bool = False, echo=lambda text: None, beside: dict | None = None) -> dict:
    """Measure every part asked for; returns the figures, which ``text`` reads. A run takes
    minutes, so each part's text is also handed to ``echo`` as soon as it is measured.
    ``beside``: ``Settings`` fields (``vary``, ``validate_dynamic``) of a second evolution,
    timed after the default one in the same run, so that their ratio is one machine's."""
    if beside and not evolve:
        raise InputError(f"--{next(iter(beside)).replace('_', '-')}",
                         "times an evolution beside the default one: give --evolve too")
    variant = Settings(**with_envelope(beside)) if beside else None
    arena = load_arena("paper")
    det = load_detectors()
    root = np.random.SeedSequence(0)
    sizes = robots
    if programs_file:
        programs = load_programs(programs_file)
        what = f"{len(programs)} programs from {programs_file}"
    else:
        programs = ramped_half_and_half(rng(root, 0), max(sizes))
        what = "random programs (ramped half-and-half)"
    pose = start_pose(arena, child(root, 1))
    single = programs[:N_SINGLE]
    ref = 100 if 100 in sizes else sizes[0]   # the batch the pool and the profile use
    out = {"steps": steps, "programs": what, "single": len(single), "sizes": sizes, "ref": ref,
           "workers": workers, "rates": {}}
    echo(_about(out))
    # every row lived for two steps first: the kernels compiled (or loaded from numba's cache)
    # before any clock starts
    plain_loop(single[:1], det, arena, pose, 2)
    for mode in ("dynamic", "kinematic"):
        simulator_loop(single[:1], det, arena, pose, 2, mode)
    batched_loop(programs, det, arena, pose, 2, 2)
    warm_up(arena)

    rows = [("plain", plain_loop, (single, det, arena, pose, steps)),
            ("dynamic mode, 1 robot", simulator_loop, (single, det, arena, pose, steps, "dynamic")),
            (f"dynamic mode, batch of {DYNAMIC_BATCH}", dynamic_batch_loop,
             (programs, det, arena, pose, max(1, round(steps * DYNAMIC_STEPS)), DYNAMIC_BATCH)),
            ("kinematic, 1 robot", simulator_loop, (single, det, arena, pose, steps, "kinematic"))]
    rows += [(f"kinematic, batch of {n}", batched_loop, (programs, det, arena, pose, steps, n)) for n in sizes]
    rates, walls = out["rates"], {}
    for _ in range(TABLE_ROUNDS):   # every row once a round; each keeps its fastest
        for name, fn, a in rows:
            cpu, wall = _timed(fn, *a)
            rates[name], walls[name] = max(rates.get(name, 0.0), cpu), max(walls.get(name, 0.0), wall)
    echo(_table(out))
    if workers > 1:
        out["pool"] = _pool(programs, det, arena, pose, steps, ref, workers)
        echo(_pool_text(out))
    if len(sizes) > 1:
        echo(_scaling(out))
    if profile:
        out["profile"] = dict(profile_batch(programs, det, arena, pose, steps, ref))
        out["rays"] = ray_counts(programs, det, arena, pose, steps, ref)
        out["ray_cast_us"] = ray_cast_costs(arena)
        echo(_profile_text(out))
    if evolve:
        out["evolve"] = _evolve(arena, det, workers, walls["plain"], rates["plain"],
                                (single, det, arena, pose, steps))
        echo(_evolve_text(out["evolve"]))
        if variant:
            out["beside"] = _evolve(arena, det, workers, walls["plain"], rates["plain"],
                                    (single, det, arena, pose, steps), variant)
            out["beside"]["options"] = _options(beside)
            echo(_beside_text(out["evolve"], out["beside"]))
    if tracking:
        from ..camera.bench import tracking_benchmark
        out["tracking"] = tracking_benchmark()
        echo(_tracking_text(out["tracking"]))
    if log_reading:
        out["log_reading"] = time_log_reading()
        echo(_log_text(out["log_reading"]))
    return out


def text(out: dict) -> str:
    """Every part a ``run`` measured, as it was echoed."""
    parts = [_about(out), _table(out)]
    parts += [_pool_text(out)] if "pool" in out else []
    parts += [_scaling(out)] if len(out["sizes"]) > 1 else []
    parts += [_profile_text(out)] if "profile" in out else []
    parts += [_evolve_text(out["evolve"])] if "evolve" in out else []
    parts += [_beside_text(out["evolve"], out["beside"])] if "beside" in out else []
    parts += [_tracking_text(out["tracking"])] if "tracking" in out else []
    parts += [_log_text(out["log_reading"])] if "log_reading" in out else []
    return "\n".join(parts)


def _about(out: dict) -> str:
    return (f"robot move steps per CPU second of one process (per wall second for the pool and "
            f"evolution), {out['steps']} steps per robot, {out['programs']}, default sensor models "
            f"with noise; the first {out['single']} programs for the single robots")


def _table(out: dict) -> str:
    rates = out["rates"]
    lines = [f"  {'':<44} {'steps/s':>9}  {'ratio':>7}   (the fastest of {TABLE_ROUNDS} rounds)"]
    for name, rate in rates.items():
        label = "plain PyBullet loop (anchor)" if name == "plain" else name
        lines.append(f"  {label:<44} {rate:>9,.0f}  {rate / rates['plain']:>6.1f}x")
    return "\n".join(lines)


def _pool_text(out: dict) -> str:
    pool, workers = out["pool"], out["workers"]
    return (f"  pool, batch of {out['ref']}, wall clock: one process {pool['one']:,.0f}, {workers} "
            f"workers {pool['pool']:,.0f} steps/s: {pool['pool'] / pool['one']:.2f}x one\n"
            f"    split by what the robots' rays cost in the previous evaluation; interleaved "
            f"{pool['interleaved']:,.0f} steps/s: {pool['interleaved'] / pool['one']:.2f}x one\n"
            f"    the workers' CPU per robot-step: {pool['cpu_ratio']:.2f}x one process's, so at "
            f"most {workers / pool['cpu_ratio']:.2f}x one on {workers} free cores")


def _scaling(out: dict) -> str:
    per = [1e6 / out["rates"][f"kinematic, batch of {n}"] for n in out["sizes"]]
    return "  cost per robot-step: " + ", ".join(f"{n}: {c:.1f} us" for n, c in zip(out["sizes"], per))


def _profile_text(out: dict) -> str:
    n, steps, rows, rays, costs = out["ref"], out["steps"], out["profile"], out["rays"], out["ray_cast_us"]
    total = sum(rows.values())
    lines = [f"where a batched step's time goes (batch of {n}, {steps} steps, cProfile, CPU time):"]
    lines += [f"  {label:<44} {t / (n * steps) * 1e6:>6.2f} us/robot-step  {100 * t / total:>5.1f} %"
              for label, t in rows.items()]
    ir = rows["IR ray casts (PyBullet rayTestBatch)"] / max(rays["IR"][0], 1) * 1e6
    lines.append("  rays per robot-step: " + ", ".join(
        f"{kind} {cast / (n * steps):.2f} ({100 * hit / max(cast, 1):.0f} % hit)"
        for kind, (cast, hit) in rays.items()) + f"; {ir:.2f} us an IR ray")
    lines.append(f"  an IR ray alone, {RAYS_A_CALL} a call: PyBullet {costs['bullet']:.2f} us, cast "
                 f"exactly (geometry.ray_fractions, not yet the simulator's) {costs['exact']:.2f} us: "
                 f"{costs['bullet'] / costs['exact']:.1f}x")
    return "\n".join(lines)


def _tracking_text(t: dict) -> str:
    return (f"tracking, 640x480 video ({t['frames']} frames, {100 * t['tracked_fraction']:.1f} % "
            f"tracked), one core: {t['frames_per_s']:,.0f} frames/s")


def _log_text(r: dict) -> str:
    return (f"reading a log of {r['log_read_steps']:,} steps ({r['log_read_seconds']:,.0f} s at "
            f"10 Hz): {r['log_read_s']:.2f} s")


def time_log_reading(seconds: float = 3600.0) -> dict:
    """Wall seconds ``read_log`` takes over ``seconds`` of a 10 Hz log (an hour: 36,000 steps)."""
    from ..camera.bench import scripted_log
    from ..logbook.reader import read_log

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.mcap"
        scripted_log(path, seconds)
        t0 = time.perf_counter()
        log = read_log(path)
        elapsed = time.perf_counter() - t0
    return {"log_read_s": elapsed, "log_read_steps": len(log.steps), "log_read_seconds": seconds}


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


# The evolution's anchor: one plain-loop life after every ANCHOR_EVERY-th generation, off the
# evolution's clock. On a shared machine the same work runs up to twice as slow for seconds to
# minutes at a time (measured), so an anchor timed only before a two-minute run may have met
# another machine than the run did; lived throughout it, the anchor meets the same one.
ANCHOR_EVERY = 5


def _evolve(arena, det, workers: int, plain_wall: float, plain_cpu: float, anchor: tuple,
            settings: Settings | None = None) -> dict:
    """The default evolution end to end (results, pictures and log included) against the plain
    loop's projected time for as many move steps: the plain loop of the table, and the one
    lived between its generations (``anchor``: ``plain_loop``'s programs, detectors, arena, pose
    and steps; its lives in turn). Wall time, and CPU time (this process and its workers)."""
    from .evolution import run
    s = settings or Settings()
    steps = s.population * s.generations * s.steps
    single, *rest = anchor
    lived = {"lives": 0, "steps": 0, "wall": 0.0, "cpu": 0.0}

    def between(evo):
        g = evo.generation   # the next one: 1, 2, ...
        if g % ANCHOR_EVERY == 0 or evo.done():
            i = (g // ANCHOR_EVERY) % len(single)
            w, c = time.perf_counter(), time.process_time()
            lived["steps"] += plain_loop(single[i:i + 1], *rest, first=i)
            lived["lives"] += 1
            lived["wall"] += time.perf_counter() - w
            lived["cpu"] += time.process_time() - c

    with tempfile.TemporaryDirectory() as tmp:
        w, c, cc = time.perf_counter(), time.process_time(), _cpu_children()
        champ = run(s, arena, det, Path(tmp) / "run", workers=workers, progress=True, between=between)
        wall = time.perf_counter() - w - lived["wall"]
        cpu = time.process_time() - c + _cpu_children() - cc - lived["cpu"]
    during, lives = lived["steps"] / lived["wall"], lived["lives"]
    return {"evolve_s": wall, "evolve_cpu_s": cpu, "evolve_vs_plain": steps / during / wall,
            "evolve_vs_plain_before": steps / plain_wall / wall, "evolve_plain_during": during,
            "evolve_plain_lives": lives,
            "evolve_cpu_vs_plain": steps / plain_cpu / cpu, "evolve_champion": champ["program"],
            "evolve_champion_hits": champ["hits"], "evolve_steps": steps, "evolve_workers": workers,
            "evolve_plain_before_s": steps / plain_wall, "evolve_plain_cpu_s": steps / plain_cpu,
            "evolve_shape": (s.population, s.generations, s.steps)}


def _options(beside: dict) -> str:
    return " ".join(f"--{k.replace('_', '-')} {v}" for k, v in beside.items())


def _beside_text(base: dict, e: dict) -> str:
    return (f"beside it, the same with {e['options']}: {e['evolve_s']:.0f} s wall, "
            f"{e['evolve_s'] / base['evolve_s']:.2f}x the default's, {e['evolve_cpu_s']:.0f} s CPU, "
            f"champion {e['evolve_champion_hits']} hits")


def _evolve_text(e: dict) -> str:
    steps, wall, during = e["evolve_steps"], e["evolve_s"], e["evolve_plain_during"]
    population, generations, life = e["evolve_shape"]
    return (f"paper-scale evolution ({population} x {generations} x {life} = {steps:,} move steps, "
            f"{e['evolve_workers']} workers): {wall:.0f} s wall, {e['evolve_cpu_s']:.0f} s CPU, "
            f"champion {e['evolve_champion_hits']} hits\n"
            f"  the plain loop, {e['evolve_plain_lives']} lives between its generations: "
            f"{during:,.0f} steps/s, would take {steps / during:,.0f} s wall "
            f"({steps / during / 3600:.1f} h): {e['evolve_vs_plain']:.0f}x faster\n"
            f"  the plain loop of the table (its fastest round) would take "
            f"{e['evolve_plain_before_s']:,.0f} s wall: {e['evolve_vs_plain_before']:.0f}x faster; "
            f"{e['evolve_plain_cpu_s']:,.0f} s CPU: {e['evolve_cpu_vs_plain']:.0f}x less CPU")
