"""Compiled kernels of the motion check (numba): sampling the joint interpolation and one sample's checks.

See :mod:`~prrr_planner.core.execution.motion_check`, which calls them and builds the result, and
:mod:`.motion_check_walk`, the order in which the samples are checked. The robot's
maths (forward kinematics, chain state, det A, dexterity) are the shared twins of
:mod:`~prrr_planner.core.kinematics.compiled`; this module adds the spline sampling and the order of checks.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..jit import jit
from ..kinematics.compiled import (
    chain_state,
    det_a,
    dexterity_and_det,
    elbows,
    forward_kinematics,
    platform_joint,
    wrap_angle,
)
from ..kinematics.geometry import as_geometry

# Refusal codes of _check_kernel, in the reference's order of checks within a chunk (_NONE: no refusal);
# _BOUND: the dexterity bound between samples is below the minimum at the smallest step (after all checks).
_FK, _BRANCH, _UNREACHABLE, _MODE, _TYPE_TWO, _DEXTERITY, _LIMITS = range(1, 8)
_NONE, _BOUND = 8, 9


class CheckRules(NamedTuple):
    """What :func:`_check_kernel` requires of every sample, and how it walks them.

    Attributes
    ----------
    substeps : samples per segment.          per_chunk : segments per chunk (the reference's chunks).
    chunk_samples : samples per chunk of a bisection round (the reference's chunks there).
    min_dexterity : the lowest dexterity allowed.
    branch_tolerance : m in (x, y, L·φ).     mode_tolerance : rad.
    lower, upper : joint limits, 6 floats each (λ [m], then θ [rad]).
    """

    substeps: int
    per_chunk: int
    chunk_samples: int
    min_dexterity: float
    branch_tolerance: float
    mode_tolerance: float
    lower: tuple
    upper: tuple


class Refusal(NamedTuple):
    """What :func:`_check_kernel` returns: code 0 (safe) or the first refusal, where, and the figures.

    Attributes
    ----------
    code : 0 or _FK ... _LIMITS, _BOUND.     t : time of the refused sample (or interval's start), s.
    seg : its segment.               s : its fraction of the segment.
    value : the dexterity, bound or joint value refused (NaN otherwise).     joint : the joint index (-1 otherwise).
    lowest : the lowest dexterity of a safe motion (NaN otherwise).   samples : samples checked.
    """

    code: int
    t: float
    seg: int
    s: float
    value: float
    joint: int
    lowest: float
    samples: int


# -- waypoints ---------------------------------------------------------------------------------------------
@jit(nogil=True)
def _assemble_kernel(q, x, y, phi, geometry, out):
    """Waypoint poses by forward kinematics, each from the previous one: fills ``out`` (T, 3), returns the count."""
    geo = as_geometry(geometry)
    for k in range(q.shape[0]):
        mx, my = elbows(q[k], geo)[:2]
        converged, x, y, phi = forward_kinematics(mx, my, x, y, phi, geo)[:4]
        if not converged:
            return k
        out[k, 0], out[k, 1], out[k, 2] = x, y, phi
    return q.shape[0]


# -- sampling the joint interpolation --------------------------------------------------------------------
@jit(inline=True)
def _interval(times, t):
    """np.clip(np.searchsorted(times, t, 'right') - 1, 0, len(times) - 2)."""
    lo, hi = 0, times.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if t < times[mid]:
            hi = mid
        else:
            lo = mid + 1
    return min(max(lo - 1, 0), times.shape[0] - 2)


@jit(inline=True)
def _quintic_value(times, positions, velocities, accelerations, i, j, tc):
    """:class:`~prrr_planner.core.execution.trajectory.QuinticSpline` at tc on segment i, joint j (same order)."""
    T = times[i + 1] - times[i]
    p0, p1 = positions[i, j], positions[i + 1, j]
    V0, V1 = velocities[i, j] * T, velocities[i + 1, j] * T
    A0, A1 = accelerations[i, j] * T * T, accelerations[i + 1, j] * T * T
    d = p1 - p0
    b3 = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 0.5 * (3.0 * A0 - A1)
    b4 = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 0.5 * (3.0 * A0 - 2.0 * A1)
    b5 = 6.0 * d - 3.0 * V0 - 3.0 * V1 + 0.5 * (A1 - A0)
    tau = (tc - times[i]) / T
    return p0 + tau * (V0 + tau * (0.5 * A0 + tau * (b3 + tau * (b4 + tau * b5))))


@jit(inline=True)
def _sample(times, positions, velocities, accelerations, degree, t, q):
    """:meth:`JointTrajectory.sample` positions at one time t into q (6,), as the reference evaluates them.

    ``degree`` 1: straight lines (scipy's make_interp_spline(k=1)), 3: cubic Hermite (scipy's
    CubicHermiteSpline), 5: the quintic through positions, velocities and accelerations.
    """
    T = times.shape[0]
    seg = _interval(times, t)
    if t >= times[T - 1]:
        for j in range(6):
            q[j] = positions[T - 1, j]
        return
    tc = min(max(t, times[0]), times[T - 1])
    i = _interval(times, tc)
    h = times[i + 1] - times[i]
    for j in range(6):
        y0, y1 = positions[i, j], positions[i + 1, j]
        if degree == 5:
            value = _quintic_value(times, positions, velocities, accelerations, i, j, tc)
        elif degree == 3:
            # scipy's CubicHermiteSpline coefficients, then PPoly's power sum in (tc - x_i).
            d0, d1 = velocities[i, j], velocities[i + 1, j]
            slope = (y1 - y0) / h
            tt = (d0 + d1 - 2.0 * slope) / h
            c0 = tt / h
            c1 = (slope - d0) / h - tt
            z = tc - times[i]
            value = 0.0 + y0
            value = value + d0 * z
            z2 = z * z
            value = value + c1 * z2
            value = value + c0 * (z2 * z)
        else:
            # make_interp_spline(k=1): de Boor's degree-one basis on knots (t0, t0, t1, ..., t_T-1, t_T-1).
            w = 1.0 / (times[i + 1] - times[i])
            value = 0.0 + y0 * (w * (times[i + 1] - tc))
            value = value + y1 * (w * (tc - times[i]))
        still = positions[seg, j] == positions[seg + 1, j]
        if degree >= 3:
            still = still and velocities[seg, j] == 0.0 and velocities[seg + 1, j] == 0.0
        if degree == 5:
            still = still and accelerations[seg, j] == 0.0 and accelerations[seg + 1, j] == 0.0
        q[j] = positions[seg, j] if still else value


@jit(inline=True)
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    if v == 0.0:
        return 0.0
    return np.nan


# -- one sample ---------------------------------------------------------------------------------------------
@jit(inline=True)
def _leaves_branch(wp, sg, nx, s, pose, length, tolerance):
    """Whether ``pose`` is farther from the interpolated waypoint pose than the step plus ``tolerance``."""
    step = 0.0
    off = 0.0
    for k in range(3):
        w = length if k == 2 else 1.0
        dw = (wp[nx, k] - wp[sg, k]) * w
        do = (pose[k] - (wp[sg, k] + s * (wp[nx, k] - wp[sg, k]))) * w
        step = dw * dw if k == 0 else step + dw * dw
        off = do * do if k == 0 else off + do * do
    return np.sqrt(off) > np.sqrt(step) + tolerance


@jit(inline=True)
def _mode_deviation(mgx, mgy, cth, sth, theta, tolerance):
    """|wrap(atan2(M - G) - θ)|, the IK's angle against the sampled one, rad; 0.0 where a bound decides.

    Exactly as the reference only where a cheap bound cannot decide it: where the cross product of
    (cos θ, sin θ) and M - G is below half the tolerance times their dot product, the angle is too
    (atan x ≤ x; rounding is ~1e-16 rad), and both say "same mode".
    """
    if abs(cth * mgy - sth * mgx) <= 0.5 * tolerance * (cth * mgx + sth * mgy):
        return 0.0
    return abs(wrap_angle(math.atan2(mgy, mgx) - theta))


@jit(inline=True)
def _chain_at(ch, q, i, x, y, c, s, cth, sth, geo, tolerance):
    """Chain i at pose (x, y, φ): (e_x, e_y, (Rp) × e, b, feasible, mode deviation)."""
    px, py, rpx, rpy = platform_joint(ch, x, y, c, s)
    dx, dy, _, ex, ey, b, ok = chain_state(px, py, q[i], ch, geo.min_d2, geo.negative_mode)
    return ex, ey, rpx * ey - rpy * ex, b, ok, _mode_deviation(dx - ex, dy - ey, cth[i], sth[i], q[3 + i], tolerance)


@jit(inline=True)
def _limits(q, rules):
    """(value, joint) of the first joint outside its limits, or (NaN, -1)."""
    for j in range(6):
        if q[j] < rules.lower[j] or q[j] > rules.upper[j]:
            return q[j], j
    return np.nan, -1


@jit(inline=True)
def _check_sample(q, wp, sg, nx, s, geo, rules, ref, ref_known, take_ref):
    """The checks of one sample q (6,) in the reference's order: (code, value, joint, dexterity, det sign).

    ``ref`` is the det A sign to keep (if ``ref_known``); ``take_ref``: this sample sets it (the first).
    """
    mx, my, cth, sth = elbows(q, geo)
    gx = wp[sg, 0] + s * (wp[nx, 0] - wp[sg, 0])
    gy = wp[sg, 1] + s * (wp[nx, 1] - wp[sg, 1])
    gp = wp[sg, 2] + s * (wp[nx, 2] - wp[sg, 2])
    converged, x, y, phi, c, sn = forward_kinematics(mx, my, gx, gy, gp, geo)
    if not converged:
        return _FK, np.nan, -1, np.nan, np.nan
    if _leaves_branch(wp, sg, nx, s, (x, y, phi), geo.length, rules.branch_tolerance):
        return _BRANCH, np.nan, -1, np.nan, np.nan
    # The chain state at the converged pose: c, sn are still its cos and sin (the last pass did not step).
    ch, tol = geo.chains, rules.mode_tolerance
    e0 = _chain_at(ch[0], q, 0, x, y, c, sn, cth, sth, geo, tol)
    e1 = _chain_at(ch[1], q, 1, x, y, c, sn, cth, sth, geo, tol)
    e2 = _chain_at(ch[2], q, 2, x, y, c, sn, cth, sth, geo, tol)
    if not (e0[4] and e1[4] and e2[4]):
        return _UNREACHABLE, np.nan, -1, np.nan, np.nan
    dev = (e0[5], e1[5], e2[5])
    if dev[0] == dev[0] and dev[1] == dev[1] and dev[2] == dev[2] and max(dev[0], dev[1], dev[2]) > tol:
        return _MODE, np.nan, -1, np.nan, np.nan
    a0, a1, a2 = (e0[0], e1[0], e2[0]), (e0[1], e1[1], e2[1]), (e0[2], e1[2], e2[2])
    sign = _sign(det_a(a0, a1, a2))
    if (ref_known or take_ref) and sign != (sign if take_ref else ref):
        return _TYPE_TWO, np.nan, -1, np.nan, sign
    f = dexterity_and_det(a0, a1, a2, (e0[3], e1[3], e2[3]), geo.inv_length, True)[0]
    if f < rules.min_dexterity or f <= 0.0:
        return _DEXTERITY, f, -1, f, sign
    value, joint = _limits(q, rules)
    return (0 if joint < 0 else _LIMITS), value, joint, f, sign
