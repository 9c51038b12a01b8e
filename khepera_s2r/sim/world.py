"""A PyBullet world holding one or many robots that neither see nor touch each other, and the
single simulated robot that implements the robot contract.

Two motion modes:
- ``kinematic``: differential-drive integration along the exact arc, contacts resolved against
  the arena's solids in 2-D (the robot is pushed out along the surface normal, so it slides along
  walls). Robots are not bodies in the world; only the arena's solids are, for the ray casts.
- ``dynamic``: each robot is the URDF, its wheels driven by velocity motors, Bullet contacts and
  friction, physics at ``physics_hz`` (``dynamic.Bodies``: each robot in a Bullet world of its own).

One move step is one control period: ``read()``, ``drive()``, then ``advance(period)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..robot import Frame, Profile, Robot, Truth, profile as default_profile
from ..tasks import make_task
from ..seeding import MOTOR, SENSE, NoiseBank, as_seed, child
from .arena import OBSTACLE_GROUP, Arena, build_bodies
from .bullet import pb
from ..compiled import plain
from .contacts import ContactWork, Contacts, KeptDistances, Robots, contact_buffers, onsets
from .dynamic import ROBOT_GROUP, Bodies
from .envelope import Envelope, draw
from .motion import MoveWork, command, drive_of, move, move_buffers, push_all_free, velocities
from .sensors import Mounts, ReadRows, Sensors, read_rows, read_rows_buffers

CONTACT_EPS_M = 1e-6
PUSHES = 3   # push-outs per move piece at most: a push may reach another solid
MODES = ("kinematic", "dynamic")


@dataclass
class Events:
    collision: np.ndarray   # (N,) bool: onset of contact this step


class StepBuffers(NamedTuple):
    """What a step's kernels fill, for the world's N robots."""
    read: ReadRows         # ``sensors.read_rows``
    move: MoveWork         # ``motion.move``
    contact: ContactWork   # ``contacts.push_free``


class World:
    def __init__(self, arena: Arena, n: int = 1, mode: str = "kinematic", noise: bool = True,
                 physics_hz: float = 100.0, profile: Profile | None = None,
                 envelope: Envelope | None = None):
        if mode not in MODES:
            raise InputError("mode", f"unknown motion mode {mode!r} (expected {' or '.join(MODES)})")
        if n < 1:   # the callers' own mistakes below: bugs, with their tracebacks
            raise ValueError("a world needs at least one robot")
        self.arena, self.n, self.mode, self.noise = arena, n, mode, noise
        self.physics_hz, self.envelope = physics_hz, envelope
        self.pr = pr = profile or default_profile()
        self.client = pb.connect(pb.DIRECT)
        self.solid_ids = set(build_bodies(arena, self.client, OBSTACLE_GROUP | ROBOT_GROUP))
        self.sensors = Sensors(arena, self.client, pr, noise)
        self.geo = self.sensors.geo
        self.reach_m = float(np.hypot(*pr.sensor_xy_m.T).max() + pr.prox_range_m)
        self.sense_m = self.reach_m - pr.radius_m   # a clearance below which sensors may see a solid
        self._seen = None   # poses of the last read, and its noise-free values
        # the records the kernels take, as they take them (``compiled.plain``)
        self._mounts = plain(Mounts(pr.sensor_xy_m, pr.sensor_heading_rad, self.sense_m))
        self._drive = plain(drive_of(pr))
        self._contacts = plain(Contacts(pr.radius_m, CONTACT_EPS_M, PUSHES, self.sense_m))
        self._buffers = StepBuffers(read_rows_buffers(n), move_buffers(n),
                                    contact_buffers(n, len(self.geo.box_c) + len(self.geo.circ)))
        self._buffers_arg = plain(self._buffers)
        self.dyn = Bodies(arena, n, pr, physics_hz) if mode == "dynamic" else None
        self.x = self.y = self.th = None

    def close(self) -> None:
        if hasattr(self, "sensors"):
            self.sensors.close()
        if getattr(self, "dyn", None) is not None:
            self.dyn.close()
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- episode --------------------------------------------------------------------------------
    def reset(self, poses: np.ndarray, seeds: list[np.random.SeedSequence]) -> None:
        """Place the robots at poses (N, 3) = x_m, y_m, heading_deg; each robot's noise comes
        from its own life seed (streams SENSE and MOTOR below it), and so does the robot itself
        when the world has an envelope (stream ENVELOPE, ``envelope.draw``)."""
        poses = np.asarray(poses, dtype=float).reshape(self.n, 3)
        if len(seeds) != self.n:
            raise ValueError(f"{len(seeds)} seeds for {self.n} robots")
        self.x, self.y = poses[:, 0].copy(), poses[:, 1].copy()
        self.th = np.radians(poses[:, 2])
        self.sense_noise = NoiseBank([child(s, SENSE) for s in seeds], 16)
        self.motor_noise = NoiseBank([child(s, MOTOR) for s in seeds], 2)
        self.cmd = np.zeros((self.n, 2))
        self.factor = np.ones((self.n, 2))
        self.wheel_travel_m = np.zeros((self.n, 2))
        self.drawn = draw(self.envelope, seeds) if self.envelope else None
        self.wheel = self.drawn.wheel if self.drawn else np.ones((self.n, 2))
        self.slide = self.drawn.slide if self.drawn else np.ones(self.n)
        self._senses = self.sensors.robots(self.n, self.drawn)
        self.t_ns = 0
        self.collisions = np.zeros(self.n, int)
        self.ray_cost = np.zeros(self.n, np.int64)   # per robot, in IR rays (``Sensors.update``)
        m = len(self.geo.box_c) + len(self.geo.circ)
        self._kept = KeptDistances(np.full((self.n, 2), np.nan), np.zeros((3, self.n, m)))
        self._kept_arg = plain(self._kept)
        self._clearance = np.zeros(self.n)
        # the arrays a kinematic life moves in place (the dynamic mode's sync replaces them)
        self._robots = plain(Robots(self.x, self.y, self.th, self.cmd, self.factor,
                                    self.wheel_travel_m, self.wheel, self.slide, self._clearance,
                                    self.collisions))
        if self.mode == "dynamic":
            self._resolve()
            self.dyn.place(self.x, self.y, self.th)
            if self.drawn:
                self.dyn.shell(self.drawn.friction)
            self._sync_dynamic()
            self.contact = self._clearance < CONTACT_EPS_M
        else:
            self._resolve()
        self.events = Events(np.zeros(self.n, bool))
        self._seen = None

    def poses(self) -> np.ndarray:
        """True poses (N, 3): x_m, y_m, heading_deg in (-180, 180]."""
        h = np.degrees(np.arctan2(np.sin(self.th), np.cos(self.th)))
        return np.stack([self.x, self.y, h], axis=1)

    # -- the robot interface, batched -----------------------------------------------------------
    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Integer frames (N, 8), (N, 8). The noise-free readings of a robot that has not moved
        since the last read are reused: they depend on nothing else while the arena stays as it
        was at ``reset`` (whatever changes lamps or solids mid-life must set ``_seen = None``)."""
        u = self.sense_noise.next() if self.noise else None
        every = self._seen is None or self.mode == "dynamic"
        if self._seen is None:
            self._seen, self._clean = np.empty((3, self.n)), np.empty((2, self.n, 8))
        r, kept = self._buffers.read, self._kept
        k, n_stale = read_rows(self.x, self.y, self.th, self._clearance, kept.at, self._seen,
                               every, self._mounts, self._buffers_arg[0])
        if self.mode == "dynamic":
            r.spose[:] = self.dyn.sensor_poses()
        if n_stale:   # the contacts did not compute them where these robots stand
            g, (cx, cy) = r.rows[r.stale[:n_stale]], r.centre[:, r.stale[:n_stale]]
            kept.dist[0, g], kept.dist[1, g], kept.dist[2, g] = self.geo.signed_distance(cx, cy)
            kept.at[g, 0], kept.at[g, 1] = cx, cy
        return self.sensors.update(self._clean, k, r.rows, r.spose, r.centre, r.near, kept.dist, u,
                                   self.ray_cost, self._senses)

    def drive(self, left: np.ndarray, right: np.ndarray) -> None:
        """Hold wheel speeds (robot units) until the next drive; each command is distorted."""
        u = self.motor_noise.next() if self.noise else self.factor
        command(left, right, u, self.noise, self._drive, self.cmd, self.factor)

    def advance(self, dt) -> Events:
        """Let dt seconds pass with the held commands (one dt for all, or each robot's (N,));
        returns this step's events."""
        _, moved, work = self._buffers_arg
        dts = np.full(self.n, float(dt)) if np.ndim(dt) == 0 else np.asarray(dt, float)
        was, onset = self.contact, np.empty(self.n, bool)
        if self.mode == "kinematic":   # along the exact arc, the encoders counting wheel turns
            self.contact = np.zeros(self.n, bool)
            move(self._robots, dts, self.contact, was, onset, self._kept_arg, self._drive,
                 self._contacts, self.geo.solids_arg, moved, work)
        else:
            velocities(self.cmd, self.factor, self.wheel, self.wheel_travel_m, dts, False,
                       self._drive, moved)
            touching = self.dyn.step(self._buffers.move.v, self._buffers.move.w, dts)
            self._sync_dynamic()
            self.contact = touching | (self._clearance < 1e-4)
            onsets(self.contact, was, self.collisions, onset)
        self.t_ns += int(round(float(dts.max()) * 1e9))   # a batch's clock: its longest dt
        self.events = Events(onset)
        return self.events

    # -- contacts ----------------------------------------------------------------------
    def _resolve(self) -> None:
        """Push every robot out of the solids it penetrates, recording contact first."""
        self.contact = np.zeros(self.n, bool)
        _, moved, work = self._buffers_arg
        push_all_free(self._robots, self.contact, self._kept_arg, self._contacts,
                      self.geo.solids_arg, moved, work)

    def _sync_dynamic(self) -> None:
        self.x, self.y, self.th = self.dyn.poses(self.wheel_travel_m)
        d, _, _ = self.geo.signed_distance(self.x, self.y)
        self._clearance = np.maximum(d.min(axis=1) - self.pr.radius_m, 0.0)


class SimRobot(Robot):
    """One simulated robot behind the robot contract (``khepera_s2r.robot.Robot``), with the task
    it is scored by (``lamps`` by default): its ``truth()`` carries the true pose, the collisions
    and the task's count."""

    def __init__(self, arena: Arena, pose=(0.5, 0.5, 0.0), seed: int | np.random.SeedSequence = 0,
                 mode: str = "kinematic", noise: bool = True, physics_hz: float = 100.0,
                 task: str = "lamps"):
        check_start_pose(arena, pose)
        self.world = World(arena, 1, mode, noise, physics_hz)
        self.world.reset(np.array([pose], dtype=float), [as_seed(seed)])
        self.arena = arena
        self.task = make_task(task, arena)
        self.task.reset(self.world.x, self.world.y)
        self.event = -1

    # -- the contract
    def read(self) -> Frame:
        prox, light = self.world.read()
        return Frame(self.world.t_ns, prox[0], light[0])

    def drive(self, left: int, right: int) -> None:
        self.world.drive(np.array([left]), np.array([right]))

    def wait(self, seconds: float) -> None:
        if not seconds >= 0:
            raise ValueError(f"wait needs seconds >= 0, got {seconds!r}")
        events = self.world.advance(seconds)
        self.event = int(self.task.step(self.world.x, self.world.y, events.collision)[0])

    def truth(self) -> Truth:
        x, y, h = self.pose
        return Truth(x, y, h, self.collisions, int(self.task.score[0]))

    def travel(self) -> tuple[float, float]:
        return self.wheel_travel_m

    def close(self) -> None:
        self.world.close()

    # -- what the simulator knows besides (tests, the fake robot's firmware)
    @property
    def pose(self) -> tuple[float, float, float]:
        """True pose: x_m, y_m, heading_deg."""
        x, y, h = self.world.poses()[0]
        return float(x), float(y), float(h)

    @property
    def wheel_travel_m(self) -> tuple[float, float]:
        left, right = self.world.wheel_travel_m[0]
        return float(left), float(right)

    @property
    def t_ns(self) -> int:
        return self.world.t_ns

    @property
    def collision(self) -> bool:
        """Whether contact began in the last ``wait``."""
        return bool(self.world.events.collision[0])

    @property
    def hit(self) -> int:
        """The lamp hit in the last ``wait``, or -1 (the lamp task's event)."""
        return self.event if self.task.name == "lamps" else -1

    @property
    def collisions(self) -> int:
        return int(self.world.collisions[0])

    @property
    def hits(self) -> int:
        return int(self.task.score[0]) if self.task.name == "lamps" else 0


def warm_up(arena: Arena) -> None:
    """Compile the kernels a simulated step uses (or load them from numba's cache): one step of
    a throwaway robot, so that no real-time loop waits seconds at its first step."""
    world = World(arena, 1)
    try:   # against the west wall, so that the push-out runs too
        world.reset(np.array([[0.9 * world.pr.radius_m, arena.height_m / 2, 180.0]]),
                    [np.random.SeedSequence(0)])
        world.read()
        world.drive(np.array([1]), np.array([2]))
        world.advance(0.1)
    finally:
        world.close()


def parse_pose(text: str) -> tuple[float, float, float]:
    """``X,Y,DEG`` -> (x_m, y_m, heading_deg)."""
    try:
        x, y, h = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"pose {text!r}", "expected X,Y,DEG (metres, metres, degrees)") from None
    if not all(map(math.isfinite, (x, y, h))):
        raise InputError(f"pose {text!r}", "values must be finite")
    return x, y, h


def check_start_pose(arena: Arena, pose, radius_m: float | None = None) -> None:
    """A robot starts inside the arena and clear of every solid (its body may touch one)."""
    x, y = float(pose[0]), float(pose[1])
    where = f"pose ({x:g}, {y:g})"
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(float(pose[2]))):
        raise InputError(where, "values must be finite")
    if not (0 <= x <= arena.width_m and 0 <= y <= arena.height_m):
        raise InputError(where, f"outside arena {arena.name} (0..{arena.width_m} m, "
                                f"0..{arena.height_m} m)")
    r = default_profile().radius_m if radius_m is None else radius_m
    d = arena.geometry().signed_distance(np.array([x]), np.array([y]))[0][0]
    k = int(np.argmin(d))
    if d[k] < r - CONTACT_EPS_M:
        names = (["wall"] * 4 + [f"box[{i}]" for i in range(len(arena.boxes))]
                 + [f"cylinder[{i}]" for i in range(len(arena.cylinders))]
                 + [f"lamp[{i}]'s post" for i, lp in enumerate(arena.lamps) if lp.radius_m > 0])
        raise InputError(where, f"the robot's body ({r * 100:g} cm radius) overlaps {names[k]} "
                                f"of arena {arena.name}")
