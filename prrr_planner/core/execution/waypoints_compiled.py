"""numba twin of the waypoints' joints in ``trajectory.build_trajectory``: IK, continuity, start, limits in one call.

The numpy form (``trajectory._waypoint_positions`` with ``compiled=False``) runs the batch IK, makes θ
continuous from the start joints (``trajectory._unwrap_from``), checks the first waypoint against the
start and every joint against its limits, each as a few numpy calls; here they are one loop over the
rows with the same floating-point steps, so the positions are bitwise the same (the golden corpus
holds both forms). Where θ steps by π or more (``np.unwrap`` would correct it), the kernel stops and
the caller takes the numpy form.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from ..kinematics.compiled import inverse_kinematics_rows, wrap_angle

OK, UNREACHABLE, UNWRAP, OFF_START, OUTSIDE = 0, 1, 2, 3, 4
START_TOLERANCE = 1e-6        # m and rad: the first waypoint against the start joints


@jit(nogil=True)
def waypoint_positions(poses, lams, geo, start, lower, upper):
    """(positions (N, 6), code, waypoint, off): λ then θ of every waypoint, or the first problem.

    ``poses`` (N, 3) x, y [m], φ [rad]; ``lams`` (N, 3) m; ``start`` (6,) the joints the motion begins
    from (positions[0] becomes exactly these); ``lower``, ``upper`` (6,) the joint limits. ``code``:
    OK, UNREACHABLE (``waypoint`` is the first), UNWRAP (take numpy's unwrap), OFF_START (the first
    waypoint is ``off`` from ``start``), OUTSIDE (``waypoint`` holds the first joint outside its limits).
    """
    n = poses.shape[0]
    out = np.empty((n, 6))
    theta, ok = inverse_kinematics_rows(poses, lams, geo)
    for k in range(n):
        if not ok[k]:
            return out, UNREACHABLE, k, 0.0
    for j in range(3):                            # every step of [start made near θ_0, θ_0, θ_1, ...] below π
        first = start[3 + j] + wrap_angle(theta[0, j] - start[3 + j])
        if not abs(theta[0, j] - first) < math.pi:
            return out, UNWRAP, 0, 0.0
        for k in range(1, n):
            if not abs(theta[k, j] - theta[k - 1, j]) < math.pi:
                return out, UNWRAP, 0, 0.0
    for k in range(n):
        for j in range(3):
            out[k, j] = lams[k, j]
            out[k, 3 + j] = theta[k, j] + 0.0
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
