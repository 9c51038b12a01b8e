"""Ambient-light sensing: the irradiance at each of the 8 sensors from the lamps, the room's point
lights and its windows, each through the angular response of the sensor's cone (Michel's model
with a 60-degree cone is cos(1.5 angle)), lamps and point lights falling off with the squared
distance; a lamp hidden behind a solid is put out, as an occlusion ray (PyBullet's cast, strung by
``sensors``) from the sensor to the lamp finds. Then the sensor's response to the sum.

Speed comes from casting few occlusion rays: a sensor-lamp line gets one only from where the lamp
can be hidden at all (the shadow grid, ``shadow_grid``) and only if it passes near an interior
solid (the surrounding walls never stand between two points inside the arena), cast in a world of
its own holding only the solids that can hide its lamp, and none when it surely crosses a post.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import jit, plain
from .geometry import Geometry, Solids, segment_crosses, segment_near
from .pairwise import pairwise_sum

# An occlusion ray is not cast when it surely crosses a cylinder or a lamp post: within its radius
# less this of the centre, both ends beyond the radius plus this (Bullet's casts stray by under
# 1 mm across a cylinder, and only outwards: measured; boxes' corners it rounds).
SURE_MARGIN_M = 1e-4
# What an occlusion ray costs PyBullet, in IR rays: it runs up to a metre, often grazing a post
# (about 23 us against 2 us, measured on the final population of the paper's run)
OCCLUSION_RAY_COST = 10


class LightModel(NamedTuple):
    """The light sources and the sensors' response, for an arena's life. Sources in order:
    the lit lamps, the point lights, the windows."""
    lamp_xy: np.ndarray      # (L, 2)
    point_xyz: np.ndarray    # (P, 3) relative to the sensors' height
    point_z2: np.ndarray     # (P,) their squared heights
    win_heading: np.ndarray  # (W,) radians
    half: float              # the cone's half angle
    core2: float             # the squared core radius that softens the fall-off
    lamp_gain: np.ndarray    # (L,), (P,), (W,)
    point_gain: np.ndarray
    win_gain: np.ndarray
    ambient: float           # uniform irradiance, in lamp units
    dark: float              # the sensor's value in the dark and in bright light
    bright: float


class Occlusion(NamedTuple):
    """What decides the occlusion rays of the sensor-lamp lines, for an arena's life."""
    shadows: bool            # a lamp can be hidden somewhere (else no line is drawn)
    grid: np.ndarray         # (gx, gy, L) bool: from a robot in this cell, the lamp can be hidden
    cell: float              # the grid's cell size
    lamp_r: np.ndarray       # (L,) the lamps' post radii
    width_m: float           # the inner area: a sensor beyond it casts in the main world
    height_m: float
    ray_height_m: float
    ray_margin: float        # how near an interior solid a ray must pass to be cast
    sure_margin: float       # SURE_MARGIN_M
    robot_margin: float      # from outside the arena, the robot centre's line's margin
    solids: Solids           # the interior solids
    skip: np.ndarray         # (L, M) a lamp's own post never hides it
    ray_cost: int            # OCCLUSION_RAY_COST


class LightWork(NamedTuple):
    """What a read's light kernels fill, for up to K robots (``light_buffers``)."""
    terms: np.ndarray    # (K, 8, sources) each source's irradiance
    lines: np.ndarray    # (3, K x 8 x L) int: robot, sensor, lamp of each sensor-lamp line
    legs: np.ndarray     # (4, .) the line's start and its offset to the lamp
    order: np.ndarray    # (.,) int: the lines given a group, by group
    frm: np.ndarray      # (., 3) their rays' ends, in that order
    to: np.ndarray
    counts: np.ndarray   # (2 + L,) int: lines per group (``occlusion_rays``)


def light_model(pr, lamps, lights, ambient: float) -> LightModel:
    """The light sources of an arena for the profile ``pr``: ``lamps`` the lit target lamps
    (``arena.Lamp``), ``lights`` the room's (``arena.Light``), ``ambient`` its uniform light.
    A window's horizontal share of its light, intensity x cos(elevation), is what reaches
    sensors that face sideways in the floor plane."""
    pts = [li for li in lights if li.kind == "point"]
    win = [li for li in lights if li.kind == "window"]
    lamp_xy = np.array([[lp.x_m, lp.y_m] for lp in lamps]).reshape(-1, 2)
    point_xyz = np.array([[li.x_m, li.y_m, li.z_m - pr.prox_height_m] for li in pts]).reshape(-1, 3)
    h2 = pr.light_half_distance_m ** 2
    return LightModel(
        lamp_xy, point_xyz, point_xyz[:, 2] ** 2, np.radians([li.heading_deg for li in win]),
        pr.light_cone_half_angle_rad, pr.light_core_radius_m ** 2,
        np.array([lp.intensity for lp in lamps], float) * h2,
        np.array([li.intensity for li in pts], float) * h2,
        np.array([li.intensity * np.cos(np.radians(li.elevation_deg)) for li in win], float),
        float(ambient), float(pr.light_dark), float(pr.light_bright))


def unshaded_values(light: LightModel, sx, sy, sth) -> np.ndarray:
    """Noise-free light values (N, 8) of sensors at (sx, sy) facing sth, no source hidden (as
    room lights never are): the same cone and fall-off as a read, the sum in numpy's order."""
    cosine, d2 = light_cosines(sx, sy, sth, plain(light))
    e = light.ambient + light_terms(np.arccos(cosine), d2, plain(light)).sum(axis=2)
    return light.dark - (light.dark - light.bright) * e / (1.0 + e)


def light_buffers(n: int, light: LightModel) -> LightWork:
    lines = n * 8 * len(light.lamp_xy)
    sources = len(light.lamp_xy) + len(light.point_xyz) + len(light.win_heading)
    return LightWork(np.empty((n, 8, sources)), np.empty((3, lines), np.int64),
                     np.empty((4, lines)), np.empty(lines, np.int64), np.empty((lines, 3)),
                     np.empty((lines, 3)), np.zeros(len(light.lamp_xy) + 2, np.int64))


def shadow_grid(interior: Geometry, lamp_xy: np.ndarray, skip: np.ndarray, margin: float,
                width_m: float, height_m: float, cells: int = 128):
    """Where in the arena a lamp can be hidden at all: per cell of a grid and lamp, whether
    the line from some point of the cell to the lamp passes near an interior solid (tested
    from the cell's centre with the margin grown by half the cell's diagonal). The grid (gx, gy,
    L) and its cell size, or None where no lamp can be hidden."""
    if len(interior.boxes) + len(interior.circ) == 0 or len(lamp_xy) == 0:
        return None, 1.0
    h = max(width_m, height_m) / cells
    gx, gy = int(np.ceil(width_m / h)), int(np.ceil(height_m / h))
    cx, cy = np.meshgrid((np.arange(gx) + 0.5) * h, (np.arange(gy) + 0.5) * h, indexing="ij")
    grid = interior.segment_may_hit(cx[..., None], cy[..., None], lamp_xy[:, 0], lamp_xy[:, 1],
                                    margin + 0.7072 * h, skip)
    return grid, h


@jit
def light_cosines(sx, sy, sth, light):
    """For sensors (N, 8) at (sx, sy) facing sth: the cosine of the angle to each source
    (N, 8, lamps + points + windows), clipped to [-1, 1] for ``arccos``, and the
    squared distances (N, 8, lamps + points)."""
    light = LightModel(*light)
    lamp_xy, point_xyz, point_z2, win_heading = (light.lamp_xy, light.point_xyz, light.point_z2,
                                                 light.win_heading)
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
def light_terms(angle, d2, light):
    """Each source's irradiance (N, 8, sources) from its angle off the sensor's axis: the cone
    response cos(angle x 90 / half) inside the cone, 0 outside; lamps and point lights fall
    off with the squared distance (softened by the core radius), windows do not."""
    light = LightModel(*light)
    half, core2 = light.half, light.core2
    lamp_gain, point_gain, win_gain = light.lamp_gain, light.point_gain, light.win_gain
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
def lamp_lines(terms, sx, sy, cx, cy, use_grid, lamp_xy, occ, lines, legs):
    """The lines (robot, sensor, lamp) of sensors (K, 8) that a lamp shines on (``terms``
    (K, 8, sources) above 0), into the first places of ``lines`` (3, .), with their legs
    (4, .): each sensor's position and its offset to the lamp; with ``use_grid``, only from
    robots standing in a cell of the shadow grid where that lamp can be hidden (all, should one
    stand off the grid). Returns how many."""
    occ = Occlusion(*occ)
    grid = occ.grid
    n, s_n = sx.shape
    l_n = lamp_xy.shape[0]
    ix, iy = np.floor(cx / occ.cell), np.floor(cy / occ.cell)
    for k in range(n):
        if not (ix[k] >= 0 and iy[k] >= 0 and ix[k] < grid.shape[0] and iy[k] < grid.shape[1]):
            use_grid = False
    m = 0
    for k in range(n):
        for s in range(s_n):
            for j in range(l_n):
                if terms[k, s, j] > 0 and (not use_grid or grid[int(ix[k]), int(iy[k]), j]):
                    lines[0, m], lines[1, m], lines[2, m] = k, s, j
                    fx, fy = sx[k, s], sy[k, s]
                    legs[0, m], legs[1, m] = fx, fy
                    legs[2, m], legs[3, m] = lamp_xy[j, 0] - fx, lamp_xy[j, 1] - fy
                    m += 1
    return m


@jit
def occlusion_rays(lines, legs, dist, cx, cy, cull, lamp_xy, occ, work):
    """The occlusion rays for the lines (3, K) from sensors (fx, fy) along the offsets (dx, dy)
    (``legs``) of length ``dist`` to 1 mm short of the lamp post. Each line
    goes to a group: 0, the lamp surely hidden (with ``cull``: the ray would surely cross a
    post or cylinder that can hide it, ``segment_crosses``); then the rays to cast, in the main
    world (1, a sensor outside the arena) or in the lamp's own (2 + its index). With ``cull``, a
    ray that passes near no solid that can hide its lamp is in none (from outside the arena, the
    line from the robot's centre to the lamp is tested). Into the first places of the buffers
    ``work``: the lines by group in ``order``, the rays' ends in that order in frm, to, and the
    count per group in ``counts`` (2 + lamps,); returns how many lines have a group."""
    occ, work = Occlusion(*occ), LightWork(*work)
    order, frm, to, counts = work.order, work.frm, work.to, work.counts
    solids, skip, lamp_r = Solids(*occ.solids), occ.skip, occ.lamp_r
    circles = solids.circles
    r, li = lines[0], lines[2]
    fx, fy, dx, dy = legs[0], legs[1], legs[2], legs[3]
    k_n = r.shape[0]
    ex, ey, group = np.empty(k_n), np.empty(k_n), np.empty(k_n, np.int64)
    counts[:] = 0
    for i in range(k_n):
        a = dist[i] - lamp_r[li[i]] - 1e-3
        stop = (a if a >= 1e-4 else 1e-4) / (dist[i] if dist[i] >= 1e-9 else 1e-9)
        ex[i], ey[i] = fx[i] + dx[i] * stop, fy[i] + dy[i] * stop
        outside = fx[i] <= 0 or fy[i] <= 0 or fx[i] >= occ.width_m or fy[i] >= occ.height_m
        g = 1 if outside else li[i] + 2
        if cull and outside:
            if not segment_near(cx[r[i]], cy[r[i]], lamp_xy[li[i], 0], lamp_xy[li[i], 1],
                                occ.robot_margin, solids, skip[li[i]]):
                g = -1
        elif cull:
            if segment_crosses(fx[i], fy[i], ex[i], ey[i], occ.sure_margin, circles, skip[li[i]]):
                g = 0
            elif not segment_near(fx[i], fy[i], ex[i], ey[i], occ.ray_margin, solids,
                                  skip[li[i]]):
                g = -1
        group[i] = g
        if g >= 0:
            counts[g] += 1
    total = counts.sum()
    order[:total] = np.argsort(group, kind="mergesort")[k_n - total:]
    for q in range(total):
        i = order[q]
        frm[q, 0], frm[q, 1], frm[q, 2] = fx[i], fy[i], occ.ray_height_m
        to[q, 0], to[q, 1], to[q, 2] = ex[i], ey[i], occ.ray_height_m
    return total


@jit
def light_terms_and_occlusion_rays(k_n, spose, centre, cull, rows, cost, light, occ, work):
    """The light stages of a read before its occlusion casts, for the robots rows[:k_n] with
    sensors and centres in spose and centre: each source's irradiance (``light_cosines``,
    ``light_terms``) into work.terms (K, 8, sources), and, when a lamp can be hidden somewhere,
    the lines from a sensor to a lamp (``lamp_lines``) and their occlusion rays
    (``occlusion_rays``) into the buffers that follow, each ray to cast adding its cost (in IR
    rays) to ``cost`` (N,) at its robot's row. Returns the lines and the lines given a group."""
    light, occ, work = LightModel(*light), Occlusion(*occ), LightWork(*work)
    n = k_n
    sx, sy, sth, cx, cy = spose[0, :n], spose[1, :n], spose[2, :n], centre[0, :n], centre[1, :n]
    cosine, d2 = light_cosines(sx, sy, sth, light)
    work.terms[:n] = light_terms(np.arccos(cosine), d2, light)
    if not occ.shadows:
        return 0, 0
    lines, legs = work.lines, work.legs
    m = lamp_lines(work.terms[:n], sx, sy, cx, cy, cull, light.lamp_xy, occ, lines, legs)
    if m == 0:
        return 0, 0
    total = occlusion_rays(lines[:, :m], legs[:, :m], np.hypot(legs[2, :m], legs[3, :m]), cx, cy,
                           cull, light.lamp_xy, occ, work)
    for q in range(work.counts[0], total):   # those that surely cross a post are not cast
        cost[rows[lines[0, work.order[q]]]] += occ.ray_cost
    return m, total


@jit
def light_values(terms, lines, cast, frac, light):
    """Light values (N, 8) from each source's irradiance (N, 8, sources), once the lamps
    hidden behind a solid are put out (in place): those of the lines (3, K) (robot, sensor,
    lamp) ``cast`` whose ray hit (fraction ``frac`` below 1). Then the ambient
    light plus the lamps', the point lights' and the windows' sums (each numpy's pairwise sum),
    through the sensor's response dark - (dark - bright) e / (1 + e)."""
    light = LightModel(*light)
    for q in range(cast.shape[0]):
        if frac[q] < 1.0:
            i = cast[q]
            terms[lines[0, i], lines[1, i], lines[2, i]] = 0.0
    n_lamps, n_points = light.lamp_xy.shape[0], light.point_xyz.shape[0]
    dark, bright = light.dark, light.bright
    n, s_n, m = terms.shape
    out = np.empty((n, s_n))
    for k in range(n):
        for s in range(s_n):
            e = light.ambient
            lo = 0
            for hi in (n_lamps, n_lamps + n_points, m):
                if hi > lo:
                    e = e + pairwise_sum(terms[k, s], lo, hi - lo)
                lo = hi
            out[k, s] = dark - (dark - bright) * e / (1.0 + e)
    return out
