"""The command line: every command's options (by section), the bounds shared options keep
(checked once, after parsing), and usage errors in one line."""

from __future__ import annotations

import argparse
import os

from .commands import (cmd_arena, cmd_assess, cmd_bench, cmd_calibrate, cmd_deploy, cmd_evolve,
                       cmd_fake_robot, cmd_film, cmd_fit_room, cmd_markers, cmd_record, cmd_review,
                       cmd_sense, cmd_simulate, cmd_track, cmd_train)


class Parser(argparse.ArgumentParser):
    """Usage errors in one line: the command, the problem and where the help is; exit 2.
    Subcommand parsers are of this class too (``add_subparsers`` uses the parent's class)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# Bounds of options that mean the same in every command, checked once after parsing (so a new
# command's --steps or --period is covered without repeating them): counts, then seconds.
AT_LEAST = {"steps": 1, "generations": 1, "population": 2, "samples": 1, "epochs": 1,
            "trials": 1, "workers": 1, "robots": 1, "random": 0, "seed": 0, "baud": 1}
POSITIVE_SECONDS = ("period", "period_s", "seconds")


def check_bounds(parser: argparse.ArgumentParser, args) -> None:
    for name, lo in AT_LEAST.items():
        v = getattr(args, name, None)
        for one in v if isinstance(v, list) else [v]:   # a list option: each of its values
            if one is not None and one < lo:
                parser.error(f"argument --{name}: must be at least {lo}, got {one}")
    for name in POSITIVE_SECONDS:
        v = getattr(args, name, None)
        if v is not None and not 0 < v < float("inf"):
            parser.error(f"argument --{name.removesuffix('_s')}: must be a positive number of "
                         f"seconds, got {v}")


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="khepera-s2r", description=(
        "Evolve neurogenetic controllers for the Khepera robot in simulation and run them on the robot."))
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    ap.commands = sub.choices   # name -> its parser, for check_bounds

    def add(name, fn, help_):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.set_defaults(fn=fn)
        return sp

    for section in (_simulator_commands, _evolution_commands, _hardware_commands,
                    _calibration_commands, _review_commands, _camera_commands, _bench_commands):
        section(add)
    return ap


def _counts(text: str) -> list[int]:
    """``100`` or ``50,100,400``: positive robot counts."""
    try:
        counts = [int(v) for v in text.split(",")]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"expected positive robot counts like 100 or 50,100,400, got {text!r}")
    return counts


def _output(sp, *flags, kind: str = "file", **kw) -> None:
    """An option naming what the command writes (a file, or a folder of files), claimed in
    ``main`` before any work by ``files.claim``; the command takes ``--force``. (evolve's run
    folder is not one: it must be new or empty, and ``--resume`` continues it.)"""
    action = sp.add_argument(*flags, **kw)
    sp.set_defaults(outputs=(sp.get_default("outputs") or []) + [(action.dest, kind)])
    if "--force" not in sp._option_string_actions:
        sp.add_argument("--force", action="store_true",
                        help="replace outputs that exist (refused without it)")


def _live_option(sp, what: str) -> None:
    from ..live import DEFAULT
    sp.add_argument("--live", nargs="?", const=DEFAULT, metavar="[HOST:]PORT",
                    help=f"also serve {what} to Foxglove as it happens (ws://localhost:8765 "
                    f"without a value; binds 127.0.0.1 unless a HOST is given)")


def _task_option(sp, default="lamps"):
    sp.add_argument("--task", choices=("lamps", "avoid"), default=default,
                    help="lamps: find the lamps (the paper's, the default); avoid: explore "
                    "without collisions")


def _simulator_commands(add) -> None:
    """The simulator: a sensor frame, the arenas."""
    sp = add("sense", cmd_sense, "print one sensor frame of the simulated robot at a pose")
    sp.add_argument("--pose", required=True, help="X,Y,DEG: metres from the lower-left inner corner, heading CCW from +x")
    sp.add_argument("--arena", default="paper", help="built-in arena name or arena TOML file")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--no-noise", action="store_true", help="noise-free readings")
    sp.add_argument("--json", action="store_true")

    sp = add("arena", cmd_arena, "list the built-in arenas, or show one (walls, obstacles, lamps, lights)")
    sp.add_argument("arena", nargs="?", help="built-in arena name or arena TOML file")
    sp.add_argument("--json", action="store_true")
    _output(sp, "--png", help="draw the arena from above into this PNG file")


def _evolution_commands(add) -> None:
    """Evolution: perceptrons, one life, the generational loop, assessment."""
    sp = add("train-perceptrons", cmd_train, "train the eight condition perceptrons on simulated frames")
    sp.add_argument("--arena", default="paper")
    sp.add_argument("--samples", type=int, default=2000)
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--epochs", type=int, default=100, help="passes of the delta rule over the data")
    sp.add_argument("--start", metavar="FILE", help="start from these weights: a perceptron file or "
                    "a champion.json (the perceptrons it was evolved with), e.g. to retrain them in "
                    "a room fit-room identified (default: zeros)")
    sp.add_argument("--seeds", type=int, default=1, metavar="K", help="with --choose-by: train "
                    "with seeds SEED..SEED+K-1 and keep the best for that program")
    sp.add_argument("--choose-by", metavar="PROGRAM", help="a .sexp or champion.json: keep the "
                    "training under which it finds the most lamps in the arena (20 lives)")
    _output(sp, "--out", help="default calibration/trained-ARENA-seedS.json; "
            "calibration/default.json is what every command uses")

    sp = add("simulate", cmd_simulate, "run one simulated life of a program; print fitness, hits, collisions")
    sp.add_argument("program", help="a .sexp program or a champion.json")
    sp.add_argument("--arena", default="paper")
    sp.add_argument("--steps", type=int, default=2000)
    sp.add_argument("--seed", type=int, default=0, help="start pose (unless --pose) and noise")
    sp.add_argument("--pose", help="X,Y,DEG start pose instead of a random one")
    sp.add_argument("--period", type=float, default=0.1, help="control period in seconds")
    sp.add_argument("--mode", choices=("kinematic", "dynamic"), default="kinematic")
    sp.add_argument("--perceptrons", help="perceptron file (default: the ones a champion.json "
                    "carries, else calibration/default.json)")
    sp.add_argument("--calibration", help="a room calibration file (refit thresholds)")
    _output(sp, "--log", help="write the life to this MCAP file")
    sp.add_argument("--json", action="store_true")
    _task_option(sp)
    _live_option(sp, "the life (lived at its period on the wall clock)")

    sp = add("evolve", cmd_evolve, "evolve a controller (one that transfers by default; "
             "--vary none: the paper's run)")
    # no defaults here: with --resume, an option left out is taken from the checkpoint
    sp.add_argument("--population", type=int, help="default 100")
    sp.add_argument("--generations", type=int, help="default 100; with --resume, a larger N "
                    "extends the run")
    sp.add_argument("--steps", type=int, help="move steps per life (default 2000)")
    sp.add_argument("--seed", type=int, help="default 0")
    sp.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local worker processes")
    sp.add_argument("--arena", help="default paper")
    sp.add_argument("--perceptrons", help="perceptron file, or a champion.json (its perceptrons; "
                    "default calibration/default.json)")
    sp.add_argument("--out", help="results folder (default runs/evolve-seedS), new or empty")
    sp.add_argument("--resume", metavar="DIR", help="continue the evolution in DIR with its "
                    "checkpoint's settings")
    sp.add_argument("--scheduler", metavar="ADDRESS", help="evaluate on this Dask cluster")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    _task_option(sp, default=None)
    sp.add_argument("--vary", metavar="none|lamps|robot|lamps,robot",
                    help="lamps: a random lamp layout every generation; robot: every life a robot "
                    "of its own from the envelope (--envelope); either way the champion is chosen "
                    "on validation lives (default lamps,robot with --validate-dynamic 4 for the "
                    "lamp task: a champion that transfers; none: the paper's exact run)")
    sp.add_argument("--envelope", metavar="FILE", help="what --vary robot varies, and how far "
                    "(default hardware/envelope.toml)")
    sp.add_argument("--validate-dynamic", type=int, metavar="N",
                    help="choose the champion among the 3 best on the 20 validation lives, N of "
                    "those lives lived again in the dynamic mode (the URDF in Bullet), their "
                    "fitness in the mean (default 4 for the lamp task without --vary, else 0)")
    sp.add_argument("--trials", type=int, metavar="K",
                    help="lives per program per generation; fitness is their mean (default 1)")
    sp.add_argument("--collision-price", type=float, metavar="H",
                    help="the hits a collision costs in the lamp task's fitness (default: the "
                    "paper's w1 = 1, 1/200 of a hit in a 2000-step life)")
    sp.add_argument("--period", type=float, dest="period_s", metavar="S",
                    help="control period of every life in seconds (default 0.1; the period a "
                    "slow link will run, e.g. 0.15 at 9600 baud)")
    sp.add_argument("--function-set", choices=("fixed", "coevolve"),
                    help="fixed (default): every program uses the trained perceptrons; coevolve: "
                    "each individual carries its own eight, from the trained ones, varied with its "
                    "program, and champion.json carries the champion's")
    _live_option(sp, "each generation, then the champion's replay")

    sp = add("assess", cmd_assess, "compare programs on held-out trials against random programs")
    sp.add_argument("programs", nargs="+", help=".sexp programs or champion.json files")
    sp.add_argument("--arena", default="paper")
    sp.add_argument("--steps", type=int, default=2000)
    sp.add_argument("--trials", type=int, default=20)
    sp.add_argument("--random", type=int, help="random programs to compare with (default 100; "
                    "0 in the dynamic mode)")
    sp.add_argument("--seed", type=int, default=0, help="the evolution seed whose held-out trials to use")
    sp.add_argument("--vary", default="none", metavar="none|lamps|robot|lamps,robot",
                    help="lamps: every trial in a new lamp layout in the open; robot: every life a "
                    "robot of its own from the envelope (default: the arena and robot as they are)")
    sp.add_argument("--envelope", metavar="FILE", help="what --vary robot varies, and how far "
                    "(default hardware/envelope.toml)")
    sp.add_argument("--silence", action="append", default=[], metavar="target|obstacle",
                    help="also run the programs with these detectors never firing (repeatable)")
    sp.add_argument("--mode", choices=("kinematic", "dynamic"),
                    help="motion mode of the lives (default kinematic, what evolution sees)")
    sp.add_argument("--period", type=float, default=0.1, help="control period in seconds")
    sp.add_argument("--transfer", action="store_true",
                    help="the same lives in the kinematic mode, the dynamic mode and at the "
                    "period the deploy plan runs at 9600 baud (same seconds), side by side")
    _output(sp, "--plots", kind="folder", metavar="DIR",
            help="write distance.png (the paper's Figure 8) into DIR")
    sp.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    sp.add_argument("--perceptrons", help="perceptron file for every program (default: each "
                    "champion.json's own, else calibration/default.json, which random programs have)")
    sp.add_argument("--calibration")
    sp.add_argument("--json", action="store_true")
    _task_option(sp)


def _hardware_commands(add) -> None:
    """The robot: the fake robot, deploy, record."""
    sp = add("fake-robot", cmd_fake_robot, "serve a simulated Khepera on a pseudo-terminal "
             "until SIGINT/SIGTERM; the first line printed is 'PORT /dev/pts/N'")
    sp.add_argument("--arena", default="paper", help="built-in arena name or arena TOML file")
    sp.add_argument("--pose", default="0.5,0.5,0", help="X,Y,DEG: the start pose (metres, degrees)")
    sp.add_argument("--seed", type=int, default=0, help="seeds sensor, motor and line-fault noise")
    sp.add_argument("--lamps", choices=("on", "off"), help="switch every lamp (default: as the arena says)")
    sp.add_argument("--no-noise", action="store_true", help="noise-free sensors and motors")
    sp.add_argument("--baud", type=int, help="the robot's baud rate (default from hardware/khepera.toml)")
    sp.add_argument("--line-time", choices=("on", "off"), default="on",
                    help="on: each byte takes its time at the baud rate, both ways, as on a cable; "
                    "off: answer at memory speed")
    sp.add_argument("--drop", type=float, default=0.0, metavar="P",
                    help="probability that each byte is lost (see --fault-direction)")
    sp.add_argument("--corrupt", type=float, default=0.0, metavar="P",
                    help="probability that each byte turns into another (see --fault-direction)")
    sp.add_argument("--fault-direction", choices=("in", "out", "both"), default="in",
                    help="which bytes --drop and --corrupt hit: in (robot to host, the default), "
                    "out (host to robot) or both")
    sp.add_argument("--latency", type=float, default=0.0, metavar="S", help="seconds added before each reply")
    sp.add_argument("--stall-at", type=float, metavar="T",
                    help="the line goes dead T s after start (commands and replies lost) ...")
    sp.add_argument("--stall-for", type=float, metavar="S", help="... for S seconds")
    sp.add_argument("--disconnect-at", type=float, metavar="T",
                    help="the device vanishes T s after start: the pty closes and the command ends")
    _live_option(sp, "the arena and the robot's true pose")

    sp = add("deploy", cmd_deploy, "run a program on the robot (or the fake robot) over serial, logging to MCAP")
    sp.add_argument("program", help="a .sexp program or a champion.json")
    sp.add_argument("--port", required=True, help="serial port or pyserial URL (/dev/ttyUSB0, /dev/pts/N, khepera-sim://...)")
    sp.add_argument("--baud", type=int, help="default from hardware/khepera.toml")
    sp.add_argument("--perceptrons", help="perceptron file (default: the ones a champion.json "
                    "carries, else calibration/default.json)")
    sp.add_argument("--calibration", help="a room calibration file (refit thresholds)")
    sp.add_argument("--seconds", type=float, default=60.0, help="seconds to run (default 60); Ctrl-C or SIGTERM stops it sooner")
    sp.add_argument("--period", type=float, default=0.1, help="control period in seconds; "
                    "lengthened if the line cannot hold a step at this baud (said at start)")
    sp.add_argument("--keep-period", action="store_true",
                    help="refuse, naming the fix, rather than lengthen the period")
    sp.add_argument("--arena", default="paper", help="the arena the robot is in (log scene, lamp distances)")
    sp.add_argument("--seed", type=int, default=0, help="the controller's random moves")
    _output(sp, "--log", help="MCAP file (default logs/deploy-<time>.mcap in the clone)")
    _live_option(sp, "the log")

    sp = add("record", cmd_record, "record the robot's sensor frames for calibration")
    sp.add_argument("--port", required=True)
    sp.add_argument("--baud", type=int)
    sp.add_argument("--seconds", type=float, required=True)
    sp.add_argument("--label", required=True, help="ambient, target-front, target-left, target-right or target-back")
    sp.add_argument("--motion", choices=("still", "spin"), default="still")
    sp.add_argument("--pose", metavar="X,Y,DEG", help="where you put the robot (metres from the "
                    "arena's lower-left inner corner, heading CCW from +x): each frame's odometry "
                    "is then a pose in the arena, which fit-room needs")
    _output(sp, "--out", required=True, metavar="FILE.mcap")


def _calibration_commands(add) -> None:
    """Calibration for a room."""
    sp = add("calibrate", cmd_calibrate, "refit the perceptron thresholds for a room from record logs "
             "(ambient light, lamp off; optionally lamp on at a labelled bearing)")
    sp.add_argument("recordings", nargs="+", metavar="RECORDING.mcap", help="logs of 'khepera-s2r record'")
    sp.add_argument("--perceptrons", help="perceptron file to refit, or a champion.json (the "
                    "perceptrons it carries; default calibration/default.json)")
    _output(sp, "--out", required=True, metavar="FILE.json", help="the room's calibration file, "
            "e.g. calibration/ROOM.json (with --force, replaced only by a successful run)")
    sp.add_argument("--json", action="store_true", help="print the refit as JSON")

    sp = add("fit-room", cmd_fit_room, "identify a room's light (ambient, windows, point lights) from "
             "record logs made with --pose and --motion spin, and write it as an arena file")
    sp.add_argument("recordings", nargs="+", metavar="RECORDING.mcap", help="logs of 'khepera-s2r "
                    "record --pose X,Y,DEG --motion spin', the lamps off, best at three places or more")
    sp.add_argument("--arena", default="paper", help="the arena recorded in: its walls and lamps go "
                    "into the file (default paper)")
    _output(sp, "--out", required=True, metavar="ROOM.toml", help="the fitted room's arena file")
    _output(sp, "--plot", metavar="FILE.png", help="measured against predicted readings by heading")
    sp.add_argument("--json", action="store_true", help="print the fit as JSON")


def _review_commands(add) -> None:
    """Looking back at logs."""
    sp = add("review", cmd_review, "summarise MCAP logs; plots, a top-down video, repair of a torn log")
    sp.add_argument("logs", nargs="+", metavar="LOG.mcap")
    sp.add_argument("--json", action="store_true", help="the summary as one JSON object")
    _output(sp, "--plots", kind="folder", metavar="DIR", help="write PNG plots into DIR")
    _output(sp, "--video", metavar="FILE.mp4", help="render a top-down video")
    _output(sp, "--repair", metavar="OUT.mcap", help="write an indexed copy of what was recovered")
    sp.add_argument("--serve", metavar="[HOST:]PORT", help="then play the log to Foxglove at its "
                    "own pace (ws://localhost:PORT) until Ctrl-C")


def _camera_commands(add) -> None:
    """The overhead camera: markers, a synthetic film, tracking."""
    sp = add("markers", cmd_markers, "print the ArUco markers of hardware/tracking.toml at true size")
    _output(sp, "--out", required=True, metavar="SHEET.png|pdf")
    sp.add_argument("--tracking", help="marker set-up (default hardware/tracking.toml)")

    sp = add("film", cmd_film, "film a logged run with a synthetic overhead camera (or a chessboard "
             "for --calibrate-camera)")
    sp.add_argument("log", nargs="?", metavar="LOG.mcap", help="a simulate or deploy log")
    _output(sp, "--out", required=True, metavar="VIDEO.mp4")
    sp.add_argument("--camera", help="camera set-up: overhead (default), hd, tilted, or a JSON file")
    sp.add_argument("--tracking", help="marker set-up (default hardware/tracking.toml)")
    sp.add_argument("--seed", type=int, default=0, help="sensor noise")
    sp.add_argument("--lead", type=float, default=1.0, help="seconds filmed before the log's first step")
    sp.add_argument("--seconds", type=float, help="film only this much of the log")
    sp.add_argument("--chessboard", action="store_true", help="film a chessboard at many poses instead")
    sp.add_argument("--views", type=int, default=30, help="chessboard poses")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.add_argument("--json", action="store_true")

    sp = add("track", cmd_track, "track the robot in an overhead video; merge it into a deploy log")
    sp.add_argument("video", nargs="?", metavar="VIDEO")
    _output(sp, "--out", required=True, metavar="FILE",
            help="track.mcap, merged.mcap with --into, camera.json with --calibrate-camera")
    sp.add_argument("--camera", metavar="camera.json", help="lens intrinsics (track --calibrate-camera)")
    sp.add_argument("--tracking", help="marker set-up (default hardware/tracking.toml)")
    sp.add_argument("--into", metavar="DEPLOY.mcap", help="write a copy of this deploy log with the tracked pose")
    sp.add_argument("--offset", type=float, metavar="S",
                    help="video time of the log's time zero, instead of aligning the clocks")
    sp.add_argument("--truth", metavar="LOG.mcap",
                    help="compare the track with this log's true pose (a filmed simulation)")
    _output(sp, "--picture", metavar="FRAME.png", help="draw what the tracker saw in one frame")
    sp.add_argument("--picture-frame", type=int, metavar="N", help="which frame (default: two thirds in)")
    sp.add_argument("--calibrate-camera", metavar="CHESSBOARD_VIDEO",
                    help="measure the lens from a chessboard video (9x6 inner corners, 25 mm squares)")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.add_argument("--json", action="store_true")


def _bench_commands(add) -> None:
    """Speed."""
    sp = add("bench", cmd_bench, "measure simulator and evolution speed (robot move steps per second)")
    sp.add_argument("--steps", type=int, default=1000, help="move steps per robot")
    sp.add_argument("--robots", type=_counts, default=[100], metavar="N[,N...]",
                    help="robots in the batched world; several sizes give the scaling table")
    sp.add_argument("--programs", metavar="FILE",
                    help="time these programs (checkpoint.json, champion.json, or S-expressions one per line)")
    sp.add_argument("--profile", action="store_true", help="where a batched step's time goes")
    sp.add_argument("--evolve", action="store_true", help="also time a paper-scale evolution (minutes)")
    sp.add_argument("--vary", metavar="none|lamps|robot|lamps,robot",
                    help="with --evolve, also time the evolution with this --vary beside the "
                    "default one, and their ratio")
    sp.add_argument("--validate-dynamic", type=int, metavar="N",
                    help="with --evolve, the same for this --validate-dynamic (with --vary or alone)")
    sp.add_argument("--workers", type=int, default=2, help="workers for the pool row and --evolve")
    sp.add_argument("--tracking", action="store_true",
                    help="also time the overhead-camera tracker on a 640x480 video (frames/s)")
    sp.add_argument("--log-reading", action="store_true",
                    help="also time reading an hour's log at 10 Hz (36,000 steps)")
