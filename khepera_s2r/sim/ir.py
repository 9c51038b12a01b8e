"""IR proximity sensing: each of the 8 sensors casts a fan of rays (PyBullet's casts, strung by
``sensors``); a ray's hit distance goes through the sensor's distance curve, and the fan's values
are weighted into the reading. Every parameter comes from the robot profile (``IrModel``).

Speed comes from casting only the rays that can hit: a ray is cast only if it passes within a hair
of a solid, tested in 2-D (the surrounding walls by the ray's ends, the other solids near the robot
exactly). Culling never changes a reading: a ray not cast is a ray that would have missed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import jit
from ..robot import Profile
from .geometry import Geometry

# How near a solid a proximity ray must pass to be cast: Bullet's ray cast meets most of an
# axis-aligned box's face to 1e-6 m (a few per cent of rays stop up to 1 mm short), and stops up
# to about 1 mm short of a rotated box or a cylinder (tests/sim/test_rays.py holds both).
CULL_MARGIN_M = 1e-4
CULL_MARGIN_ROUND_M = 3e-3


class IrModel(NamedTuple):
    """The IR sensors and what their culling needs of the arena, for an arena's life."""
    offsets: np.ndarray        # (R,) each ray's turn off the sensor's heading
    height_m: float            # the rays' height
    range_m: float
    margin: float              # CULL_MARGIN_M: how far inside the inner area a ray misses the walls
    width_m: float             # the inner area
    height_area_m: float
    n_walls: int               # solid rows: the walls, then the other boxes up to n_boxes
    n_boxes: int
    reach_m: float             # a robot farther than this from a solid sees none of it
    box_margin: np.ndarray     # (B,) how near a box a ray must pass to be cast
    circles: np.ndarray        # (C, 3) every circle (x, y, radius)
    circle_reach2: np.ndarray  # (C,) the squared distance within which a ray is cast
    curve_m: np.ndarray        # the sensor's distance curve: value at distance
    curve_value: np.ndarray
    weights: np.ndarray        # (R,) the rays' weights in a reading


class IrRays(NamedTuple):
    """The rays of a read to cast, in the first places (K x 8 x rays,)."""
    index: np.ndarray   # (., 3) int: robot, sensor, ray
    frm: np.ndarray     # (., 3) the ends
    to: np.ndarray


def ir_model(profile: Profile, geo: Geometry, n_walls: int, width_m: float,
             height_m: float) -> IrModel:
    a, k = profile.prox_ray_half_angle_rad, len(profile.prox_ray_weights)
    straight = np.isclose(np.abs(geo.box_cos * geo.box_sin), 0.0, atol=1e-12)
    reach = float(np.hypot(*profile.sensor_xy_m.T).max() + profile.prox_range_m)
    return IrModel(np.linspace(-a, a, k) if k > 1 else np.zeros(1), profile.prox_height_m,
                   profile.prox_range_m, CULL_MARGIN_M, width_m, height_m, n_walls,
                   len(geo.boxes), reach + CULL_MARGIN_ROUND_M,
                   np.where(straight, CULL_MARGIN_M, CULL_MARGIN_ROUND_M), geo.circ,
                   (geo.circ[:, 2] + CULL_MARGIN_ROUND_M) ** 2, profile.prox_curve_m,
                   profile.prox_curve_value, np.asarray(profile.prox_ray_weights, float))


def ir_rays_buffers(n: int, ir: IrModel) -> IrRays:
    rays = n * 8 * len(ir.offsets)
    return IrRays(np.empty((rays, 3), np.int64), np.empty((rays, 3)), np.empty((rays, 3)))


@jit(inline="always")
def _may_hit(x0, y0, dx, dy, cx, cy, d, nx, ny, near_box, near_circle, ir):
    """Whether the ray from (x0, y0) along (dx, dy) of the robot centred at (cx, cy), with
    distances d and normals n (M,) to the solids, can hit one: a conservative 2-D test
    (``ir_rays``)."""
    range_m, margin = ir.range_m, ir.margin
    ex, ey = x0 + range_m * dx, y0 + range_m * dy
    if (min(x0, ex) <= margin or max(x0, ex) >= ir.width_m - margin
            or min(y0, ey) <= margin or max(y0, ey) >= ir.height_area_m - margin):
        return True
    if near_box:
        for b in range(ir.n_walls, ir.n_boxes):
            ahead = (x0 - cx) * nx[b] + (y0 - cy) * ny[b]
            depth = max((dx * nx[b] + dy * ny[b]) * -range_m, 0.0)
            if depth + ir.box_margin[b] >= d[b] + ahead:
                return True
    if near_circle:
        circles = ir.circles
        for q in range(circles.shape[0]):
            wx, wy = circles[q, 0] - x0, circles[q, 1] - y0
            along = dx * wx + dy * wy
            t = min(max(along, 0.0), range_m)                     # the closest point's
            if wx * wx + wy * wy - t * (2 * along - t) <= ir.circle_reach2[q]:   # squared distance
                return True
    return False


@jit
def ir_rays(k_n, spose, near, centre, solid_dist, rows, cull, ir, rays, cost):
    """The IR rays to cast, of the sensors (first k_n of spose (3, ., 8): x, y, heading) of
    robots centred at ``centre`` (2, .), each ray turned by its offset: the (robot, sensor, ray)
    of each and its ends into ``rays`` at the sensors' height, each added to ``cost`` (N,) at its
    robot's row; returns how many. With ``cull``, only rays of the robots flagged ``near`` that
    can hit a solid, by a conservative 2-D test, given the centres' signed distances and normals
    ``solid_dist`` (3, ., M), robot k's in row rows[k]:

    - the surrounding walls lie beyond the edges of the inner area: a ray with both ends inside
      it, by ``margin``, misses them;
    - another box lies beyond the tangent line at its point closest to the robot's centre: a ray
      reaches it only if it crosses that line (for robots within ``reach_m`` of one);
    - circles exactly: the ray's closest approach to the centre, within ``circle_reach2``."""
    ir, rays = IrModel(*ir), IrRays(*rays)
    sx, sy, sth, cx, cy = spose[0], spose[1], spose[2], centre[0], centre[1]
    index, frm, to = rays.index, rays.frm, rays.to
    s_n, r_n, n_boxes = sx.shape[1], ir.offsets.shape[0], ir.n_boxes
    m = 0
    for k in range(k_n):
        if cull and not near[k]:
            continue
        near_box, near_circle = False, False
        d, nx, ny = solid_dist[0, rows[k]], solid_dist[1, rows[k]], solid_dist[2, rows[k]]
        if cull:
            for b in range(ir.n_walls, n_boxes):
                near_box = near_box or d[b] < ir.reach_m
            for q in range(ir.circles.shape[0]):
                near_circle = near_circle or d[n_boxes + q] < ir.reach_m
        for s in range(s_n):
            x0, y0 = sx[k, s], sy[k, s]
            for r in range(r_n):
                a = sth[k, s] + ir.offsets[r]
                dx, dy = np.cos(a), np.sin(a)
                if cull and not _may_hit(x0, y0, dx, dy, cx[k], cy[k], d, nx, ny, near_box,
                                         near_circle, ir):
                    continue
                index[m, 0], index[m, 1], index[m, 2] = k, s, r
                frm[m, 0], frm[m, 1], frm[m, 2] = x0, y0, ir.height_m
                to[m, 0], to[m, 1] = x0 + ir.range_m * dx, y0 + ir.range_m * dy
                to[m, 2] = ir.height_m
                cost[rows[k]] += 1
                m += 1
    return m


@jit
def _interp(x, xp, fp):
    """numpy's ``interp(x, xp, fp, right=0.0)`` for one value, formula for formula."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return 0.0
    if x == xp[n - 1]:
        return fp[n - 1]
    j = np.searchsorted(xp, x, side="right") - 1
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    v = slope * (x - xp[j]) + fp[j]
    if v != v:
        v = slope * (x - xp[j + 1]) + fp[j + 1]
        if v != v and fp[j] == fp[j + 1]:
            v = fp[j]
    return v


@jit
def ir_values(n, near, cull, index, frac, ir):
    """Proximity values (N, 8): each ray's hit fraction (1 for a ray not cast) through the
    sensor's distance curve, weighted in the rays' order; 0 for robots not ``near`` (or every
    robot, when no ray was cast)."""
    ir = IrModel(*ir)
    weights, curve_m, curve_value = ir.weights, ir.curve_m, ir.curve_value
    r_n = weights.shape[0]
    values = np.zeros((n, 8))
    if index.shape[0] == 0:
        return values
    full = np.ones((n, 8, r_n))
    for i in range(index.shape[0]):
        full[index[i, 0], index[i, 1], index[i, 2]] = frac[i]
    far = np.empty(r_n)   # what a ray that meets nothing adds (most of them)
    for r in range(r_n):
        far[r] = weights[r] * _interp(1.0 * ir.range_m, curve_m, curve_value)
    for k in range(n):
        if cull and not near[k]:
            continue
        for s in range(8):
            acc = 0.0
            for r in range(r_n):
                f = full[k, s, r]
                acc += far[r] if f == 1.0 else weights[r] * _interp(f * ir.range_m, curve_m,
                                                                   curve_value)
            values[k, s] = acc
    return values


@jit
def proximity_into(k_n, near, cull, index, frac, rows, clean, ir):
    """The proximity values of the robots rows[:k_n] from their IR rays' ``index`` and hit
    fractions ``frac`` (``ir_values``) into clean[0] (N, 8); returns how many rays hit."""
    ir = IrModel(*ir)
    values = ir_values(k_n, near, cull, index[:frac.size], frac, ir)
    hits = 0
    for i in range(frac.size):
        hits += frac[i] < 1.0
    for a in range(k_n):
        clean[0, rows[a]] = values[a]
    return hits
