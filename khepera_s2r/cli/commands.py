"""Each command: its parsed arguments into its job's ``run``, then the job's ``text`` (or the
result's JSON) on stdout."""

from __future__ import annotations

import json

from ..errors import InputError


def _json(obj) -> None:
    print(json.dumps(obj, indent=1))


def cmd_sense(args) -> None:
    from ..jobs import sense
    out = sense.run(args.pose, args.arena, args.seed, noise=not args.no_noise)
    _json(out) if args.json else print(sense.text(out))


def cmd_arena(args) -> None:
    from ..jobs import arenas
    if args.arena is None:
        print(arenas.listing())
        return
    arena = arenas.run(args.arena, args.png)
    _json(arena.describe()) if args.json else print(arenas.text(arena))


def cmd_bench(args) -> None:
    from ..jobs import bench
    # a run takes minutes: each part is printed as it is measured, which is ``bench.text``
    beside = {k: v for k, v in (("vary", args.vary), ("validate_dynamic", args.validate_dynamic))
              if v is not None}
    bench.run(args.steps, args.robots, args.programs, args.workers, args.profile, args.evolve,
              args.tracking, args.log_reading, echo=print, beside=beside)


def cmd_train(args) -> None:
    from ..jobs import train
    print(train.text(train.run(args.arena, args.samples, args.seed, args.epochs, args.out,
                               args.force, args.start, args.seeds, args.choose_by)))


def cmd_simulate(args) -> None:
    from ..jobs import simulate
    lived = simulate.run(args.program, args.arena, args.steps, args.seed, args.pose, args.period,
                         args.mode, args.perceptrons, args.calibration, args.log, args.force,
                         args.task, args.live)
    _json(lived.summary) if args.json else print(simulate.text(lived))


def cmd_evolve(args) -> None:
    from dataclasses import fields

    from ..evolve.settings import Settings
    from ..jobs import evolve

    # Options left out are None: a fresh run takes the defaults, a resumed one the checkpoint's.
    given = {f.name: getattr(args, f.name) for f in fields(Settings)
             if getattr(args, f.name, None) is not None}
    print(evolve.text(evolve.run(given, args.arena, args.perceptrons, args.out, args.resume,
                                 args.workers, args.scheduler, not args.quiet, args.live,
                                 args.envelope)))


def cmd_assess(args) -> None:
    from ..jobs import assess
    result = assess.run(args.programs, args.arena, args.steps, args.trials, args.random,
                        args.seed, args.vary, args.silence, args.mode, args.period,
                        args.transfer, args.plots, args.workers, args.perceptrons,
                        args.calibration, args.task, args.force, args.envelope)
    _json(result) if args.json else print(assess.text(result))


def cmd_fake_robot(args) -> None:
    from ..fake.settings import FakeSettings, LineFaults
    from ..jobs import fake_robot
    from ..sim.world import parse_pose

    faults = LineFaults(drop=args.drop, corrupt=args.corrupt, direction=args.fault_direction,
                        latency_s=args.latency, stall_at_s=args.stall_at,
                        stall_for_s=args.stall_for, disconnect_at_s=args.disconnect_at)
    settings = FakeSettings(arena=args.arena, pose=parse_pose(args.pose), seed=args.seed,
                            lamps=None if args.lamps is None else args.lamps == "on",
                            noise=not args.no_noise, faults=faults, baud=args.baud,
                            line_time=args.line_time == "on")
    print(fake_robot.text(fake_robot.run(settings, args.live)), flush=True)


def cmd_deploy(args) -> None:
    from ..jobs import deploy
    print(deploy.text(deploy.run(args.program, args.port, args.baud, args.seconds, args.period,
                                 args.log, args.perceptrons, args.calibration, args.arena,
                                 args.seed, args.keep_period, args.force, args.live)))


def cmd_record(args) -> None:
    from ..jobs import record
    from ..sim.world import parse_pose
    pose = parse_pose(args.pose) if args.pose else None
    print(record.text(record.run(args.port, args.baud, args.seconds, args.label, args.motion,
                                 args.out, overwrite=args.force, pose=pose)))


def cmd_calibrate(args) -> None:
    from ..jobs import calibration
    result = calibration.run(args.recordings, args.out, args.perceptrons)
    _json(result.summary()) if args.json else print(calibration.text(result))


def cmd_fit_room(args) -> None:
    from ..jobs import room
    result = room.run(args.recordings, args.out, args.arena, args.plot)
    _json(result.summary()) if args.json else print(room.text(result))


def cmd_review(args) -> None:
    from ..jobs import review
    if args.serve and len(args.logs) != 1:
        raise InputError("--serve", "serves exactly one log")
    result = review.run(args.logs, args.plots, args.video, args.repair, args.force)
    _json(result) if args.json else print(review.text(result), flush=True)
    if args.serve:   # until Ctrl-C or SIGTERM, which end it normally
        from ..live import serve_log, stop_on_signals
        serve_log(args.logs[0], args.serve, stop_on_signals())


def cmd_markers(args) -> None:
    from ..jobs import film
    print(film.markers_text(*film.markers(args.out, args.tracking, args.force)))


def cmd_film(args) -> None:
    from ..jobs import film
    filmed = film.run(args.log, args.out, args.camera, args.tracking, args.seed, args.lead,
                      args.seconds, args.chessboard, args.views, not args.quiet)
    _json(filmed.summary) if args.json and not filmed.chessboard else print(film.text(filmed))


def cmd_track(args) -> None:
    from ..jobs import track
    if args.calibrate_camera:
        res = track.calibrate(args.calibrate_camera, args.out, args.video, args.into, args.truth)
        _json(res) if args.json else print(track.calibrate_text(res))
        return
    tracked = track.run(args.video, args.out, args.camera, args.tracking, args.into, args.offset,
                        args.truth, args.picture, args.picture_frame, not args.quiet, args.force)
    _json(tracked.summary) if args.json else print(track.text(tracked))
