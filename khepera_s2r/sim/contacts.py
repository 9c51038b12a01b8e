"""Contacts of the kinematic mode, in 2-D: a robot (a disc of the profile's radius) that
penetrates a solid is pushed out along the surface normals, so that it slides along walls; a push
may reach another solid, so it is repeated a few times, and a robot still stuck is put back where
it was before the move piece. Contact within ``eps_m`` of a solid is a touch; a touch that was not
one at the step before is a collision.

How far a robot that strikes a solid slides along it is what a simulator cannot know (it is the
tyres' sideways grip against the shell's friction): the push-out leaves the whole slide, and a
robot's ``slide`` below 1 keeps only that fraction of it (``evolve --vary robot`` draws it).

The push-outs are values: numpy's formulas, in numpy's order (its pairwise sums included), so the
bits are those of the numpy version they replaced.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import jit
from .geometry import distance_legs_into, distances_from_legs
from .pairwise import pairwise_sum


class Contacts(NamedTuple):
    """The contact model's constants."""
    radius_m: float    # the robot's
    eps_m: float       # a touch
    pushes: int        # push-outs per move piece at most
    sense_m: float     # a clearance below which a robot's sensors may see a solid


class Robots(NamedTuple):
    """The batch's state a kinematic life moves (N robots), the arrays of ``World.reset``."""
    x: np.ndarray
    y: np.ndarray
    th: np.ndarray
    cmd: np.ndarray          # (N, 2) the held wheel commands
    factor: np.ndarray       # (N, 2) their distortion
    travel: np.ndarray       # (N, 2) each wheel's travel
    wheel: np.ndarray        # (N, 2) ground speed per commanded speed (``envelope``; else 1)
    slide: np.ndarray        # (N,) the fraction kept of the slide along a solid struck (else 1)
    clearance: np.ndarray    # a lower bound of the distance to the nearest solid
    collisions: np.ndarray


class KeptDistances(NamedTuple):
    """The robots' centre distances and outward normals to the solids, kept for the next read
    (valid for a robot standing where they were computed)."""
    at: np.ndarray     # (N, 2) where they were computed (NaN: never)
    dist: np.ndarray   # (3, N, M) distances, normals' x and y


class ContactWork(NamedTuple):
    """A move piece's contact buffers: the robots checked against the solids (their rows, where
    they stand and stood before the piece, the legs and distances to the solids, whether they
    struck one) and those pushed (places in ``check``)."""
    check: np.ndarray   # (N,) int
    px: np.ndarray      # (N,)
    py: np.ndarray
    fx: np.ndarray      # (N,)
    fy: np.ndarray
    legs: np.ndarray    # (2, N, M)
    dist: np.ndarray    # (3, N, M)
    rows: np.ndarray    # (N,) int
    struck: np.ndarray  # (N,) bool


def contact_buffers(n: int, m: int) -> ContactWork:
    return ContactWork(np.zeros(n, np.int64), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
                       np.zeros((2, n, m)), np.zeros((3, n, m)), np.zeros(n, np.int64),
                       np.zeros(n, np.bool_))


@jit
def push_free(m, nk, robots, contact, kept, contacts, solids, moved, work):
    """Contacts of the m robots checked (work: check, at (px, py), with the legs of their
    distances): flags in ``contact`` (OR) those within ``eps_m`` of a solid, pushes those that
    penetrate one out along the normals (``push_out``), up to ``pushes`` times with their
    distances anew (a push may reach another solid), then settles them (``settle``: those still
    stuck go back to where they were before the piece, for the nk ``moved``). A moved robot
    whose ``slide`` is below 1 keeps that fraction of its slide from where it struck
    (``strike_points``, ``cut_slide``)."""
    check, px, py, legs, dist, rows = work.check, work.px, work.py, work.legs, work.dist, work.rows
    radius_m, iterations = contacts.radius_m, contacts.pushes
    distances_from_legs(px, py, m, np.hypot(legs[0, :m], legs[1, :m]), solids, dist[0], dist[1],
                        dist[2])
    nr = 0
    for a in range(m):
        if dist[0, a, :].min() - radius_m < contacts.eps_m:
            contact[check[a]] = True
        work.struck[a] = (dist[0, a, :] < radius_m).any()
        if work.struck[a]:
            rows[nr] = a
            nr += 1
    if nk:
        strike_points(m, robots.slide, radius_m, work)
    nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m)
    for i in range(iterations):
        if nr == 0:
            break
        distances_anew(rows, nr, px, py, solids, legs, dist)
        nr = still_inside(rows, nr, dist[0], radius_m)
        nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m) if i < iterations - 1 else 0
    if nk:
        cut_slide(m, robots.slide, radius_m, solids, work)
    settle(m, nk, robots, kept, contacts, moved, work)


@jit
def distances_anew(rows, nr, px, py, solids, legs, dist):
    """The distances and normals (into ``dist``) of the checked robots rows[:nr] where they
    stand now."""
    qx, qy = px[rows[:nr]], py[rows[:nr]]
    distance_legs_into(qx, qy, nr, solids, legs[0], legs[1])
    new = np.empty((3, nr, dist.shape[2]))
    distances_from_legs(qx, qy, nr, np.hypot(legs[0, :nr], legs[1, :nr]), solids, new[0],
                        new[1], new[2])
    for a in range(nr):
        dist[:, rows[a]] = new[:, a]


@jit
def strike_points(m, slide, radius_m, work):
    """Where on its piece each checked robot that struck a solid and keeps less than all of
    its slide first touched the nearest one, into ``fx, fy`` (where it stood before the piece):
    the chord's fraction at which the distance, linear along it, reaches the radius (exact on a
    wall; on a post's curve a hair inside, which ``cut_slide`` pushes out)."""
    check, px, py, fx, fy, dist = work.check, work.px, work.py, work.fx, work.fy, work.dist
    for a in range(m):
        if not work.struck[a] or slide[check[a]] == 1.0:
            continue
        q = np.argmin(dist[0, a, :])
        dx, dy = px[a] - fx[a], py[a] - fy[a]
        into = -(dx * dist[1, a, q] + dy * dist[2, a, q])   # the chord's depth into the solid
        pen = radius_m - dist[0, a, q]
        t = 1.0 - pen / into if into > pen else 0.0         # 0: it touched before the piece
        fx[a], fy[a] = fx[a] + t * dx, fy[a] + t * dy


@jit
def cut_slide(m, slide, radius_m, solids, work):
    """The checked robots that struck a solid in this piece keep the fraction ``slide`` (N,) of
    their slide along it from where they struck (``strike_points``): 0 stops a robot there, as
    tyres that grip sideways do, 1 is the push-out's whole slide. A cut that leaves one a hair
    inside a post is pushed out once more; their distances anew."""
    check, px, py, fx, fy, dist, rows = (work.check, work.px, work.py, work.fx, work.fy,
                                         work.dist, work.rows)
    nr = 0
    for a in range(m):
        s = slide[check[a]]
        if not work.struck[a] or s == 1.0:
            continue
        px[a] = fx[a] + s * (px[a] - fx[a])
        py[a] = fy[a] + s * (py[a] - fy[a])
        rows[nr] = a
        nr += 1
    if nr:
        distances_anew(rows, nr, px, py, solids, work.legs, dist)
        nr = still_inside(rows, nr, dist[0], radius_m)
        nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m)
        if nr:
            distances_anew(rows, nr, px, py, solids, work.legs, dist)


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
        nx_, ny_ = x[j] + pairwise_sum(px, 0, m), y[j] + pairwise_sum(py, 0, m)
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
def settle(m, nk, robots, kept, contacts, moved, work):
    """Write the m checked robots back: their positions, their distances and normals ``kept``
    for the next read, their clearance (a lower bound, 0 when stuck). A robot stuck inside a
    solid is then put back where it was before the piece (``moved``: x0, y0 of the nk moved)."""
    x, y, clearance = robots.x, robots.y, robots.clearance
    check, px, py, dist = work.check, work.px, work.py, work.dist
    stuck = np.zeros(x.shape[0], np.bool_)
    for a in range(m):
        j = check[a]
        x[j], y[j] = px[a], py[a]
        kept.at[j, 0], kept.at[j, 1] = px[a], py[a]
        kept.dist[:, j] = dist[:, a]
        c = dist[0, a, :].min() - contacts.radius_m
        stuck[j] = c < -contacts.eps_m
        clearance[j] = 0.0 if stuck[j] else (c if c >= 0.0 else 0.0)
    k, x0, y0 = moved.k, moved.x0, moved.y0
    for a in range(nk):
        if stuck[k[a]]:
            x[k[a]], y[k[a]] = x0[a], y0[a]


@jit
def onsets(contact, was, collisions, onset):
    """Contact that began this step into ``onset`` (N,), counted into ``collisions``."""
    for k in range(onset.size):
        onset[k] = contact[k] and not was[k]
        collisions[k] += onset[k]
