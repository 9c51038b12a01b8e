"""``khepera-s2r deploy``: run a program on the robot over ``SerialRobot``, through the shared
episode loop (``control.episode``), logging to MCAP as it goes. ``deploy`` runs it; ``run`` is the
command (the program, the period a champion was evolved at, the default log), ``text`` its line.

Deploy: every complete step is logged, numbered from 0 without gaps (a failed look at the
encoders or the tracker only leaves its fields empty); a step whose exchange fails is tried again
at the next period (the robot keeps its last command meanwhile); only a link that has answered
nothing for ``link_timeout_s``, or a port that vanished, ends the run: the motors are told to
stop, the log is closed, and ``LinkError`` is raised. Ctrl-C and SIGTERM stop the motors and
finish the log. The step is planned for the line's baud first (``hardware.linetime``: a longer
period, the encoders and the speed read-back on alternate steps, or a refusal).
"""

from __future__ import annotations

import datetime as dt
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

from ..control.episode import RealTime, Steps, run_episode
from ..control.perceptron import Detectors, detectors_source, program_detectors
from ..control.program import Program
from ..control.runner import Runner
from ..errors import InputError
from ..hardware.linetime import KHEPERA_BAUDS, StepPlan, plan_step
from ..hardware.serial_robot import SerialRobot
from ..live import serving
from ..logbook.writer import LogWriter
from ..paths import LOGS
from ..robot import profile


def link_summary(robot: SerialRobot) -> dict:
    """The driver's running totals, as each step record carries them."""
    s = robot.stats
    nan = lambda v: None if math.isnan(v) else round(v, 3)   # noqa: E731
    return {"round_trips": s.round_trips, "retries": s.retries,
            "errors": sum(s.errors.values()) + s.failures,
            "latency_ms_p50": nan(s.latency_p50_ms), "latency_ms_p95": nan(s.latency_p95_ms),
            "latency_ms_max": nan(s.latency_max_ms), "speed_checks": s.speed_checks,
            "repairs": s.repairs, "line_use": s.line_use}


def check_period(period_s: float, seconds: float) -> None:
    if not (math.isfinite(period_s) and period_s > 0):
        raise InputError("--period", f"must be seconds > 0, got {period_s!r}")
    if not (math.isfinite(seconds) and seconds > 0):
        raise InputError("--seconds", f"must be seconds > 0, got {seconds!r}")


def open_logged(port: str, baud: int | None, log_path, kind: str, meta: dict, probe: bool,
          overwrite: bool, live=None):
    """The robot and its log (teed to ``live``); the robot is closed again if the log cannot be
    opened."""
    robot = SerialRobot(port, baud)
    try:
        if probe:
            meta["truth"] = "simulated robot" if robot.truth() else "none"
        return robot, LogWriter(log_path, kind, {"port": port, "baud": robot.baud} | meta,
                                overwrite=overwrite, tee=live)
    except BaseException:
        robot.close()
        raise


def period_warning(plan: StepPlan, evolved: tuple[float, float] | None, seconds: float) -> str | None:
    """One line when ``plan`` runs at a period outside those the champion was evolved at (its
    period, or with --vary robot the range its envelope drew from; None for a program with no
    recorded period), naming the fix."""
    if evolved is None or evolved[0] - 1e-9 <= plan.period_s <= evolved[1] + 1e-9:
        return None
    evolved_period_s = evolved[0]
    at = f"{evolved[0]:.2f}" + (f"-{evolved[1]:.2f}" if evolved[1] > evolved[0] else "")
    head = (f"deploy: the link plan runs at {plan.period_s:.2f} s but the champion was evolved at "
            f"{at} s: evolve it with --period {plan.period_s:g}")
    if plan.period_s != plan.asked_period_s:   # the line lengthened it: a faster one would not
        faster = [b for b in KHEPERA_BAUDS if b > plan.baud
                  and plan_step(evolved_period_s, b, seconds).period_s == evolved_period_s]
        return head + (f", or deploy at --baud {faster[0]} (the robot's jumper too)" if faster
                       else ", or deploy at a faster baud")
    return head + f", or deploy with --period {evolved_period_s:g}"


def deploy(program: Program, detectors: Detectors, port: str, baud: int | None, seconds: float,
           period_s: float, log_path: str | Path, metadata: dict, arena, seed: int = 0,
           link_timeout_s: float = 5.0, echo=print, keep_period: bool = False,
           overwrite: bool = False, live=None,
           evolved_periods: tuple[float, float] | None = None) -> dict:
    """Run ``program`` on the robot at ``port`` for ``seconds``; ``arena`` is the one the robot
    is in (for the log's scene and, with ground truth, lamp distances). ``seed`` is the life
    seed: given the fake robot's seed too, the controller's random moves are those ``simulate``
    draws with that seed. The period is planned for the line first (``linetime.plan_step``): it
    may be lengthened, or with ``keep_period`` refused. ``live``: a ``live.Live`` server that
    gets every message of the log as it is written. ``evolved_periods``: the periods the
    champion was evolved at (lowest, highest); a plan that runs at another is warned of on
    stderr, with the fix."""
    check_period(period_s, seconds)
    plan = plan_step(period_s, profile().baud if baud is None else baud, seconds, keep_period)
    warning = period_warning(plan, evolved_periods, seconds)
    if warning:
        print(warning, file=sys.stderr)
    period_s = plan.period_s
    meta = {"program": str(program), "period_s": period_s, "seconds": seconds, "seed": seed,
            "link_plan": plan.as_dict()}
    robot, log = open_logged(port, baud, log_path, "deploy", meta | metadata, True, overwrite, live)
    echo(plan.describe())
    ep, end, t0 = None, "link lost", time.monotonic_ns()
    try:
        log.write_scene(0, arena.describe())
        robot.set_encoders(0, 0)
        steps_record = Steps(log, arena, link=lambda: link_summary(robot),
                             encoders_at=plan.encoders_at,
                             check=(plan.check_at, "speed check", robot.check_speed))
        ep = run_episode(robot, Runner(program, detectors, seed),
                         RealTime(period_s, link_timeout_s, echo), steps_record, seconds=seconds)
        end = ep.end
        if ep.error:
            raise ep.error
    finally:
        steps = ep.steps if ep else 0
        try:
            robot.close()
        finally:
            try:
                log.write_event(time.monotonic_ns() - t0, "FATAL" if end == "link lost" else "INFO",
                                f"deploy {end} after {steps} steps; motors told to stop")
            finally:
                log.close()
    return {"steps": steps, "overruns": ep.overruns, "end": end, "link": asdict(robot.stats),
            "log": str(log_path)}


def evolved_period(program_file) -> tuple[float, float] | None:
    """The periods a champion.json says its program was evolved at, lowest and highest: its
    period, up to x (1 + envelope_period) with --vary robot (a .sexp says none)."""
    if not str(program_file).lower().endswith(".json"):
        return None
    from ..files import load_json
    settings = load_json(program_file).get("settings")
    settings = settings if isinstance(settings, dict) else {}
    period, spread = settings.get("period_s"), settings.get("envelope_period", 0.0)
    if not (isinstance(period, (int, float)) and period > 0):
        return None
    robot = "robot" in str(settings.get("vary", "")).split(",")
    spread = spread if robot and isinstance(spread, (int, float)) and spread > 0 else 0.0
    return float(period), float(period) * (1 + spread)


def run(program_file, port: str, baud: int | None = None, seconds: float = 60.0,
        period_s: float = 0.1, log_path=None, perceptrons=None, calibration=None,
        arena_name: str = "paper", seed: int = 0, keep_period: bool = False,
        overwrite: bool = False, live_address: str | None = None) -> dict:
    """``deploy`` of the program in ``program_file`` (a .sexp or a champion.json), logged to
    ``log_path`` or ``logs/deploy-<time>.mcap`` and served live at ``live_address`` if given."""
    from ..sim.arena import load_arena   # the arena file only: ``deploy`` itself needs no sim

    prog = Program.load(program_file)
    det = program_detectors(program_file, perceptrons, calibration)
    evolved = evolved_period(program_file)
    log = log_path or LOGS / f"deploy-{dt.datetime.now():%Y%m%d-%H%M%S}.mcap"
    meta = {"perceptrons": detectors_source(program_file, perceptrons),
            "calibration": str(calibration or ""), "arena": arena_name}
    with serving(live_address) as live:
        return deploy(prog, det, port, baud, seconds, period_s, log, meta, load_arena(arena_name),
                      seed, keep_period=keep_period, overwrite=overwrite, live=live,
                      evolved_periods=evolved)


def text(res: dict) -> str:
    link = res["link"]
    return (f"deploy {res['end']}: {res['steps']} steps, {res['overruns']} period overruns, "
            f"{link['round_trips']} round trips, {link['retries']} retries; log: {res['log']}")
