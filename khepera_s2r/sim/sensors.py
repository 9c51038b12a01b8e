"""The IR proximity model (PyBullet ray casts) and the ambient-light model (lamps and room lights,
with occlusion rays), vectorised over robots. Every parameter comes from the robot profile.

Speed comes from casting only the rays that can hit: a proximity ray is cast only if it passes
within a hair of a solid (tested in 2-D: the walls by the ray's ends, other solids near the robot
exactly), and an occlusion ray only for a sensor-lamp line that passes near an interior solid
(the surrounding walls can never stand between two points inside the arena), in a world of its
own that holds only the solids that can hide its lamp, and not when it surely crosses a post.
Culling never changes a reading: a ray not cast is a ray that would have missed, or one that would
surely have hit a post. The kernels (``kernels``) do the arithmetic, in buffers of this object's
own; this module strings them around PyBullet's casts.
"""

from __future__ import annotations

import numpy as np
from .bullet import pb

from ..robot import Profile
from .arena import OBSTACLE_GROUP, Arena, Geometry, build_bodies
from .kernels import ir_rays, light_frames, light_rays

# Rays per rayTestBatch call. pybullet answers nothing for 16384 or more, and costs about 1.2 us
# a ray in batches of 2048 or more against 0.75 us in batches of 256-1024 (measured).
MAX_RAYS = 1024
# How near a solid a proximity ray must pass to be cast: Bullet's ray cast is exact to 1e-6 m on
# an axis-aligned box, but stops up to about 1 mm short of a rotated box or a cylinder.
CULL_MARGIN_M = 1e-4
CULL_MARGIN_ROUND_M = 3e-3
# An occlusion ray is not cast when it surely crosses a cylinder or a lamp post: within its radius
# less this of the centre, both ends beyond the radius plus this (Bullet's casts stray by under
# 1 mm across a cylinder, and only outwards: measured; boxes' corners it rounds).
SURE_MARGIN_M = 1e-4
# What an occlusion ray costs PyBullet, in IR rays: it runs up to a metre, often grazing a post
# (about 23 us against 2 us, measured on the final population of the paper's run)
OCCLUSION_RAY_COST = 10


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
        self.geo = Geometry.of(arena)
        n_walls = len(arena.walls())
        # interior solids: everything but the surrounding walls
        self.interior = Geometry(self.geo.boxes[n_walls:], self.geo.circ.tolist(), self.geo.lamp_circle)
        lit = [i for i, lp in enumerate(arena.lamps) if lp.on and lp.intensity > 0]
        self.lamp_xy = np.array([[arena.lamps[i].x_m, arena.lamps[i].y_m] for i in lit]).reshape(-1, 2)
        self.lamp_gain = np.array([arena.lamps[i].intensity for i in lit]) * profile.light_half_distance_m**2
        self.lamp_r = np.array([arena.lamps[i].radius_m for i in lit])
        # a lamp's own post never occludes it
        m = len(self.interior.boxes) + len(self.interior.circ)
        self.lamp_skip = np.zeros((len(lit), m), bool)
        for j, i in enumerate(lit):
            if self.geo.lamp_circle[i] >= 0:
                self.lamp_skip[j, len(self.interior.boxes) + self.geo.lamp_circle[i]] = True
        self._shadow_grid(arena)
        # Occlusion rays go to their own worlds, one per lamp, holding only the solids that can
        # hide it: in the main world each ray would be tested against the post it ends beside
        # (a cylinder, the costliest test) and the walls it passes near, which never hide a lamp.
        self.shadow_clients = []
        if self.shadow is not None:
            for j in range(len(lit)):
                rows = [n_walls + k for k in np.flatnonzero(~self.lamp_skip[j])]
                c = pb.connect(pb.DIRECT)
                build_bodies(arena, c, rows=rows)
                self.shadow_clients.append(c)
        self.ambient = arena.ambient
        pts = [li for li in arena.lights if li.kind == "point"]
        self.point_xyz = np.array([[li.x_m, li.y_m, li.z_m - profile.prox_height_m] for li in pts]).reshape(-1, 3)
        self.point_gain = np.array([li.intensity for li in pts]) * profile.light_half_distance_m**2
        self.point_z2 = self.point_xyz[:, 2] ** 2
        win = [li for li in arena.lights if li.kind == "window"]
        self.win_heading = np.radians([li.heading_deg for li in win])
        self.win_gain = np.array([li.intensity * np.cos(np.radians(li.elevation_deg)) for li in win])
        a = profile.prox_ray_half_angle_rad
        k = len(profile.prox_ray_weights)
        self.ray_offsets = np.linspace(-a, a, k) if k > 1 else np.zeros(1)
        self.ray_weights = np.asarray(profile.prox_ray_weights, float)
        self._no_rays, self._no_noise = np.ones(0), np.zeros((0, 16))
        nb = len(self.geo.boxes)
        straight = np.isclose(np.abs(self.geo.box_cos * self.geo.box_sin), 0.0, atol=1e-12)
        self.box_margin = np.where(straight, CULL_MARGIN_M, CULL_MARGIN_ROUND_M)
        self.circ_reach2 = (self.geo.circ[:, 2] + CULL_MARGIN_ROUND_M) ** 2
        self.n_boxes, self.n_walls = nb, n_walls
        self.inner = (arena.width_m, arena.height_m)
        self.reach_m = float(np.hypot(*profile.sensor_xy_m.T).max() + profile.prox_range_m)
        self._noise_band = np.repeat([profile.prox_noise, profile.light_noise], 8)
        self._frame_max = np.repeat([profile.prox_max, profile.light_max], 8).astype(float)
        self.ray_hits = {"IR": [0, 0], "occlusion": [0, 0]}   # running [cast, hit], for the benchmark
        self.cull = True     # cast only rays that can hit; off casts every ray (tests compare)
        self._constants()

    def _constants(self) -> None:
        """The kernels' arguments that stay as they are for the arena's life, in their order."""
        pr, g = self.p, self.interior
        self._ir = (self.ray_offsets, pr.prox_height_m, pr.prox_range_m, CULL_MARGIN_M,
                    self.inner[0], self.inner[1], self.n_walls, self.n_boxes,
                    self.reach_m + CULL_MARGIN_ROUND_M, self.box_margin, self.geo.circ,
                    self.circ_reach2)
        shadow = self.shadow if self.shadow is not None else np.zeros((0, 0, len(self.lamp_xy)), bool)
        self._light = (pr.prox_range_m, pr.prox_curve_m, pr.prox_curve_value, self.ray_weights,
                       self.lamp_xy, self.point_xyz, self.point_z2, self.win_heading,
                       pr.light_cone_half_angle_rad, pr.light_core_radius_m**2, self.lamp_gain,
                       self.point_gain, self.win_gain, self.shadow is not None, shadow,
                       self.shadow_cell if self.shadow is not None else 1.0, self.lamp_r,
                       self.inner[0], self.inner[1], pr.prox_height_m, CULL_MARGIN_ROUND_M,
                       SURE_MARGIN_M, self._occlusion_margin(), g.box_c, g.box_h, g.box_cos,
                       g.box_sin, g.circ, self.lamp_skip)
        self._worlds = [self.client] + self.shadow_clients
        self._frames = (len(self.lamp_xy), len(self.point_xyz), float(self.ambient),
                        float(pr.light_dark), float(pr.light_bright), self._noise_band,
                        self._frame_max)
        self._buffers(1)

    def _buffers(self, n: int) -> None:
        """What the read kernels fill, for up to n robots: the IR rays, the sources' terms, the
        sensor-lamp lines and their occlusion rays (``kernels.light_rays``)."""
        rays, lines = n * 8 * len(self.ray_offsets), n * 8 * len(self.lamp_xy)
        sources = len(self.lamp_xy) + len(self.point_xyz) + len(self.win_heading)
        self._room = n
        self._ray_buf = (np.empty((rays, 3), np.int64), np.empty((rays, 3)), np.empty((rays, 3)))
        self._light_buf = (np.empty((n, 8, sources)), np.empty((3, lines), np.int64),
                           np.empty((4, lines)), np.empty(lines, np.int64), np.empty((lines, 3)),
                           np.empty((lines, 3)), np.zeros(len(self.lamp_xy) + 2, np.int64))

    def close(self) -> None:
        for c in self.shadow_clients:
            if pb.isConnected(c):
                pb.disconnect(c)
        self.shadow_clients = []

    # -- one frame -----------------------------------------------------------------------------
    def update(self, clean, k, rows, spose, centre, near, sd, u, cost):
        """Model the sensors of the first k robots ``rows`` of a batch of N: sensors at spose
        (3, ., 8) (x, y, heading), centres at ``centre`` (2, .); only those flagged ``near`` can
        be within range of a solid. ``sd`` (3, N, M): the centres' signed distances and normals
        to the solids (valid for the near ones). Their noise-free proximity and light values go
        to ``clean`` (2, N, 8); returns the integer frames of all N robots from clean: proximity
        (N, 8) in 0..1023 and light (N, 8) in 0..525, with multiplicative noise from uniform
        [0, 1) draws ``u`` (N, 16) (first proximity, then light) unless ``u`` is None. What
        the rays cast cost PyBullet is added to ``cost`` (N,), per robot, in IR rays.

        Light: the irradiance in lamp units is the ambient light, then the lamps (those hidden
        behind a solid put out), the point lights and the windows, each through the angular
        response of the sensor's cone (Michel's model with a 60-degree cone is cos(1.5 angle))."""
        if k > self._room:
            self._buffers(k)
        _, frm, to = self._ray_buf
        m = ir_rays(k, spose, near, centre, sd, rows, self.cull, *self._ir, *self._ray_buf, cost)
        frac = cast_rays(self.client, frm[:m], to[:m]) if m else self._no_rays
        hits, _, cast = light_rays(k, near, self._ray_buf[0], frac, rows, clean, spose, centre,
                                   self.cull, *self._light, OCCLUSION_RAY_COST, cost,
                                   *self._light_buf)
        self._count("IR", m, hits)
        noisy = self.noise and u is not None
        out = np.empty((2, clean.shape[1], 8), np.int64)
        light_frames(k, *self._light_buf[:2], self._light_buf[3],
                     self._hidden(cast) if cast else self._no_rays, rows, clean,
                     u if noisy else self._no_noise, noisy, *self._frames, out)
        return out[0], out[1]

    def read(self, sx, sy, sth, cx, cy, near, u: np.ndarray | None):
        """Integer frames of sensors at (sx, sy, sth) (N, 8) on robots centred at (cx, cy) (N,),
        of which ``near`` (N,) flags those that may be within range of a solid: ``update`` for
        sensors placed anywhere (no world's robots behind them)."""
        n = len(sx)
        return self.update(np.empty((2, n, 8)), n, np.arange(n), np.stack([sx, sy, sth]),
                           np.stack([cx, cy]), near, np.stack(self.geo.signed_distance(cx, cy)), u,
                           np.zeros(n, np.int64))

    @property
    def rays_cast(self) -> int:
        return sum(cast for cast, _ in self.ray_hits.values())

    def _count(self, kind: str, cast: int, hit: int) -> None:
        c = self.ray_hits[kind]
        c[0], c[1] = c[0] + cast, c[1] + hit

    def _shadow_grid(self, arena: Arena, cells: int = 128) -> None:
        """Where in the arena a lamp can be hidden at all: per cell of a grid and lamp, whether
        the line from some point of the cell to the lamp passes near an interior solid (tested
        from the cell's centre with the margin grown by half the cell's diagonal)."""
        self.shadow = None
        if len(self.interior.boxes) + len(self.interior.circ) == 0 or len(self.lamp_xy) == 0:
            return
        h = max(arena.width_m, arena.height_m) / cells
        gx, gy = int(np.ceil(arena.width_m / h)), int(np.ceil(arena.height_m / h))
        cx, cy = np.meshgrid((np.arange(gx) + 0.5) * h, (np.arange(gy) + 0.5) * h, indexing="ij")
        grid = self.interior.segment_may_hit(cx[..., None], cy[..., None], self.lamp_xy[:, 0],
                                             self.lamp_xy[:, 1], self._occlusion_margin() + 0.7072 * h,
                                             self.lamp_skip)
        self.shadow, self.shadow_cell, self.shadow_shape = grid, h, (gx, gy)

    def _occlusion_margin(self) -> float:
        return self.p.radius_m + 1e-3   # the sensors lie within the robot's radius of its centre

    def _hidden(self, cast: int) -> np.ndarray:
        """The hit fractions of the occlusion rays of the ``cast`` lines given a group by
        ``kernels.occlusion_rays`` (a hit hides the lamp): those that surely cross a post first
        (``kernels.segment_crosses``: no ray needed, fraction 0), then the rays cast in the main
        world (a sensor outside the arena: only the perceptron training places robots there, and
        a wall can stand between it and a lamp) and in each lamp's own."""
        frm, to, counts = self._light_buf[4:]
        sure, *groups = counts.tolist()
        lo, fracs = sure, [0.0] * sure
        for client, c in zip(self._worlds, groups):
            if c:
                fracs += fractions(client, frm[lo:lo + c], to[lo:lo + c])
                lo += c
        self._count("occlusion", cast - sure, cast - fracs.count(1.0) - sure)
        return np.array(fracs, dtype=float)
