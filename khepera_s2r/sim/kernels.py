"""Compiled inner loops (numba) of the batched simulator, where numpy would spend a step's time
on the overhead of a few hundred small calls rather than on arithmetic.

Two kinds:
- decisions (which rays can hit a solid): conservative 2-D tests whose rounding never matters;
- values: the same IEEE operations, in the same order, as the numpy formulas they replaced, so
  the bits are the same. They use no transcendental function but libm's sin and cos (numpy's
  too); numpy keeps ``arccos`` and ``hypot``, whose SIMD versions differ from libm's in the last
  bit on some machines. No fast-math: a fused multiply-add would change bits.

Compiled on first use and cached beside this file (``cache=True``), so only the first run after
an install pays the compilation (seconds).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def rays_may_hit(fx, fy, ux, uy, cx, cy, d, nx, ny, range_m, margin, width_m, height_m,
                 n_walls, n_boxes, reach_m, box_margin, circles, circle_reach2):
    """Which rays (K, 8, R) from sensors (fx, fy) (K, 8) along (ux, uy) can hit a solid, for
    robots centred at (cx, cy) (K,) with signed distances d and outward normals n (K, M) to
    the solids (walls, other boxes, then circles).

    - The surrounding walls lie beyond the edges of the inner area: a ray with both ends inside
      it, by ``margin``, misses them.
    - Another box lies beyond the tangent line at its point closest to the robot's centre: a ray
      reaches it only if it crosses that line (tested for robots within ``reach_m`` of one).
    - Circles exactly: the ray's closest approach to the centre, within ``circle_reach2``
      squared (radius plus margin)."""
    k_n, s_n, r_n = ux.shape
    hit = np.zeros((k_n, s_n, r_n), np.bool_)
    n_circles = circles.shape[0]
    for k in range(k_n):
        near_box = False
        for b in range(n_walls, n_boxes):
            near_box = near_box or d[k, b] < reach_m
        near_circle = False
        for q in range(n_circles):
            near_circle = near_circle or d[k, n_boxes + q] < reach_m
        for s in range(s_n):
            x0, y0 = fx[k, s], fy[k, s]
            for r in range(r_n):
                dx, dy = ux[k, s, r], uy[k, s, r]
                ex, ey = x0 + range_m * dx, y0 + range_m * dy
                h = (min(x0, ex) <= margin or max(x0, ex) >= width_m - margin
                     or min(y0, ey) <= margin or max(y0, ey) >= height_m - margin)
                if not h and near_box:
                    for b in range(n_walls, n_boxes):
                        ahead = (x0 - cx[k]) * nx[k, b] + (y0 - cy[k]) * ny[k, b]
                        depth = max((dx * nx[k, b] + dy * ny[k, b]) * -range_m, 0.0)
                        if depth + box_margin[b] >= d[k, b] + ahead:
                            h = True
                            break
                if not h and near_circle:
                    for q in range(n_circles):
                        wx, wy = circles[q, 0] - x0, circles[q, 1] - y0
                        along = dx * wx + dy * wy
                        t = min(max(along, 0.0), range_m)       # the closest point's
                        if wx * wx + wy * wy - t * (2 * along - t) <= circle_reach2[q]:
                            h = True                             # squared distance
                            break
                hit[k, s, r] = h
    return hit


@njit(cache=True)
def _box_frame(px, py, box_c, box_cos, box_sin, aligned, b):
    """A point in box b's own frame (numpy's rotation formula; none for an unrotated box)."""
    qx, qy = px - box_c[b, 0], py - box_c[b, 1]
    if not aligned:
        qx, qy = qx * box_cos[b] + qy * box_sin[b], qy * box_cos[b] - qx * box_sin[b]
    return qx, qy


@njit(cache=True)
def _positive(a):
    return a if a >= 0.0 else 0.0    # np.maximum(a, 0.0), signed zeros included


@njit(cache=True)
def distance_legs(px, py, box_c, box_h, box_cos, box_sin, aligned, circles):
    """The two legs (K, M) whose hypotenuse is the distance from points (K,) to each solid:
    a box's outside offsets along its axes, a circle's centre offset (``signed_distance``)."""
    nb, nc = box_c.shape[0], circles.shape[0]
    a, b = np.empty((px.shape[0], nb + nc)), np.empty((px.shape[0], nb + nc))
    for k in range(px.shape[0]):
        for j in range(nb):
            qx, qy = _box_frame(px[k], py[k], box_c, box_cos, box_sin, aligned, j)
            a[k, j] = _positive(abs(qx) - box_h[j, 0])
            b[k, j] = _positive(abs(qy) - box_h[j, 1])
        for q in range(nc):
            a[k, nb + q], b[k, nb + q] = px[k] - circles[q, 0], py[k] - circles[q, 1]
    return a, b


@njit(cache=True)
def distance_finish(px, py, hyp, box_c, box_h, box_cos, box_sin, aligned, circles):
    """Signed distances and outward unit normals (K, M) from the hypotenuses of
    ``distance_legs`` (numpy's ``hypot``): inside a box, the distance to its nearest side."""
    nb, nc = box_c.shape[0], circles.shape[0]
    d, nx, ny = np.empty_like(hyp), np.empty_like(hyp), np.empty_like(hyp)
    for k in range(px.shape[0]):
        for j in range(nb):
            qx, qy = _box_frame(px[k], py[k], box_c, box_cos, box_sin, aligned, j)
            ax, ay = abs(qx) - box_h[j, 0], abs(qy) - box_h[j, 1]
            sx = -1.0 if qx < 0 else 1.0
            sy = -1.0 if qy < 0 else 1.0
            out = hyp[k, j]
            if out == 0.0:   # inside
                d[k, j] = ax if ax >= ay else ay
                lx, ly = (sx, 0.0) if ax >= ay else (0.0, sy)
            else:
                d[k, j] = out
                lx, ly = _positive(ax) * sx / out, _positive(ay) * sy / out
            if aligned:
                nx[k, j], ny[k, j] = lx, ly
            else:
                nx[k, j] = lx * box_cos[j] - ly * box_sin[j]
                ny[k, j] = lx * box_sin[j] + ly * box_cos[j]
        for q in range(nc):
            r = hyp[k, nb + q]
            d[k, nb + q] = r - circles[q, 2]
            if r > 0:
                nx[k, nb + q] = (px[k] - circles[q, 0]) / r
                ny[k, nb + q] = (py[k] - circles[q, 1]) / r
            else:            # at the centre: any direction
                nx[k, nb + q], ny[k, nb + q] = 1.0, 0.0
    return d, nx, ny
