"""A read of the 16 sensors, vectorised over robots: which robots a read must model and where
their sensors are (``read_rows``), the IR rays (``ir``) and the occlusion rays (``light``) strung
around PyBullet's casts, then the integer frames with the sensors' noise (``quantize``). Every
parameter comes from the robot profile; the models and the buffers are built once per arena (the
buffers again when a batch outgrows them).

A call of a kernel costs about 0.07 us an array argument and over 1 us an array it returns, so the
kernels fill buffers (the world's, the sensors') and return counts.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import jit, plain
from ..robot import Profile
from .arena import OBSTACLE_GROUP, Arena, build_bodies
from .bullet import pb
from .geometry import Geometry
from .ir import CULL_MARGIN_ROUND_M, ir_model, ir_rays, ir_rays_buffers, proximity_into
from .light import (OCCLUSION_RAY_COST, SURE_MARGIN_M, LightModel, LightWork, Occlusion,
                    light_buffers, light_model, light_terms_and_occlusion_rays, light_values,
                    shadow_grid)

# Rays per rayTestBatch call. pybullet answers nothing for 16384 or more, and costs about 1.2 us
# a ray in batches of 2048 or more against 0.75 us in batches of 256-1024 (measured).
MAX_RAYS = 1024


class Mounts(NamedTuple):
    """Where the sensors sit on a robot, and the clearance below which they may see a solid."""
    xy: np.ndarray        # (8, 2) in the robot's frame
    heading: np.ndarray   # (8,) radians off the robot's heading
    sense_m: float


class ReadRows(NamedTuple):
    """What a read models, in the first places (``read_rows``), for up to N robots."""
    rows: np.ndarray      # (N,) int: the robots' rows in the batch
    spose: np.ndarray     # (3, N, 8) their sensors' x, y, heading
    centre: np.ndarray    # (2, N)
    near: np.ndarray      # (N,) bool: may see a solid
    stale: np.ndarray     # (N,) int: places of the near ones whose kept distances are stale


def read_rows_buffers(n: int) -> ReadRows:
    return ReadRows(np.zeros(n, np.int64), np.zeros((3, n, 8)), np.zeros((2, n)),
                    np.zeros(n, bool), np.zeros(n, np.int64))


def cast_rays(client: int, frm: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Hit fraction per ray (1.0 for a miss) against arena solids only: (K, 3) -> (K,)."""
    return np.array(fractions(client, frm, to), dtype=float)


def fractions(client: int, frm: np.ndarray, to: np.ndarray) -> list[float]:
    """``cast_rays`` as a list: how the step's few occlusion rays are gathered."""
    out: list[float] = []
    for i in range(0, len(frm), MAX_RAYS):
        # numpy arrays go in directly: converting to lists first costs more than the casts
        a, b = (frm, to) if len(frm) <= MAX_RAYS else (frm[i:i + MAX_RAYS], to[i:i + MAX_RAYS])
        res = pb.rayTestBatch(np.ascontiguousarray(a), np.ascontiguousarray(b),
                              collisionFilterMask=OBSTACLE_GROUP, physicsClientId=client)
        if len(res) != len(a):
            raise RuntimeError(f"pybullet answered {len(res)} of {len(a)} rays")
        out += [r[2] if r[0] >= 0 else 1.0 for r in res]
    return out


class Sensors:
    def __init__(self, arena: Arena, client: int, profile: Profile, noise: bool = True):
        self.p, self.client, self.noise = profile, client, noise
        pr = profile
        self.geo = Geometry.of(arena)
        n_walls = len(arena.walls())
        # interior solids: everything but the surrounding walls
        self.interior = Geometry(self.geo.boxes[n_walls:], self.geo.circ.tolist(), self.geo.lamp_circle)
        lit = [i for i, lp in enumerate(arena.lamps) if lp.on and lp.intensity > 0]
        lamp_xy = np.array([[arena.lamps[i].x_m, arena.lamps[i].y_m] for i in lit]).reshape(-1, 2)
        # a lamp's own post never occludes it
        m = len(self.interior.boxes) + len(self.interior.circ)
        lamp_skip = np.zeros((len(lit), m), bool)
        for j, i in enumerate(lit):
            if self.geo.lamp_circle[i] >= 0:
                lamp_skip[j, len(self.interior.boxes) + self.geo.lamp_circle[i]] = True
        margin = pr.radius_m + 1e-3   # the sensors lie within the robot's radius of its centre
        grid, cell = shadow_grid(self.interior, lamp_xy, lamp_skip, margin, arena.width_m,
                                 arena.height_m)
        # Occlusion rays go to their own worlds, one per lamp, holding only the solids that can
        # hide it: in the main world each ray would be tested against the post it ends beside
        # (a cylinder, the costliest test) and the walls it passes near, which never hide a lamp.
        self.shadow_clients = []
        if grid is not None:
            for j in range(len(lit)):
                rows = [n_walls + k for k in np.flatnonzero(~lamp_skip[j])]
                c = pb.connect(pb.DIRECT)
                build_bodies(arena, c, rows=rows)
                self.shadow_clients.append(c)
        self._worlds = [self.client] + self.shadow_clients
        self.ir = ir_model(pr, self.geo, n_walls, arena.width_m, arena.height_m)
        self.light = light_model(pr, [arena.lamps[i] for i in lit], arena.lights, arena.ambient)
        self.occlusion = Occlusion(
            grid is not None, grid if grid is not None else np.zeros((0, 0, len(lit)), bool),
            cell, np.array([arena.lamps[i].radius_m for i in lit]), arena.width_m, arena.height_m,
            pr.prox_height_m, CULL_MARGIN_ROUND_M, SURE_MARGIN_M, margin, self.interior.solids,
            lamp_skip, OCCLUSION_RAY_COST)
        self._ir_arg, self._light_arg = plain(self.ir), plain(self.light)
        self._occlusion_arg = plain(self.occlusion)
        self._no_rays, self._no_noise = np.ones(0), np.zeros((0, 16))
        self._noise_band = np.repeat([pr.prox_noise, pr.light_noise], 8)
        self._frame_max = np.repeat([pr.prox_max, pr.light_max], 8).astype(float)
        self.ray_hits = {"IR": [0, 0], "occlusion": [0, 0]}   # running [cast, hit], for the benchmark
        self.cull = True     # cast only rays that can hit; off casts every ray (tests compare)
        self._buffers(1)

    def _buffers(self, n: int) -> None:
        """What the read kernels fill, for up to n robots: the IR rays, the sources' terms, the
        sensor-lamp lines and their occlusion rays."""
        self._room = n
        self._rays, self._light_work = ir_rays_buffers(n, self.ir), light_buffers(n, self.light)
        self._rays_arg, self._light_work_arg = plain(self._rays), plain(self._light_work)

    def close(self) -> None:
        for c in self.shadow_clients:
            if pb.isConnected(c):
                pb.disconnect(c)
        self.shadow_clients = []

    # -- one frame -----------------------------------------------------------------------------
    def robots(self, n: int, drawn=None) -> tuple[np.ndarray, np.ndarray]:
        """The noise bands and gains (N, 16) of n robots: the profile's, or each drawn robot's
        (``envelope.Drawn``: its gains, its noise factor on the profile's bands)."""
        if drawn is None:
            return np.tile(self._noise_band, (n, 1)), np.ones((n, 16))
        return self._noise_band * drawn.noise[:, None], drawn.gain

    def update(self, clean, k, rows, spose, centre, near, solid_dist, u, cost, robots):
        """Model the sensors of the first k robots ``rows`` of a batch of N: sensors at spose
        (3, ., 8) (x, y, heading), centres at ``centre`` (2, .); only those flagged ``near`` can
        be within range of a solid. ``solid_dist`` (3, N, M): the centres' signed distances and
        normals to the solids (valid for the near ones). Their noise-free proximity and light
        values go to ``clean`` (2, N, 8); returns the integer frames of all N robots from clean:
        proximity (N, 8) in 0..1023 and light (N, 8) in 0..525, with multiplicative noise from
        uniform [0, 1) draws ``u`` (N, 16) (first proximity, then light) unless ``u`` is None.
        What the rays cast cost PyBullet is added to ``cost`` (N,), per robot, in IR rays.
        ``robots``: the N robots' noise bands and gains (``robots``).

        The stages: the IR rays to cast (``ir_rays``), their casts, their values
        (``proximity_into``); each light source's irradiance and the occlusion rays to cast
        (``light_terms_and_occlusion_rays``), their casts, the light values and every frame
        (``light_frames``)."""
        if k > self._room:
            self._buffers(k)
        rays, work, ir = self._rays, self._light_work_arg, self._ir_arg
        m = ir_rays(k, spose, near, centre, solid_dist, rows, self.cull, ir, self._rays_arg, cost)
        frac = cast_rays(self.client, rays.frm[:m], rays.to[:m]) if m else self._no_rays
        hits = proximity_into(k, near, self.cull, rays.index, frac, rows, clean, ir)
        _, cast = light_terms_and_occlusion_rays(k, spose, centre, self.cull, rows, cost,
                                                 self._light_arg, self._occlusion_arg, work)
        self._count("IR", m, hits)
        noisy = self.noise and u is not None
        out = np.empty((2, clean.shape[1], 8), np.int64)
        band, gain = robots
        light_frames(k, work, self._hidden(cast) if cast else self._no_rays, rows, clean,
                     u if noisy else self._no_noise, noisy, self._light_arg, band, gain,
                     self._frame_max, out)
        return out[0], out[1]

    def read(self, sx, sy, sth, cx, cy, near, u: np.ndarray | None):
        """Integer frames of sensors at (sx, sy, sth) (N, 8) on robots centred at (cx, cy) (N,),
        of which ``near`` (N,) flags those that may be within range of a solid: ``update`` for
        sensors placed anywhere (no world's robots behind them)."""
        n = len(sx)
        return self.update(np.empty((2, n, 8)), n, np.arange(n), np.stack([sx, sy, sth]),
                           np.stack([cx, cy]), near, np.stack(self.geo.signed_distance(cx, cy)), u,
                           np.zeros(n, np.int64), self.robots(n))

    @property
    def rays_cast(self) -> int:
        return sum(cast for cast, _ in self.ray_hits.values())

    def _count(self, kind: str, cast: int, hit: int) -> None:
        c = self.ray_hits[kind]
        c[0], c[1] = c[0] + cast, c[1] + hit

    def _hidden(self, cast: int) -> np.ndarray:
        """The hit fractions of the occlusion rays of the ``cast`` lines given a group by
        ``light.occlusion_rays`` (a hit hides the lamp): those that surely cross a post first
        (``geometry.segment_crosses``: no ray needed, fraction 0), then the rays cast in the main
        world (a sensor outside the arena: only the perceptron training places robots there, and
        a wall can stand between it and a lamp) and in each lamp's own."""
        work = self._light_work
        sure, *groups = work.counts.tolist()
        lo, fracs = sure, [0.0] * sure
        for client, c in zip(self._worlds, groups):
            if c:
                fracs += fractions(client, work.frm[lo:lo + c], work.to[lo:lo + c])
                lo += c
        self._count("occlusion", cast - sure, cast - fracs.count(1.0) - sure)
        return np.array(fracs, dtype=float)


@jit
def read_rows(x, y, th, clearance, solid_dist_at, seen, every, mounts, read):
    """What a read must model, into the first places of ``read``: the robots that moved since
    the last read (all if ``every``) in ``rows``, whose poses are then noted in ``seen`` (3, N);
    their sensors' positions and headings ``spose`` (3, K, 8), their centres (2, K), which of them
    may see a solid (clearance below ``sense_m``), and the places of the near ones whose kept
    centre distances (computed at ``solid_dist_at``) are stale. Returns K and how many are."""
    mounts, read = Mounts(*mounts), ReadRows(*read)
    rows, spose, centre, near, stale = read.rows, read.spose, read.centre, read.near, read.stale
    sensor_xy, sensor_heading = mounts.xy, mounts.heading
    m, n_stale = 0, 0
    for k in range(x.shape[0]):
        if every or x[k] != seen[0, k] or y[k] != seen[1, k] or th[k] != seen[2, k]:
            rows[m], centre[0, m], centre[1, m] = k, x[k], y[k]
            c, s = np.cos(th[k]), np.sin(th[k])
            for i in range(sensor_xy.shape[0]):
                ox, oy = sensor_xy[i, 0], sensor_xy[i, 1]
                spose[0, m, i] = x[k] + c * ox - s * oy
                spose[1, m, i] = y[k] + s * ox + c * oy
                spose[2, m, i] = th[k] + sensor_heading[i]
            near[m] = clearance[k] < mounts.sense_m
            if near[m] and (solid_dist_at[k, 0] != x[k] or solid_dist_at[k, 1] != y[k]):
                stale[n_stale] = m
                n_stale += 1
            m += 1
        seen[0, k], seen[1, k], seen[2, k] = x[k], y[k], th[k]
    return m, n_stale


@jit
def light_frames(k_n, work, frac, rows, clean, u, noisy, light, band, gain, top, out):
    """``light_values`` of the robots rows[:k_n] (their terms (k_n, 8, sources), the lines and
    the first order[:frac.size] of them cast, in ``work``) into clean[1] (N, 8), then every
    robot's frames from clean into out (2, N, 8) (``quantize``)."""
    work, light = LightWork(*work), LightModel(*light)
    values = light_values(work.terms[:k_n], work.lines, work.order[:frac.size], frac, light)
    for a in range(k_n):
        clean[1, rows[a]] = values[a]
    quantize(clean[0], clean[1], u, noisy, band, gain, light.dark, top, out)


@jit
def quantize(prox, light, u, noisy, band, gain, dark, top, out):
    """Integer frames (2, N, 8) into ``out`` (proximity, light) of noise-free values: each
    robot's gain (N, 16) applied (a proximity value times it, a light value's drop from
    ``dark``), then times 1 + band (2u - 1) when ``noisy`` (band and u (N, 16): proximity, then
    light), rounded half to even, within 0..top."""
    n = prox.shape[0]
    for k in range(n):
        for i in range(16):
            v = prox[k, i] if i < 8 else light[k, i - 8]
            g = gain[k, i]
            if g != 1.0:   # a unit gain leaves the value's bits as they were
                v = v * g if i < 8 else dark - (dark - v) * g
            if noisy:
                v = v * (1.0 + band[k, i] * (2.0 * u[k, i] - 1.0))
            v = np.rint(v)
            v = v if v >= 0 else 0.0
            v = v if v <= top[i] else top[i]
            out[i // 8, k, i % 8] = np.int64(v)
