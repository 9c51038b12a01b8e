"""Compiled inner loops (numba) of the batched simulator, where numpy would spend a step's time
on the overhead of a few hundred small calls rather than on arithmetic.

Two kinds:
- decisions (which rays can hit a solid, or surely hit a post): conservative 2-D tests whose
  rounding never matters;
- values: the same IEEE operations, in the same order, as the numpy formulas they replaced, so
  the bits are the same (``tests/test_kernels.py``). Their transcendental functions are the C
  library's (sin, cos, acos, hypot), as numpy's are on most processors; on one with AVX-512,
  numpy has SIMD versions of its own of arccos and hypot (and numpy 1.x of sin and cos) whose
  last bits differ, so there the kernels give the bits every other processor gives.

Each kernel does a whole stretch of a step between PyBullet's ray casts: a read is ``read_rows``,
``ir_rays``, the cast, ``light_rays``, the occlusion casts (seldom any), ``light_frames``; a move
is ``command`` (at ``drive``) and ``move``. A call costs about 0.07 us an array argument and over
1 us an array it returns, so kernels fill buffers (the world's, the sensors') and return counts.

Compiled on first use and cached beside this file (``khepera_s2r.compiled``), so only the first
run after an install pays the compilation (seconds).
"""

from __future__ import annotations

import numpy as np
from ..compiled import jit


@jit
def read_rows(x, y, th, seen, every, sensor_xy, sensor_heading, clearance, sense_m, sd_at, rows,
              spose, centre, near, stale):
    """What a read must model, into the first places of its buffers: the robots that moved
    since the last read (all if ``every``) in ``rows``, whose poses are then noted in ``seen``
    (3, N); their sensors' positions and headings ``spose`` (3, K, 8), their centres (2, K),
    which of them may see a solid (clearance below ``sense_m``), and the positions of the near
    ones whose centre distances (kept at ``sd_at``) are stale. Returns K and how many are."""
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
            near[m] = clearance[k] < sense_m
            if near[m] and (sd_at[k, 0] != x[k] or sd_at[k, 1] != y[k]):
                stale[n_stale] = m
                n_stale += 1
            m += 1
        seen[0, k], seen[1, k], seen[2, k] = x[k], y[k], th[k]
    return m, n_stale


@jit
def _may_hit(x0, y0, dx, dy, cx, cy, d, nx, ny, range_m, margin, width_m, height_m, n_walls,
             n_boxes, near_box, near_circle, box_margin, circles, circle_reach2):
    """Whether the ray from (x0, y0) along (dx, dy) of the robot centred at (cx, cy), with
    distances d and normals n (M,) to the solids, can hit one: a conservative 2-D test
    (``ir_rays``)."""
    ex, ey = x0 + range_m * dx, y0 + range_m * dy
    if (min(x0, ex) <= margin or max(x0, ex) >= width_m - margin
            or min(y0, ey) <= margin or max(y0, ey) >= height_m - margin):
        return True
    if near_box:
        for b in range(n_walls, n_boxes):
            ahead = (x0 - cx) * nx[b] + (y0 - cy) * ny[b]
            depth = max((dx * nx[b] + dy * ny[b]) * -range_m, 0.0)
            if depth + box_margin[b] >= d[b] + ahead:
                return True
    if near_circle:
        for q in range(circles.shape[0]):
            wx, wy = circles[q, 0] - x0, circles[q, 1] - y0
            along = dx * wx + dy * wy
            t = min(max(along, 0.0), range_m)                     # the closest point's
            if wx * wx + wy * wy - t * (2 * along - t) <= circle_reach2[q]:   # squared distance
                return True
    return False


@jit
def ir_rays(k_n, spose, near, centre, sd, rows, cull, offsets, height_m, range_m, margin,
            width_m, height_area_m, n_walls, n_boxes, reach_m, box_margin, circles, circle_reach2,
            index, frm, to, cost):
    """The IR rays to cast, of the sensors (first k_n of spose (3, ., 8): x, y, heading) of
    robots centred at ``centre`` (2, .), each ray turned by its offset: the (robot, sensor, ray)
    of each in ``index`` and its ends in frm, to (first places of (K x 8 x rays, 3) buffers) at
    the sensors' height, each added to ``cost`` (N,) at its robot's row; returns how many.
    With ``cull``, only rays of the robots flagged ``near`` that can hit a solid, by a
    conservative 2-D test, given the centres' signed distances and normals ``sd`` (3, ., M),
    robot k's in row rows[k]:

    - the surrounding walls lie beyond the edges of the inner area: a ray with both ends inside
      it, by ``margin``, misses them;
    - another box lies beyond the tangent line at its point closest to the robot's centre: a ray
      reaches it only if it crosses that line (for robots within ``reach_m`` of one);
    - circles exactly: the ray's closest approach to the centre, within ``circle_reach2``."""
    sx, sy, sth, cx, cy = spose[0], spose[1], spose[2], centre[0], centre[1]
    s_n, r_n = sx.shape[1], offsets.shape[0]
    m = 0
    for k in range(k_n):
        if cull and not near[k]:
            continue
        near_box, near_circle = False, False
        d, nx, ny = sd[0, rows[k]], sd[1, rows[k]], sd[2, rows[k]]
        if cull:
            for b in range(n_walls, n_boxes):
                near_box = near_box or d[b] < reach_m
            for q in range(circles.shape[0]):
                near_circle = near_circle or d[n_boxes + q] < reach_m
        for s in range(s_n):
            x0, y0 = sx[k, s], sy[k, s]
            for r in range(r_n):
                a = sth[k, s] + offsets[r]
                dx, dy = np.cos(a), np.sin(a)
                if cull and not _may_hit(x0, y0, dx, dy, cx[k], cy[k], d, nx, ny, range_m, margin,
                                         width_m, height_area_m, n_walls, n_boxes, near_box,
                                         near_circle, box_margin, circles, circle_reach2):
                    continue
                index[m, 0], index[m, 1], index[m, 2] = k, s, r
                frm[m, 0], frm[m, 1], frm[m, 2] = x0, y0, height_m
                to[m, 0], to[m, 1], to[m, 2] = x0 + range_m * dx, y0 + range_m * dy, height_m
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
def ir_values(n, near, cull, index, frac, range_m, curve_m, curve_value, weights):
    """Proximity values (N, 8): each ray's hit fraction (1 for a ray not cast) through the
    sensor's distance curve, weighted in the rays' order; 0 for robots not ``near`` (or every
    robot, when no ray was cast)."""
    r_n = weights.shape[0]
    values = np.zeros((n, 8))
    if index.shape[0] == 0:
        return values
    full = np.ones((n, 8, r_n))
    for i in range(index.shape[0]):
        full[index[i, 0], index[i, 1], index[i, 2]] = frac[i]
    far = np.empty(r_n)   # what a ray that meets nothing adds (most of them)
    for r in range(r_n):
        far[r] = weights[r] * _interp(1.0 * range_m, curve_m, curve_value)
    for k in range(n):
        if cull and not near[k]:
            continue
        for s in range(8):
            acc = 0.0
            for r in range(r_n):
                f = full[k, s, r]
                acc += far[r] if f == 1.0 else weights[r] * _interp(f * range_m, curve_m, curve_value)
            values[k, s] = acc
    return values


@jit
def _box_frame(px, py, box_c, box_cos, box_sin, aligned, b):
    """A point in box b's own frame (numpy's rotation formula; none for an unrotated box)."""
    qx, qy = px - box_c[b, 0], py - box_c[b, 1]
    if not aligned:
        qx, qy = qx * box_cos[b] + qy * box_sin[b], qy * box_cos[b] - qx * box_sin[b]
    return qx, qy


@jit
def _positive(a):
    return a if a >= 0.0 else 0.0    # np.maximum(a, 0.0), signed zeros included


@jit
def legs_into(px, py, m, box_c, box_h, box_cos, box_sin, aligned, circles, a, b):
    """The two legs a, b (m, M) (in place) whose hypotenuse is the distance from the first m
    points to each solid: a box's outside offsets along its axes, a circle's centre offset."""
    nb, nc = box_c.shape[0], circles.shape[0]
    for k in range(m):
        for j in range(nb):
            qx, qy = _box_frame(px[k], py[k], box_c, box_cos, box_sin, aligned, j)
            a[k, j] = _positive(abs(qx) - box_h[j, 0])
            b[k, j] = _positive(abs(qy) - box_h[j, 1])
        for q in range(nc):
            a[k, nb + q], b[k, nb + q] = px[k] - circles[q, 0], py[k] - circles[q, 1]


@jit
def distance_legs(px, py, box_c, box_h, box_cos, box_sin, aligned, circles):
    """``legs_into`` for points (K,): the legs (K, M) (``signed_distance``)."""
    m = box_c.shape[0] + circles.shape[0]
    a, b = np.empty((px.shape[0], m)), np.empty((px.shape[0], m))
    legs_into(px, py, px.shape[0], box_c, box_h, box_cos, box_sin, aligned, circles, a, b)
    return a, b


@jit
def finish_into(px, py, m, hyp, box_c, box_h, box_cos, box_sin, aligned, circles, d, nx, ny):
    """Signed distances and outward unit normals (m, M) (in place) of the first m points from
    the hypotenuses of their legs: inside a box, the distance to its
    nearest side."""
    nb, nc = box_c.shape[0], circles.shape[0]
    for k in range(m):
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


@jit
def signed_distances(px, py, box_c, box_h, box_cos, box_sin, aligned, circles):
    """Signed distances and outward normals (K, M) of points (K,) from every solid: the legs
    (``legs_into``), their hypotenuses, then ``finish_into`` (``Geometry.signed_distance``)."""
    a, b = distance_legs(px, py, box_c, box_h, box_cos, box_sin, aligned, circles)
    d, nx, ny = np.empty_like(a), np.empty_like(a), np.empty_like(a)
    finish_into(px, py, px.shape[0], np.hypot(a, b), box_c, box_h, box_cos, box_sin, aligned,
                circles, d, nx, ny)
    return d, nx, ny


@jit
def segment_near(ax, ay, bx, by, margin, box_c, box_h, box_cos, box_sin, circles, skip):
    """Whether the segment a->b passes within ``margin`` of a solid not flagged in ``skip``
    (M,): a slab test in each box's frame, the closest approach to each circle's centre."""
    nb = box_c.shape[0]
    for j in range(nb):
        if skip[j]:
            continue
        t0, t1 = 0.0, 1.0
        for axis in range(2):
            c, s = box_cos[j], box_sin[j]
            p0x, p0y = ax - box_c[j, 0], ay - box_c[j, 1]
            p1x, p1y = bx - box_c[j, 0], by - box_c[j, 1]
            if axis == 0:
                p0, p1 = p0x * c + p0y * s, p1x * c + p1y * s
            else:
                p0, p1 = -p0x * s + p0y * c, -p1x * s + p1y * c
            h = box_h[j, axis] + margin
            d = p1 - p0
            if d == 0:
                if abs(p0) > h:
                    t0, t1 = 1.0, 0.0
            else:
                ta, tb = (-h - p0) / d, (h - p0) / d
                t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        if t0 <= t1:
            return True
    ex, ey = bx - ax, by - ay
    ee = ex * ex + ey * ey
    for q in range(circles.shape[0]):
        if skip[nb + q]:
            continue
        r = circles[q, 2] + margin
        if _approach2(ax, ay, ex, ey, ee, circles[q, 0], circles[q, 1]) <= r * r:
            return True
    return False


@jit
def _approach2(ax, ay, ex, ey, ee, px, py):
    """The squared distance from (px, py) to the segment from a along e (ee = |e|^2)."""
    wx, wy = px - ax, py - ay
    t = min(max((wx * ex + wy * ey) / (ee if ee > 0 else 1.0), 0.0), 1.0)
    cx, cy = wx - t * ex, wy - t * ey
    return cx * cx + cy * cy


@jit
def segment_crosses(ax, ay, bx, by, margin, circles, skip):
    """Whether the segment a->b surely crosses a circle (a cylinder, a lamp post) not flagged in
    ``skip`` (M,), boxes first: it passes within the radius less ``margin`` of the centre and
    both its ends lie beyond the radius plus ``margin``, so that a ray cast along it hits
    whatever the cast's rounding (Bullet strays by under 1 mm across a cylinder, and only
    outwards). Boxes are left to the ray: Bullet rounds their corners."""
    nb = skip.shape[0] - circles.shape[0]
    ex, ey = bx - ax, by - ay
    ee = ex * ex + ey * ey
    for q in range(circles.shape[0]):
        if skip[nb + q]:
            continue
        wx, wy = circles[q, 0] - ax, circles[q, 1] - ay
        vx, vy = circles[q, 0] - bx, circles[q, 1] - by
        r_out, r_in = circles[q, 2] + margin, circles[q, 2] - margin
        if r_in <= 0 or wx * wx + wy * wy <= r_out * r_out or vx * vx + vy * vy <= r_out * r_out:
            continue
        if _approach2(ax, ay, ex, ey, ee, circles[q, 0], circles[q, 1]) < r_in * r_in:
            return True
    return False


@jit
def segments_near(ax, ay, bx, by, margin, box_c, box_h, box_cos, box_sin, circles, skip):
    """``segment_near`` for segments (K,), with ``skip`` (K, M)."""
    out = np.zeros(ax.shape[0], np.bool_)
    for k in range(ax.shape[0]):
        out[k] = segment_near(ax[k], ay[k], bx[k], by[k], margin, box_c, box_h, box_cos, box_sin,
                              circles, skip[k])
    return out


@jit
def lamp_lines(terms, sx, sy, cx, cy, use_grid, lamp_xy, shadow, cell, lines, legs):
    """The lines (robot, sensor, lamp) of sensors (K, 8) that a lamp shines on (``terms``
    (K, 8, sources) above 0), into the first places of ``lines`` (3, .), with their legs
    (4, .): each sensor's position and its offset to the lamp; with ``use_grid``, only from
    robots standing in a cell of ``shadow`` (gx, gy, L) where that lamp can be hidden (all,
    should one stand off the grid). Returns how many."""
    n, s_n = sx.shape
    l_n = lamp_xy.shape[0]
    ix, iy = np.floor(cx / cell), np.floor(cy / cell)
    for k in range(n):
        if not (ix[k] >= 0 and iy[k] >= 0 and ix[k] < shadow.shape[0] and iy[k] < shadow.shape[1]):
            use_grid = False
    m = 0
    for k in range(n):
        for s in range(s_n):
            for j in range(l_n):
                if terms[k, s, j] > 0 and (not use_grid or shadow[int(ix[k]), int(iy[k]), j]):
                    lines[0, m], lines[1, m], lines[2, m] = k, s, j
                    fx, fy = sx[k, s], sy[k, s]
                    legs[0, m], legs[1, m] = fx, fy
                    legs[2, m], legs[3, m] = lamp_xy[j, 0] - fx, lamp_xy[j, 1] - fy
                    m += 1
    return m


@jit
def occlusion_rays(lines, legs, dist, cx, cy, cull, lamp_xy, lamp_r, width_m, height_m,
                   height_ray_m, ray_margin, sure_margin, robot_margin, box_c, box_h, box_cos,
                   box_sin, circles, skip, order, frm, to, counts):
    """The occlusion rays for the lines (3, K) from sensors (fx, fy) along the offsets (dx, dy)
    (``legs``) of length ``dist`` to 1 mm short of the lamp post. Each line
    goes to a group: 0, the lamp surely hidden (with ``cull``: the ray would surely cross a
    post or cylinder that can hide it, ``segment_crosses``); then the rays to cast, in the main world (1,
    a sensor outside the arena) or in the lamp's own (2 + its index). With ``cull``, a ray that
    passes near no solid that can hide its lamp is in none (from outside the arena, the line
    from the robot's centre to the lamp is tested). Into the first places of the buffers: the
    lines by group in ``order``, the rays' ends in that order in frm, to, and the count per
    group in ``counts`` (2 + lamps,); returns how many lines have a group."""
    r, li = lines[0], lines[2]
    fx, fy, dx, dy = legs[0], legs[1], legs[2], legs[3]
    k_n, l_n = r.shape[0], lamp_xy.shape[0]
    ex, ey, group = np.empty(k_n), np.empty(k_n), np.empty(k_n, np.int64)
    counts[:] = 0
    for i in range(k_n):
        a = dist[i] - lamp_r[li[i]] - 1e-3
        stop = (a if a >= 1e-4 else 1e-4) / (dist[i] if dist[i] >= 1e-9 else 1e-9)
        ex[i], ey[i] = fx[i] + dx[i] * stop, fy[i] + dy[i] * stop
        outside = fx[i] <= 0 or fy[i] <= 0 or fx[i] >= width_m or fy[i] >= height_m
        g = 1 if outside else li[i] + 2
        if cull and outside:
            if not segment_near(cx[r[i]], cy[r[i]], lamp_xy[li[i], 0], lamp_xy[li[i], 1],
                                robot_margin, box_c, box_h, box_cos, box_sin, circles, skip[li[i]]):
                g = -1
        elif cull:
            if segment_crosses(fx[i], fy[i], ex[i], ey[i], sure_margin, circles, skip[li[i]]):
                g = 0
            elif not segment_near(fx[i], fy[i], ex[i], ey[i], ray_margin, box_c, box_h, box_cos,
                                  box_sin, circles, skip[li[i]]):
                g = -1
        group[i] = g
        if g >= 0:
            counts[g] += 1
    total = counts.sum()
    order[:total] = np.argsort(group, kind="mergesort")[k_n - total:]
    for q in range(total):
        i = order[q]
        frm[q, 0], frm[q, 1], frm[q, 2] = fx[i], fy[i], height_ray_m
        to[q, 0], to[q, 1], to[q, 2] = ex[i], ey[i], height_ray_m
    return total


@jit
def light_cosines(sx, sy, sth, lamp_xy, point_xyz, point_z2, win_heading):
    """For sensors (N, 8) at (sx, sy) facing sth: the cosine of the angle to each source
    (N, 8, lamps + points + windows), clipped to [-1, 1] for ``arccos``, and the
    squared distances (N, 8, lamps + points)."""
    n, s_n = sx.shape
    nl, npt, nw = lamp_xy.shape[0], point_xyz.shape[0], win_heading.shape[0]
    cosine, d2 = np.empty((n, s_n, nl + npt + nw)), np.empty((n, s_n, nl + npt))
    for k in range(n):
        for s in range(s_n):
            c, si = np.cos(sth[k, s]), np.sin(sth[k, s])
            for j in range(nl + npt + nw):
                if j < nl + npt:
                    if j < nl:
                        dx, dy = lamp_xy[j, 0] - sx[k, s], lamp_xy[j, 1] - sy[k, s]
                        d2[k, s, j] = dx * dx + dy * dy
                    else:
                        dx, dy = point_xyz[j - nl, 0] - sx[k, s], point_xyz[j - nl, 1] - sy[k, s]
                        d2[k, s, j] = dx * dx + dy * dy + point_z2[j - nl]
                    a = (dx * c + dy * si) / np.sqrt(d2[k, s, j] + 1e-12)
                else:
                    a = np.cos(sth[k, s] - win_heading[j - nl - npt])
                a = a if a >= -1.0 else -1.0
                cosine[k, s, j] = a if a <= 1.0 else 1.0
    return cosine, d2


@jit
def light_terms(angle, d2, half, core2, lamp_gain, point_gain, win_gain):
    """Each source's irradiance (N, 8, sources) from its angle off the sensor's axis: the cone
    response cos(angle x 90 / half) inside the cone, 0 outside; lamps and point lights fall
    off with the squared distance (softened by the core radius), windows do not."""
    n, s_n, m = angle.shape
    nl, npt = lamp_gain.shape[0], point_gain.shape[0]
    out = np.empty((n, s_n, m))
    for k in range(n):
        for s in range(s_n):
            for j in range(m):
                a = angle[k, s, j]
                g = np.cos(a * (np.pi / 2) / half) if a < half else 0.0
                if j < nl:
                    out[k, s, j] = g * lamp_gain[j] / (d2[k, s, j] + core2)
                elif j < nl + npt:
                    out[k, s, j] = g * point_gain[j - nl] / (d2[k, s, j] + core2)
                else:
                    out[k, s, j] = g * win_gain[j - nl - npt]
    return out


@jit
def light_rays(k_n, near, index, frac, rows, clean, spose, centre, cull, range_m, curve_m,
               curve_value, weights, lamp_xy, point_xyz, point_z2, win_heading, half, core2,
               lamp_gain, point_gain, win_gain, shadows, shadow, cell, lamp_r, width_m, height_m,
               height_ray_m, ray_margin, sure_margin, robot_margin, box_c, box_h, box_cos,
               box_sin, circles, skip, occlusion_cost, cost, terms, lines, legs, order, frm,
               to, counts):
    """What lies between the IR casts and the occlusion casts of a read of the robots
    rows[:k_n], their sensors and centres in spose and centre (``ir_rays``), the IR rays'
    ``index`` and hit fractions ``frac``: their proximity values (``ir_values``) into clean[0] (N, 8),
    each light source's irradiance (``light_cosines``, ``light_terms``) into terms (K, 8,
    sources), and, when ``shadows`` (a lamp can be hidden somewhere), the lines from a sensor
    to a lamp (``lamp_lines``) and their occlusion rays (``occlusion_rays``) into the buffers
    that follow, each ray to cast adding ``occlusion_cost`` (IR rays) to ``cost`` (N,) at its
    robot's row. Returns the IR rays that hit, the lines, and the lines given a group."""
    n = k_n   # the robots modelled
    sx, sy, sth, cx, cy = spose[0, :n], spose[1, :n], spose[2, :n], centre[0, :n], centre[1, :n]
    values = ir_values(n, near, cull, index[:frac.size], frac, range_m, curve_m, curve_value,
                       weights)
    hits = 0
    for i in range(frac.size):
        hits += frac[i] < 1.0
    for a in range(n):
        clean[0, rows[a]] = values[a]
    cosine, d2 = light_cosines(sx, sy, sth, lamp_xy, point_xyz, point_z2, win_heading)
    terms[:n] = light_terms(np.arccos(cosine), d2, half, core2, lamp_gain, point_gain, win_gain)
    if not shadows:
        return hits, 0, 0
    m = lamp_lines(terms[:n], sx, sy, cx, cy, cull, lamp_xy, shadow, cell, lines, legs)
    if m == 0:
        return hits, 0, 0
    total = occlusion_rays(lines[:, :m], legs[:, :m], np.hypot(legs[2, :m], legs[3, :m]), cx, cy,
                           cull, lamp_xy, lamp_r, width_m, height_m, height_ray_m, ray_margin,
                           sure_margin, robot_margin, box_c, box_h, box_cos, box_sin, circles,
                           skip, order, frm, to, counts)
    for q in range(counts[0], total):   # those that surely cross a post are not cast
        cost[rows[lines[0, order[q]]]] += occlusion_cost
    return hits, m, total


@jit
def light_values(terms, lines, cast, frac, n_lamps, n_points, ambient, dark, bright):
    """Light values (N, 8) from each source's irradiance (N, 8, sources), once the lamps
    hidden behind a solid are put out (in place): those of the lines (3, K) (robot, sensor,
    lamp) ``cast`` whose ray hit (fraction ``frac`` below 1). Then the ambient
    light plus the lamps', the point lights' and the windows' sums (each numpy's pairwise sum),
    through the sensor's response dark - (dark - bright) e / (1 + e)."""
    for q in range(cast.shape[0]):
        if frac[q] < 1.0:
            i = cast[q]
            terms[lines[0, i], lines[1, i], lines[2, i]] = 0.0
    n, s_n, m = terms.shape
    out = np.empty((n, s_n))
    for k in range(n):
        for s in range(s_n):
            e = ambient
            lo = 0
            for hi in (n_lamps, n_lamps + n_points, m):
                if hi > lo:
                    e = e + _pairwise(terms[k, s], lo, hi - lo)
                lo = hi
            out[k, s] = dark - (dark - bright) * e / (1.0 + e)
    return out


@jit
def light_frames(k_n, terms, lines, order, frac, rows, clean, u, noisy, n_lamps, n_points,
                 ambient, dark, bright, band, top, out):
    """``light_values`` of the robots rows[:k_n] (their terms (k_n, 8, sources), the lines and
    the first order[:frac.size] of them cast) into clean[1] (N, 8), then every robot's frames
    from clean into out (2, N, 8) (``quantize``)."""
    light = light_values(terms[:k_n], lines, order[:frac.size], frac, n_lamps, n_points, ambient,
                         dark, bright)
    for a in range(k_n):
        clean[1, rows[a]] = light[a]
    quantize(clean[0], clean[1], u, noisy, band, top, out)


@jit
def quantize(prox, light, u, noisy, band, top, out):
    """Integer frames (2, N, 8) into ``out`` (proximity, light) of noise-free values: each
    times 1 + band (2u - 1) when ``noisy`` (u (N, 16): proximity, then light), rounded half to
    even, within 0..top."""
    n = prox.shape[0]
    for k in range(n):
        for i in range(16):
            v = prox[k, i] if i < 8 else light[k, i - 8]
            if noisy:
                v = v * (1.0 + band[i] * (2.0 * u[k, i] - 1.0))
            v = np.rint(v)
            v = v if v >= 0 else 0.0
            v = v if v <= top[i] else top[i]
            out[i // 8, k, i % 8] = np.int64(v)


# ---- motion and contacts ---------------------------------------------------------------------

@jit
def arc_piece(x, y, th, v, w, dt, pieces, i, rows, x0, y0, chord):
    """Move the robots with more than ``i`` pieces along one piece of their exact arc (in
    place): their rows, where they were and the chords' lengths go to the first places of
    rows, x0, y0 and chord; returns how many."""
    m = 0
    for j in range(x.shape[0]):
        if pieces[j] <= i:
            continue
        h = dt / pieces[j]
        half = 0.5 * w[j] * h
        z = np.pi * (half / np.pi)
        c = v[j] * h * (np.sin(z) / z if z != 0 else 1.0)   # numpy's sinc: smooth through w = 0
        rows[m], x0[m], y0[m], chord[m] = j, x[j], y[j], abs(c)
        x[j] = x0[m] + c * np.cos(th[j] + half)
        y[j] = y0[m] + c * np.sin(th[j] + half)
        th[j] = th[j] + 2 * half
        m += 1
    return m


@jit
def _block(v, lo, n):
    """numpy's pairwise sum of a run v[lo:lo + n] of at most 128 values: in order below 8,
    else in eight interleaved partial sums added as a tree, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += v[lo + i]
        return res
    r = v[lo:lo + 8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += v[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += v[lo + i]
        i += 1
    return res


@jit
def _pairwise(v, lo, n):
    """numpy's pairwise sum of v[lo:lo + n] (what ``ndarray.sum`` does along a row): a longer
    run is halved (at a multiple of 8) until the pieces are blocks. The halving is walked with
    a stack of its own, as numba cannot cache a recursive function. (numpy 1.x adds runs longer
    than its 8192-value buffer buffer by buffer; no arena has a fraction as many solids.)"""
    if n <= 128:
        return _block(v, lo, n)
    los, ns, left = np.empty(64, np.int64), np.empty(64, np.int64), np.empty(64)
    right = np.zeros(64, np.bool_)     # whether a frame's left half is done (in ``left``)
    top, los[0], ns[0] = 0, lo, n
    while True:
        if ns[top] > 128:              # descend into the left half
            h = ns[top] // 2 - (ns[top] // 2) % 8
            los[top + 1], ns[top + 1], right[top + 1] = los[top], h, False
            top += 1
            continue
        val = _block(v, los[top], ns[top])
        while True:                    # hand the sum up to the frames that wait for it
            top -= 1
            if top < 0:
                return val
            if right[top]:
                val = left[top] + val
            else:
                h = ns[top] // 2 - (ns[top] // 2) % 8
                left[top], right[top] = val, True
                top += 1
                los[top], ns[top], right[top] = los[top - 1] + h, ns[top - 1] - h, False
                break


@jit
def command(left, right, speed_max, u, band, noisy, cmd, factor):
    """Hold wheel commands (N,) clipped to the speed limit, and (when ``noisy``) each wheel's
    distortion 1 + band (2u - 1) from uniforms u (N, 2), in place in cmd and factor (N, 2)."""
    for k in range(cmd.shape[0]):
        cmd[k, 0] = min(max(float(left[k]), -speed_max), speed_max)
        cmd[k, 1] = min(max(float(right[k]), -speed_max), speed_max)
        if noisy:
            for side in range(2):
                factor[k, side] = 1.0 + band[side] * (2.0 * u[k, side] - 1.0)


@jit
def velocities(cmd, factor, unit, wheel_base, dt, piece_m, travel, kinematic, v, w, pieces):
    """The robots' speeds v and turn rates w (N,) under the held commands and, for the
    kinematic mode, the wheels' travel over dt and the number of pieces no longer than
    ``piece_m`` the move is cut into (all in place); returns the most pieces."""
    most = 1
    for k in range(cmd.shape[0]):
        vl, vr = cmd[k, 0] * unit, cmd[k, 1] * unit
        v[k] = 0.5 * (vl + vr) * factor[k, 0]
        w[k] = (vr - vl) / wheel_base * factor[k, 1]
        pieces[k] = 1
        if kinematic:
            for side in range(2):
                travel[k, side] = travel[k, side] + cmd[k, side] * unit * dt
            pieces[k] = np.int64(max(1.0, np.ceil(abs(v[k]) * dt / piece_m)))
        most = max(most, pieces[k])
    return most


# The contacts of a move piece work in buffers of a world's own (``World._work``): the moved
# robots (k, x0, y0, chord), those checked against the solids (check, px, py, their legs and
# distances), those pushed (rows). Each kernel fills their first places and returns how many.

@jit
def piece_start(x, y, th, v, w, dt, pieces, i, clearance, sense_m, box_c, box_h, box_cos,
                box_sin, aligned, circles, k, x0, y0, chord, check, px, py, legs):
    """Piece i of the move (``arc_piece``), the moved robots' clearance lowered by their
    chords (distance is 1-Lipschitz), and those that may now touch or see a solid, with the
    legs of their distances. Returns the counts of the moved and the checked."""
    nk = arc_piece(x, y, th, v, w, dt, pieces, i, k, x0, y0, chord)
    m = 0
    for a in range(nk):
        j = k[a]
        clearance[j] = clearance[j] - chord[a]
        if clearance[j] < sense_m:
            check[m], px[m], py[m] = j, x[j], y[j]
            m += 1
    legs_into(px, py, m, box_c, box_h, box_cos, box_sin, aligned, circles, legs[0], legs[1])
    return nk, m


@jit
def push_free(m, nk, iterations, check, px, py, legs, dist, rows, box_c, box_h, box_cos, box_sin,
              aligned, circles, radius_m, eps_m, contact, x, y, sd_at, sd, clearance, k, x0, y0):
    """Contacts of the m robots checked, at (px, py) with the legs of their distances: flags in
    ``contact`` (OR) those within ``eps_m`` of a solid, pushes those that penetrate one out
    along the normals (``push_out``), up to ``iterations`` times with their distances anew (a
    push may reach another solid), then settles them (``settle``: those still stuck go back to
    where they were before the piece, for the nk moved)."""
    finish_into(px, py, m, np.hypot(legs[0, :m], legs[1, :m]), box_c, box_h, box_cos, box_sin,
                aligned, circles, dist[0], dist[1], dist[2])
    nr = 0
    for a in range(m):
        if dist[0, a, :].min() - radius_m < eps_m:
            contact[check[a]] = True
        if (dist[0, a, :] < radius_m).any():
            rows[nr] = a
            nr += 1
    nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m)
    for i in range(iterations):
        if nr == 0:
            break
        qx, qy = px[rows[:nr]], py[rows[:nr]]
        legs_into(qx, qy, nr, box_c, box_h, box_cos, box_sin, aligned, circles, legs[0], legs[1])
        new = np.empty((3, nr, dist.shape[2]))
        finish_into(qx, qy, nr, np.hypot(legs[0, :nr], legs[1, :nr]), box_c, box_h, box_cos,
                    box_sin, aligned, circles, new[0], new[1], new[2])
        for a in range(nr):
            dist[:, rows[a]] = new[:, a]
        nr = still_inside(rows, nr, dist[0], radius_m)
        nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m) if i < iterations - 1 else 0
    settle(m, check, px, py, dist, radius_m, eps_m, x, y, sd_at, sd, clearance, nk, k, x0, y0)


@jit
def move(x, y, th, cmd, factor, unit, wheel_base, dt, piece_m, travel, clearance, sense_m,
         box_c, box_h, box_cos, box_sin, aligned, circles, radius_m, eps_m, iterations, sd_at, sd,
         contact, was, collisions, onset, fw, iw, legs, dist):
    """One kinematic move of dt under the held commands: the speeds (``velocities``), then
    piece by piece along the arc (``piece_start``) the contacts of the robots that may touch a
    solid (``push_free``); ``contact`` (N,) starts cleared; then the ``onsets`` since ``was``.
    fw (7, N) and iw (4, N) are the world's buffers: v, w, x0, y0, chord, px, py and pieces, k,
    check, rows."""
    v, w, x0, y0, chord, px, py = fw[0], fw[1], fw[2], fw[3], fw[4], fw[5], fw[6]
    pieces, k, check, rows = iw[0], iw[1], iw[2], iw[3]
    most = velocities(cmd, factor, unit, wheel_base, dt, piece_m, travel, True, v, w, pieces)
    for i in range(most):
        nk, m = piece_start(x, y, th, v, w, dt, pieces, i, clearance, sense_m, box_c, box_h,
                            box_cos, box_sin, aligned, circles, k, x0, y0, chord, check, px, py,
                            legs)
        if m:
            push_free(m, nk, iterations, check, px, py, legs, dist, rows, box_c, box_h, box_cos,
                      box_sin, aligned, circles, radius_m, eps_m, contact, x, y, sd_at, sd,
                      clearance, k, x0, y0)
    onsets(contact, was, collisions, onset)


@jit
def push_out(rows, nr, d, nx, ny, x, y, radius_m):
    """Push the robots rows[:nr] out of the solids by their penetration along each normal (in
    place); keeps in rows, and counts, those the push moved (a push below rounding leaves a
    robot where it was, and every further one would too)."""
    m = d.shape[1]
    px, py = np.empty(m), np.empty(m)
    kept = 0
    for a in range(nr):
        j = rows[a]
        for q in range(m):
            pen = radius_m - d[j, q]
            pen = pen if pen >= 0.0 else 0.0
            px[q], py[q] = pen * nx[j, q], pen * ny[j, q]
        nx_, ny_ = x[j] + _pairwise(px, 0, m), y[j] + _pairwise(py, 0, m)
        if nx_ != x[j] or ny_ != y[j]:
            rows[kept] = j
            kept += 1
        x[j], y[j] = nx_, ny_
    return kept


@jit
def still_inside(rows, nr, d, radius_m):
    """Keeps in rows, and counts, those of rows[:nr] whose distances d still penetrate a solid."""
    kept = 0
    for a in range(nr):
        if (d[rows[a]] < radius_m).any():
            rows[kept] = rows[a]
            kept += 1
    return kept


@jit
def settle(m, check, px, py, dist, radius_m, eps_m, x, y, sd_at, sd, clearance, nk, k, x0, y0):
    """Write the m checked robots back: their positions, their distances and normals kept for
    the next reading (``sd_at``, ``sd``), their clearance (a lower bound, 0 when stuck). A
    robot stuck inside a solid is then put back where it was before the piece (x0, y0)."""
    stuck = np.zeros(x.shape[0], np.bool_)
    for a in range(m):
        j = check[a]
        x[j], y[j] = px[a], py[a]
        sd_at[j, 0], sd_at[j, 1] = px[a], py[a]
        sd[:, j] = dist[:, a]
        c = dist[0, a, :].min() - radius_m
        stuck[j] = c < -eps_m
        clearance[j] = 0.0 if stuck[j] else (c if c >= 0.0 else 0.0)
    for a in range(nk):
        if stuck[k[a]]:
            x[k[a]], y[k[a]] = x0[a], y0[a]


@jit
def onsets(contact, was, collisions, onset):
    """Contact that began this step into ``onset`` (N,), counted into ``collisions``."""
    for k in range(onset.size):
        onset[k] = contact[k] and not was[k]
        collisions[k] += onset[k]
