"""Differential-drive motion of the kinematic mode: the held wheel commands (clipped to the speed
limit, each wheel's distortion drawn once per command), the speed and turn rate they give, and the
move along the exact arc, cut into pieces no longer than half the robot's radius, the contacts of
each piece resolved (``contacts``) for the robots that may touch a solid. The arc is a value:
numpy's formula (its sinc), in numpy's order, so the bits are the numpy version's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import jit
from ..robot import Profile
from .contacts import ContactWork, Contacts, KeptDistances, Robots, onsets, push_free
from .geometry import Solids, distance_legs_into


class Drive(NamedTuple):
    """The drive's constants, from the robot profile."""
    unit: float         # m/s of a speed unit
    wheel_base: float
    piece_m: float      # the longest piece of a move
    speed_max: float    # in speed units
    band: np.ndarray    # (2,) the distortion's band: translation, rotation


def drive_of(profile: Profile) -> Drive:
    return Drive(profile.speed_unit_m_s, profile.wheel_base_m, 0.5 * profile.radius_m,
                 float(profile.speed_max_units),
                 np.array([profile.translation_noise, profile.rotation_noise]))


class MoveWork(NamedTuple):
    """A move's buffers (N,): the speeds, turn rates and pieces of each robot, and of the robots
    moved by a piece (first places) their rows, where they were, their chords' lengths."""
    v: np.ndarray
    w: np.ndarray
    pieces: np.ndarray   # int
    k: np.ndarray        # int
    x0: np.ndarray
    y0: np.ndarray
    chord: np.ndarray


def move_buffers(n: int) -> MoveWork:
    return MoveWork(np.zeros(n), np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64),
                    np.zeros(n), np.zeros(n), np.zeros(n))


@jit
def command(left, right, u, noisy, drive, cmd, factor):
    """Hold wheel commands (N,) clipped to the speed limit, and (when ``noisy``) each wheel's
    distortion 1 + band (2u - 1) from uniforms u (N, 2), in place in cmd and factor (N, 2)."""
    drive = Drive(*drive)
    speed_max, band = drive.speed_max, drive.band
    for k in range(cmd.shape[0]):
        cmd[k, 0] = min(max(float(left[k]), -speed_max), speed_max)
        cmd[k, 1] = min(max(float(right[k]), -speed_max), speed_max)
        if noisy:
            for side in range(2):
                factor[k, side] = 1.0 + band[side] * (2.0 * u[k, side] - 1.0)


@jit
def velocities(cmd, factor, wheel, travel, dt, kinematic, drive, moved):
    """The robots' speeds v and turn rates w (N,) under the held commands, each wheel's ground
    speed its commanded speed times ``wheel`` (N, 2), and, for the kinematic mode, the wheels'
    travel over each robot's dt (N,) (what the encoders count: the commanded turns) and the
    number of pieces no longer than ``piece_m`` the move is cut into (all in place, v, w and
    pieces in ``moved``); returns the most pieces."""
    drive, moved = Drive(*drive), MoveWork(*moved)
    unit, v, w, pieces = drive.unit, moved.v, moved.w, moved.pieces
    most = 1
    for k in range(cmd.shape[0]):
        vl, vr = cmd[k, 0] * unit * wheel[k, 0], cmd[k, 1] * unit * wheel[k, 1]
        v[k] = 0.5 * (vl + vr) * factor[k, 0]
        w[k] = (vr - vl) / drive.wheel_base * factor[k, 1]
        pieces[k] = 1
        if kinematic:
            for side in range(2):
                travel[k, side] = travel[k, side] + cmd[k, side] * unit * dt[k]
            pieces[k] = np.int64(max(1.0, np.ceil(abs(v[k]) * dt[k] / drive.piece_m)))
        most = max(most, pieces[k])
    return most


@jit
def arc_piece(x, y, th, v, w, dt, pieces, i, rows, x0, y0, chord):
    """Move the robots with more than ``i`` pieces along one piece of their exact arc (in
    place): their rows, where they were and the chords' lengths go to the first places of
    rows, x0, y0 and chord; returns how many."""
    m = 0
    for j in range(x.shape[0]):
        if pieces[j] <= i:
            continue
        h = dt[j] / pieces[j]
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
def piece_start(robots, dt, i, contacts, solids, moved, work):
    """Piece i of the move (``arc_piece``), the moved robots' clearance lowered by their
    chords (distance is 1-Lipschitz), and those that may now touch or see a solid, with the
    legs of their distances (into the contact buffers ``work``). Returns the counts of the
    moved and the checked."""
    x, y, clearance = robots.x, robots.y, robots.clearance
    k, chord, check, px, py = moved.k, moved.chord, work.check, work.px, work.py
    nk = arc_piece(x, y, robots.th, moved.v, moved.w, dt, moved.pieces, i, k, moved.x0, moved.y0,
                   chord)
    m = 0
    for a in range(nk):
        j = k[a]
        clearance[j] = clearance[j] - chord[a]
        if clearance[j] < contacts.sense_m:
            check[m], px[m], py[m] = j, x[j], y[j]
            work.fx[m], work.fy[m] = moved.x0[a], moved.y0[a]
            m += 1
    distance_legs_into(px, py, m, solids, work.legs[0], work.legs[1])
    return nk, m


@jit
def move(robots, dt, contact, was, onset, kept, drive, contacts, solids, moved, work):
    """One kinematic move of dt (N,) under the held commands: the speeds (``velocities``), then
    piece by piece along the arc (``piece_start``) the contacts of the robots that may touch a
    solid (``push_free``); ``contact`` (N,) starts cleared; then the ``onsets`` since ``was``
    into ``onset``."""
    robots, kept, drive, contacts = (Robots(*robots), KeptDistances(*kept), Drive(*drive),
                                     Contacts(*contacts))
    solids, moved, work = Solids(*solids), MoveWork(*moved), ContactWork(*work)
    most = velocities(robots.cmd, robots.factor, robots.wheel, robots.travel, dt, True, drive,
                      moved)
    for i in range(most):
        nk, m = piece_start(robots, dt, i, contacts, solids, moved, work)
        if m:
            push_free(m, nk, robots, contact, kept, contacts, solids, moved, work)
    onsets(contact, was, robots.collisions, onset)


@jit
def push_all_free(robots, contact, kept, contacts, solids, moved, work):
    """Every robot pushed out of the solids it penetrates, its contact (``push_free``) flagged in
    ``contact``: a life's start."""
    robots, kept, contacts = Robots(*robots), KeptDistances(*kept), Contacts(*contacts)
    solids, moved, work = Solids(*solids), MoveWork(*moved), ContactWork(*work)
    n = robots.x.shape[0]
    for k in range(n):
        work.check[k], work.px[k], work.py[k] = k, robots.x[k], robots.y[k]
    distance_legs_into(robots.x, robots.y, n, solids, work.legs[0], work.legs[1])
    push_free(n, 0, robots, contact, kept, contacts, solids, moved, work)
