"""numba twin of the timing of both parts of a motion (``trajectory._timed_motion``): one compiled call a part.

The reconfiguration (waypoints 0..k, the rails capped at the reconfiguration speed) and the path (k..)
are each reduced to the waypoints that move, split at corners (``trajectory.pieces_at_corners``), and
every piece gets its path parameter (``timing.path_parameter``), its per-segment speed limit
(``timing.path_speed_limit``) and its timing (:func:`.timing_compiled.refined_timing`); the pieces and the
parts are joined as ``trajectory.timed_pieces`` and ``trajectory._timed_motion`` join them. Every
floating-point step is the one the numpy form takes, in the same order (sums of squares left to right,
as numpy sums a row of up to eight), so the result is bitwise the same; the tests compare them.

It covers the usual case only: where the numpy form takes another road (a piece of two waypoints, the
rest-to-rest quintic; a part that does not move; a path parameter that does not increase, an
unbounded timing: the errors) :func:`timed_motion` returns None and the caller runs the numpy form.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from . import side_thread
from .motion_check_compiled import _assemble_kernel
from .timing_compiled import refined_timing
from .timing_jerk import JERK_SHARE
from .timing_result import END_POINTS, MAX_ROUNDS, SLOW_DOWN, SWEEP_MARGIN, WIDTH

PARALLEL_FROM = 48           # path waypoints from which the two parts are timed at once


@jit
def _moving(positions, lo, hi):
    """Indices lo..hi (inclusive) of the waypoints that move: the first, then each that differs from the one before."""
    out = np.empty(hi - lo + 1, np.int64)
    out[0] = lo
    n = 1
    for i in range(lo + 1, hi + 1):
        for j in range(positions.shape[1]):
            if positions[i, j] - positions[i - 1, j] != 0.0:
                out[n] = i
                n += 1
                break
    return out[:n]


@jit
def _row_step(a, i, width):
    """The length of the step a[i + 1, :width] - a[i, :width] (its squares summed left to right)."""
    d = a[i + 1, 0] - a[i, 0]
    acc = d * d
    for j in range(1, width):
        d = a[i + 1, j] - a[i, j]
        acc = acc + d * d
    return math.sqrt(acc)


@jit
def _corner_ends(c, corner):
    """Rows where pieces end (first row, the corners, last row), as trajectory.pieces_at_corners."""
    n, d = c.shape
    norm = np.empty(n - 1)
    for i in range(n - 1):
        norm[i] = _row_step(c, i, d)
    ends = np.empty(n, np.int64)
    ends[0] = 0
    m = 1
    for i in range(n - 2):
        dot = (c[i + 1, 0] - c[i, 0]) * (c[i + 2, 0] - c[i + 1, 0])
        for j in range(1, d):
            dot = dot + (c[i + 1, j] - c[i, j]) * (c[i + 2, j] - c[i + 1, j])
        p = norm[i] * norm[i + 1]
        if not p != p and p < 1e-300:
            p = 1e-300
        if dot / p < corner:
            ends[m] = i + 1
            m += 1
    ends[m] = n - 1
    return ends[:m + 1]


@jit
def _piece_inputs(q, c, cartesian_speed):
    """(s, speed) of one piece, as timing.path_parameter and timing.path_speed_limit; ok = what _validated accepts."""
    n = len(q)
    s = np.zeros(n)
    speed = np.empty(n - 1)
    ok = True
    for i in range(n - 1):
        s[i + 1] = s[i] + _row_step(q, i, q.shape[1])
    for i in range(n - 1):
        cart = _row_step(c, i, 3)
        speed[i] = cartesian_speed * (s[i + 1] - s[i]) / cart if cart > 0 else np.inf
        ok = ok and s[i + 1] - s[i] > 0 and speed[i] > 0
    for i in range(n):
        ok = ok and np.isfinite(s[i])
        for j in range(q.shape[1]):
            ok = ok and np.isfinite(q[i, j])
    return s, speed, ok


@jit
def _timed_part(positions, c, sel, vmax, amax, jmax, cartesian_speed, corner):
    """The timed pieces of one part (waypoints ``sel``): times, q, v, a, source (index in positions or -1); ok."""
    q_all, c_all = positions[sel], c[sel]
    ends = _corner_ends(c_all, corner)
    total = 0
    for p in range(len(ends) - 1):
        if ends[p + 1] - ends[p] < 2:            # a piece of two waypoints: the rest-to-rest quintic
            return np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros(0, np.int64), False
        total += ends[p + 1] - ends[p] + 1 + 2 * END_POINTS - (1 if p > 0 else 0)
    times, qo, vo, ao = np.empty(total), np.empty((total, 6)), np.empty((total, 6)), np.empty((total, 6))
    src = np.empty(total, np.int64)
    row, offset = 0, 0.0
    for p in range(len(ends) - 1):
        lo, hi = ends[p], ends[p + 1]
        q = np.ascontiguousarray(q_all[lo:hi + 1])
        s, speed, ok = _piece_inputs(q, c_all[lo:hi + 1], cartesian_speed)
        if not ok:
            return times, qo, vo, ao, src, False
        q2, src2, t, v, a, _, _, rounds, _ = refined_timing(q, s, speed, vmax, amax, jmax, SWEEP_MARGIN, WIDTH,
                                                            SLOW_DOWN, MAX_ROUNDS, JERK_SHARE, END_POINTS)
        if rounds < 0:
            return times, qo, vo, ao, src, False
        for i in range(0 if p == 0 else 1, len(t)):
            times[row] = t[i] + offset
            qo[row], vo[row], ao[row] = q2[i], v[i], a[i]
            src[row] = sel[src2[i] + lo] if src2[i] >= 0 else -1
            row += 1
        offset += t[len(t) - 1]
    return times, qo, vo, ao, src, True


@jit(nogil=True)
def timed_part_kernel(poses, positions, lo, hi, length, lim, cartesian_speed, corner):
    """One part (waypoints ``lo`` .. ``hi``) timed: times, q, v, a, source; status 1 ok, 0 nothing moves, -1 numpy."""
    m = len(poses)
    c = np.empty((m, 6))
    for i in range(m):
        c[i, 0], c[i, 1], c[i, 2] = poses[i, 0], poses[i, 1], length * poses[i, 2]
        c[i, 3], c[i, 4], c[i, 5] = positions[i, 0], positions[i, 1], positions[i, 2]
    sel = _moving(positions, lo, hi)
    if len(sel) < 2:
        return np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros(0, np.int64), 0
    t, q, v, a, src, ok = _timed_part(positions, c, sel, lim[0], lim[1], lim[2], cartesian_speed, corner)
    return t, q, v, a, src, 1 if ok else -1


@jit
def inserted_poses(q, out, missing, first_pose, geometry):
    """Poses of the inserted waypoints ``missing`` (sorted) into ``out``, as trajectory.waypoint_poses (compiled).

    Each run of consecutive inserted waypoints by forward kinematics from the known pose before it (the
    path's first pose for a run at the start); rows of a run after one that does not converge stay NaN.
    """
    i, n = 0, len(missing)
    while i < n:
        j = i
        while j + 1 < n and missing[j + 1] == missing[j] + 1:
            j += 1
        a, b = missing[i], missing[j]
        x0 = out[a - 1] if a > 0 else first_pose
        _assemble_kernel(q[a:b + 1], x0[0], x0[1], x0[2], geometry, out[a:b + 1])
        i = j + 1


def timed_motion(poses, positions, k: int, length: float, reconf_limits, limits, cartesian_speed: float,
                 corner: float):
    """(times, positions, velocities, accelerations, source, reconfiguration waypoints), or None: take numpy.

    ``reconf_limits`` and ``limits`` are (max velocity, max acceleration, max jerk) (6,) arrays of the two
    parts; ``corner`` the cosine of ``trajectory.CORNER_COS``. The parts are independent (each from rest
    to rest), so a long motion times them at once (:func:`~prrr_planner.core.execution.side_thread.both`).
    """
    as_f = lambda x: np.ascontiguousarray(x, dtype=np.float64)  # noqa: E731
    poses, positions = as_f(poses), as_f(positions)
    k, length, speed, corner = int(k), float(length), float(cartesian_speed), float(corner)
    reconf_limits, limits = tuple(as_f(x) for x in reconf_limits), tuple(as_f(x) for x in limits)

    def part(lo, hi, lim):
        return lambda: timed_part_kernel(poses, positions, lo, hi, length, lim, speed, corner)

    m = len(poses)
    reconf, path = part(0, k, reconf_limits), part(k, m - 1, limits)
    if m - k >= PARALLEL_FROM and k > 0:
        second, first = side_thread.both(path, reconf)
    else:
        first, second = reconf(), path()
    if first[5] < 0 or second[5] < 0:
        return None
    parts = [p[:5] for p in (first, second) if p[5] == 1]
    if not parts:
        return None
    if len(parts) == 1:
        t, q, v, a, src = parts[0]
        return t, q, v, a, src, len(t) if src[-1] == k else 1
    (t0, q0, v0, a0, s0), (t1, q1, v1, a1, s1) = parts
    n0 = len(t0)
    times = np.empty(n0 + len(t1) - 1)
    times[:n0] = t0 + 0.0
    times[n0:] = t1[1:] + t0[n0 - 1]
    return (times, np.concatenate((q0, q1[1:])), np.concatenate((v0, v1[1:])), np.concatenate((a0, a1[1:])),
            np.concatenate((s0, s1[1:])), n0)
