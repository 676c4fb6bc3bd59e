"""numba twin of the waypoints' joints in ``trajectory.build_trajectory``: IK, continuity, start, limits in one call.

The numpy form (``waypoints.waypoint_positions`` with ``compiled=False``) runs the batch IK, makes θ
continuous from the start joints (``waypoints._unwrap_from``), checks the first waypoint against the
start and every joint against its limits, each as a few numpy calls; here they are one loop over the
rows with the same floating-point steps, ``np.unwrap``'s included, so the positions are bitwise the
same (the golden corpus holds both forms).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from ..kinematics.compiled import inverse_kinematics_rows, wrap_angle

OK, UNREACHABLE, OFF_START, OUTSIDE = 0, 1, 2, 3
START_TOLERANCE = 1e-6        # m and rad: the first waypoint against the start joints


@jit(nogil=True, inline=True)
def _unwrap_step(dd, correction):
    """The running sum of np.unwrap's phase corrections (period 2π) after a step ``dd`` [rad], bitwise.

    numpy: ``ddmod = mod(dd + π, 2π) - π`` (``mod`` with the divisor's sign), ``π`` where that is ``-π``
    and ``dd > 0``; the correction ``ddmod - dd``, zero where ``|dd| < π``, summed in order (cumsum).
    """
    if abs(dd) < math.pi:
        step = 0.0
    else:
        period = 2.0 * math.pi
        mod = np.fmod(dd - (-math.pi), period)
        if mod != 0.0:
            if (mod < 0.0) != (period < 0.0):
                mod += period
        else:
            mod = math.copysign(0.0, period)
        ddmod = mod + (-math.pi)
        if ddmod == -math.pi and dd > 0.0:
            ddmod = math.pi
        step = ddmod - dd
    return correction + step     # from 0.0: a step is never -0.0 (|dd| >= π is not 0), so the first is itself


@jit(nogil=True)
def unwrap_into(theta, start, out):
    """``out`` (T, 3) = θ (T, 3) made continuous along the rows from ``start`` (3,), as ``waypoints._unwrap_from``.

    Its first row is the one closest to ``start`` (a whole number of turns away from θ's), the rest follow
    as np.unwrap would continue them, bitwise.
    """
    for j in range(theta.shape[1]):
        prev = start[j] + wrap_angle(theta[0, j] - start[j])
        correction = 0.0
        for k in range(theta.shape[0]):
            correction = _unwrap_step(theta[k, j] - prev, correction)
            prev = theta[k, j]
            out[k, j] = theta[k, j] + correction


@jit(nogil=True)
def waypoint_positions(poses, lams, geometry, start, lower, upper):
    """(positions (N, 6), code, waypoint, off): λ then θ of every waypoint, or the first problem.

    ``poses`` (N, 3) x, y [m], φ [rad]; ``lams`` (N, 3) m; ``start`` (6,) the joints the motion begins
    from (positions[0] becomes exactly these); ``lower``, ``upper`` (6,) the joint limits. ``code``:
    OK, UNREACHABLE (``waypoint`` is the first), OFF_START (the first waypoint is ``off`` from ``start``),
    OUTSIDE (``waypoint`` holds the first joint outside its limits).
    """
    n = poses.shape[0]
    out = np.empty((n, 6))
    theta, ok = inverse_kinematics_rows(poses, lams, geometry)
    for k in range(n):
        if not ok[k]:
            return out, UNREACHABLE, k, 0.0
    for k in range(n):
        for j in range(3):
            out[k, j] = lams[k, j]
    unwrap_into(theta, start[3:], out[:, 3:])
    off = abs(out[0, 0] - start[0])
    for j in range(1, 6):
        d = abs(out[0, j] - start[j])
        if d > off or d != d:                    # np.max: NaN wins
            off = d
    if off > START_TOLERANCE:
        return out, OFF_START, 0, off
    for j in range(6):
        out[0, j] = start[j]
    for k in range(n):
        for j in range(6):
            if out[k, j] < lower[j] or out[k, j] > upper[j]:
                return out, OUTSIDE, k, off
    return out, OK, 0, off
