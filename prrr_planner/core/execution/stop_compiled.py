"""numba twins of :mod:`.stop` (the smooth stop of a moving robot) and of the hand-over's batch FK.

:func:`stop_along_kernel` is ``stop._stop_along_numpy`` with the compiled peaks (``compiled=True``): the
time-scaled samples of the running quintic spline (``JointTrajectory.sample`` of its
:class:`~prrr_planner.core.execution.trajectory.QuinticSpline`, the ``still`` and ``outside`` rules
included), the ``D *= 1.5`` loop on their peaks (:func:`.timing_quintic_compiled.peak_maxima`) and the
waypoint poses by FK. :func:`stop_quintic_kernel` is ``stop.stop_duration`` (its peaks by the *numpy*
``timing.segment_peaks``, bisection and NaN rules included, as the reference always uses them) and the FK
of the stop's end. :func:`poses_by_fk` is ``Robot.forward_kinematics_batch``, each row from its own guess.

Every floating-point step is the reference's, in the same order (``u ** 3`` is numpy's ``pow``, not
``u * u * u``; ``u ** 2`` its ``u * u``; ``np.linspace`` is ``i * (D / n)`` with the end set to D), so the
results are bitwise the numpy ones; ``test_stop_compiled`` compares them.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from ..kinematics.compiled import elbows, forward_kinematics
from ..kinematics.geometry import as_geometry
from .motion_check_compiled import _interval
from .timing_quintic_compiled import _d1, _d2, _d3, peak_maxima

# Outcomes of the kernels (the wrapper in :mod:`.stop` turns them into a Stop, None, or the numpy form).
OK, NONE, NOT_ASSEMBLED, NUMPY = 0, 1, 2, 3


@jit
def poses_by_fk(q, guess, geometry):
    """Platform poses of joint rows ``q`` (N, 6) by Newton, row k from ``guess[k]`` (N, 3): (poses, converged).

    forward_kinematics_batch row by row: the last iterate where a row does not converge.
    """
    geo = as_geometry(geometry)
    n = q.shape[0]
    poses = np.empty((n, 3))
    converged = np.empty(n, np.bool_)
    for k in range(n):
        mx, my = elbows(q[k], geo)[:2]
        ok, x, y, phi = forward_kinematics(mx, my, guess[k, 0], guess[k, 1], guess[k, 2], geo)[:4]
        poses[k, 0], poses[k, 1], poses[k, 2] = x, y, phi
        converged[k] = ok
    return poses, converged


# -- stop along the running motion -----------------------------------------------------------------------
@jit
def _sample_into(times, P, V, A, t, q, v, a, row):
    """JointTrajectory.sample of the quintic spline (P, V, A at ``times``) at ``t``, into q, v, a[row].

    The spline on the segment of clip(t) (QuinticSpline, the same Horner sums), then: a joint at rest at
    both ends of the segment of t holds it; after the end the last waypoint, at rest; before the start
    at rest.
    """
    last = times.shape[0] - 1
    segment = _interval(times, t)
    tc = min(max(t, times[0]), times[last])
    i = _interval(times, tc)
    T = times[i + 1] - times[i]
    tau = (tc - times[i]) / T
    outside = t < times[0] or t >= times[last]
    for j in range(6):
        c1, V1 = V[i, j] * T, V[i + 1, j] * T
        A0, A1 = A[i, j] * T * T, A[i + 1, j] * T * T
        d = P[i + 1, j] - P[i, j]
        c2 = 0.5 * A0
        c3 = 10.0 * d - 6.0 * c1 - 4.0 * V1 - 0.5 * (3.0 * A0 - A1)
        c4 = -15.0 * d + 8.0 * c1 + 7.0 * V1 + 0.5 * (3.0 * A0 - 2.0 * A1)
        c5 = 6.0 * d - 3.0 * c1 - 3.0 * V1 + 0.5 * (A1 - A0)
        pos = P[i, j] + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
        vel = (c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))) / T
        acc = (2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))) / (T * T)
        s = segment
        if (P[s, j] == P[s + 1, j] and V[s, j] == 0.0 and V[s + 1, j] == 0.0 and A[s, j] == 0.0
                and A[s + 1, j] == 0.0):
            pos, vel, acc = P[s, j], 0.0, 0.0
        if t >= times[last]:
            pos = P[last, j]
        if outside:
            vel, acc = 0.0, 0.0
        q[row, j], v[row, j], a[row, j] = pos, vel, acc


@jit
def _along(times, P, V, A, t0, D, step):
    """stop._along: the stop's times (linspace 0..D) and q, v, a of the time-scaled running motion."""
    n = max(int(math.ceil(D / step)), 2)
    dt = D / n
    ts = np.empty(n + 1)
    for k in range(n + 1):
        ts[k] = k * dt + 0.0
    ts[n] = D
    q, v, a = np.empty((n + 1, 6)), np.empty((n + 1, 6)), np.empty((n + 1, 6))
    for k in range(n + 1):
        u = ts[k] / D
        tau = t0 + ts[k] - D * (math.pow(u, 3.0) - 0.5 * math.pow(u, 4.0))
        d1 = 1.0 - 3.0 * (u * u) + 2.0 * math.pow(u, 3.0)
        d2 = -(6.0 * u - 6.0 * (u * u)) / D
        _sample_into(times, P, V, A, tau, q, v, a, k)
        for j in range(6):
            qd1, qd2 = v[k, j], a[k, j]
            v[k, j] = qd1 * d1
            a[k, j] = qd2 * (d1 * d1) + qd1 * d2
    for j in range(6):
        v[n, j], a[n, j] = 0.0, 0.0
    return ts, q, v, a


@jit(inline=True)
def _max_step(top, x, first):
    """One step of numpy's max reduction: the first value, then any larger one; a NaN, once met, stays."""
    if first or (top == top and (x > top or x != x)):
        return x
    return top


@jit(inline=True)
def _largest_ratio(peaks, vmax, amax, jmax):
    """np.where(isfinite(tops), peaks / tops, 0).max() for tops = (vmax, amax, jmax) (NaN wins)."""
    out = 0.0
    for r in range(3):
        for j in range(6):
            top = vmax[j] if r == 0 else (amax[j] if r == 1 else jmax[j])
            x = peaks[r, j] / top
            out = _max_step(out, x if math.isfinite(top) else 0.0, r == 0 and j == 0)
    return out


@jit(nogil=True)
def stop_along_kernel(times, P, V, A, t0, q0, v0, a0, pose0, vmax, amax, jmax, step, geometry):
    """stop._stop_along_numpy (compiled peaks) for the running quintic (times, P, V, A) at ``t0``.

    Returns (outcome, D, times, q, v, a, poses): OK, NONE (no D up to 8 s, or a pose does not converge)
    or NUMPY (a first D that is not finite: the numpy form raises as it always did).
    """
    top = 0.0
    for j in range(6):
        top = _max_step(top, abs(v0[j]) / amax[j], j == 0)
    D = 2.0 * top
    if 0.02 > D:                                   # Python's max(D, 0.02): D unless 0.02 is larger
        D = 0.02
    empty = np.zeros((0, 6))
    if not math.isfinite(D):
        return NUMPY, D, np.zeros(0), empty, empty, empty, np.zeros((0, 3))
    while True:
        ts, q, v, a = _along(times, P, V, A, t0, D, step)
        if not _largest_ratio(peak_maxima(ts, q, v, a), vmax, amax, jmax) > 1.0:
            break
        D *= 1.5
        if D > 8.0:
            return NONE, D, ts, q, v, a, np.zeros((0, 3))
    for j in range(6):
        q[0, j], v[0, j], a[0, j] = q0[j], v0[j], a0[j]
    guess = np.empty((len(ts), 3))
    for k in range(len(ts)):
        guess[k, 0], guess[k, 1], guess[k, 2] = pose0[0], pose0[1], pose0[2]
    poses, converged = poses_by_fk(q, guess, geometry)
    if not converged.all():
        return NONE, D, ts, q, v, a, poses
    poses[0, 0], poses[0, 1], poses[0, 2] = pose0[0], pose0[1], pose0[2]
    return OK, D, ts, q, v, a, poses


# -- the quintic stop (no running motion known) -------------------------------------------------------------
@jit(inline=True)
def _fmax(x, y):
    """np.fmax: the larger, a NaN only if both are."""
    if x != x:
        return y
    if y != y:
        return x
    return x if x >= y else y


@jit(inline=True)
def _inside(r):
    """timing._quadratic_roots' ``inside``: r if 0 < r < 1, else NaN."""
    return r if (r > 0.0 and r < 1.0) else np.nan


@jit
def reference_peaks(T, p0, v0, a0, p1, v1, a1):
    """timing.segment_peaks (the numpy form) of one segment and joint: (|v|, |a|, |jerk|) peaks.

    Its rules exactly: the jerk parabola's vertex and the roots in (0, 1) (a linear jerk's root is lost, as
    np.minimum(root, NaN) loses it there), 40 bisections where the acceleration changes sign.
    """
    V0, V1, A0, A1 = v0 * T, v1 * T, a0 * T * T, a1 * T * T
    d = p1 - p0
    b3 = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 0.5 * (3.0 * A0 - A1)
    b4 = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 0.5 * (3.0 * A0 - 2.0 * A1)
    b5 = 6.0 * d - 3.0 * V0 - 3.0 * V1 + 0.5 * (A1 - A0)
    vertex = _inside(-b4 / (5.0 * b5) if b5 != 0.0 else np.nan)
    jerk = _fmax(_fmax(abs(_d3(0.0, b3, b4, b5)), abs(_d3(1.0, b3, b4, b5))), abs(_d3(vertex, b3, b4, b5)))
    qa, qb, qc = 60.0 * b5, 24.0 * b4, 6.0 * b3
    disc = qb * qb - 4.0 * qa * qc
    sq = math.sqrt(disc) if disc >= 0.0 else np.nan
    lin = -qc / qb if qb != 0.0 else np.nan
    r1 = (-qb - sq) / (2.0 * qa) if qa != 0.0 else lin
    r2 = (-qb + sq) / (2.0 * qa) if qa != 0.0 else np.nan
    if r1 != r1 or r2 != r2:                       # np.minimum / np.maximum propagate NaN
        r1 = r2 = np.nan
    elif r1 > r2:
        r1, r2 = r2, r1
    r1, r2 = _inside(r1), _inside(r2)
    acc = _fmax(_fmax(abs(_d2(0.0, A0, b3, b4, b5)), abs(_d2(1.0, A0, b3, b4, b5))),
                _fmax(abs(_d2(r1, A0, b3, b4, b5)), abs(_d2(r2, A0, b3, b4, b5))))
    vel = _fmax(abs(_d1(0.0, V0, A0, b3, b4, b5)), abs(_d1(1.0, V0, A0, b3, b4, b5)))
    k1 = 0.0 if r1 != r1 else r1
    k2 = k1 if r2 != r2 else r2
    for lo, hi in ((0.0, k1), (k1, k2), (k2, 1.0)):
        flo = _d2(lo, A0, b3, b4, b5)
        if not (flo * _d2(hi, A0, b3, b4, b5) < 0.0 and hi > lo):
            continue                               # numpy bisects there too, but keeps vel
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            fm = _d2(mid, A0, b3, b4, b5)
            if fm * flo > 0.0:
                lo, flo = mid, fm
            else:
                hi = mid
        vel = _fmax(vel, abs(_d1(0.5 * (lo + hi), V0, A0, b3, b4, b5)))
    return vel / T, acc / (T * T), jerk / math.pow(T, 3.0)


@jit
def _quintic_end(D, q0, v0, a0):
    """q₁ = q₀ + v₀ D / 2 + a₀ D² / 12 (6,), as stop._ratio."""
    q1 = np.empty(6)
    for j in range(6):
        q1[j] = q0[j] + 0.5 * v0[j] * D + a0[j] * (D * D / 12.0)
    return q1


@jit
def _quintic_ratio(D, q0, v0, a0, vmax, amax, jmax):
    """stop._ratio: the largest peak over its limit of the stop quintic over D (numpy's peaks)."""
    q1 = _quintic_end(D, q0, v0, a0)
    T = D - 0.0
    peaks = np.empty((3, 6))
    for j in range(6):
        peaks[0, j], peaks[1, j], peaks[2, j] = reference_peaks(T, q0[j], v0[j], a0[j], q1[j], 0.0, 0.0)
    return _largest_ratio(peaks, vmax, amax, jmax)


@jit(nogil=True)
def stop_quintic_kernel(q0, v0, a0, pose0, vmax, amax, jmax, bisections, geometry):
    """stop.stop_duration, then the FK of the stop's end from ``pose0``: (outcome, D, q₁ (6,), end pose (3,)).

    outcome OK, NONE (no stop within the limits: D would pass 60 s) or NOT_ASSEMBLED.
    """
    hi = 1e-3                                      # Python's max(1e-3, a, b): a NaN never wins
    x, y = 0.0, 0.0
    for j in range(6):
        x = _max_step(x, 2.0 * abs(v0[j]) / amax[j], j == 0)
        y = _max_step(y, math.sqrt(abs(a0[j]) * 6.0 / amax[j]), j == 0)
    if x > hi:
        hi = x
    if y > hi:
        hi = y
    pose = np.full(3, np.nan)
    while _quintic_ratio(hi, q0, v0, a0, vmax, amax, jmax) > 1.0:
        hi *= 2.0
        if hi > 60.0:
            return NONE, hi, np.full(6, np.nan), pose
    lo = 0.0
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        if _quintic_ratio(mid, q0, v0, a0, vmax, amax, jmax) > 1.0:
            lo = mid
        else:
            hi = mid
    q1 = _quintic_end(hi, q0, v0, a0)
    guess = np.empty((1, 3))
    guess[0, 0], guess[0, 1], guess[0, 2] = pose0[0], pose0[1], pose0[2]
    poses, converged = poses_by_fk(q1.reshape(1, 6), guess, geometry)
    pose[:] = poses[0]
    return (OK if converged[0] else NOT_ASSEMBLED), hi, q1, pose


def warm_up() -> None:
    """Compile (first start) or load from the cache the stop kernels, with inputs of the real types."""
    from ..kinematics.geometry import warm_up_geometry
    geo = warm_up_geometry()
    z6, ones = np.zeros(6), np.ones(6)
    times = np.array([0.0, 1.0])
    P = np.zeros((2, 6))
    stop_along_kernel(times, P, P, P, 0.5, z6, z6, z6, np.zeros(3), ones, ones, ones, 0.01, geo)
    stop_quintic_kernel(z6, z6, z6, np.zeros(3), ones, ones, ones, 2, geo)
    poses_by_fk(P, np.zeros((2, 3)), geo)
