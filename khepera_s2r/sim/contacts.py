"""Contacts of the kinematic mode, in 2-D: a robot (a disc of the profile's radius) that
penetrates a solid is pushed out along the surface normals, so that it slides along walls; a push
may reach another solid, so it is repeated a few times, and a robot still stuck is put back where
it was before the move piece. Contact within ``eps_m`` of a solid is a touch; a touch that was not
one at the step before is a collision.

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
    clearance: np.ndarray    # a lower bound of the distance to the nearest solid
    collisions: np.ndarray


class KeptDistances(NamedTuple):
    """The robots' centre distances and outward normals to the solids, kept for the next read
    (valid for a robot standing where they were computed)."""
    at: np.ndarray     # (N, 2) where they were computed (NaN: never)
    dist: np.ndarray   # (3, N, M) distances, normals' x and y


class ContactWork(NamedTuple):
    """A move piece's contact buffers: the robots checked against the solids (their rows, where
    they stand, the legs and distances to the solids) and those pushed (places in ``check``)."""
    check: np.ndarray   # (N,) int
    px: np.ndarray      # (N,)
    py: np.ndarray
    legs: np.ndarray    # (2, N, M)
    dist: np.ndarray    # (3, N, M)
    rows: np.ndarray    # (N,) int


def contact_buffers(n: int, m: int) -> ContactWork:
    return ContactWork(np.zeros(n, np.int64), np.zeros(n), np.zeros(n), np.zeros((2, n, m)),
                       np.zeros((3, n, m)), np.zeros(n, np.int64))


@jit
def push_free(m, nk, robots, contact, kept, contacts, solids, moved, work):
    """Contacts of the m robots checked (work: check, at (px, py), with the legs of their
    distances): flags in ``contact`` (OR) those within ``eps_m`` of a solid, pushes those that
    penetrate one out along the normals (``push_out``), up to ``pushes`` times with their
    distances anew (a push may reach another solid), then settles them (``settle``: those still
    stuck go back to where they were before the piece, for the nk ``moved``)."""
    check, px, py, legs, dist, rows = work.check, work.px, work.py, work.legs, work.dist, work.rows
    radius_m, iterations = contacts.radius_m, contacts.pushes
    distances_from_legs(px, py, m, np.hypot(legs[0, :m], legs[1, :m]), solids, dist[0], dist[1],
                        dist[2])
    nr = 0
    for a in range(m):
        if dist[0, a, :].min() - radius_m < contacts.eps_m:
            contact[check[a]] = True
        if (dist[0, a, :] < radius_m).any():
            rows[nr] = a
            nr += 1
    nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m)
    for i in range(iterations):
        if nr == 0:
            break
        qx, qy = px[rows[:nr]], py[rows[:nr]]
        distance_legs_into(qx, qy, nr, solids, legs[0], legs[1])
        new = np.empty((3, nr, dist.shape[2]))
        distances_from_legs(qx, qy, nr, np.hypot(legs[0, :nr], legs[1, :nr]), solids, new[0],
                            new[1], new[2])
        for a in range(nr):
            dist[:, rows[a]] = new[:, a]
        nr = still_inside(rows, nr, dist[0], radius_m)
        nr = push_out(rows, nr, dist[0], dist[1], dist[2], px, py, radius_m) if i < iterations - 1 else 0
    settle(m, nk, robots, kept, contacts, moved, work)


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
