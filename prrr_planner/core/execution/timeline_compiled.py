"""Compiled sampling of a timeline's trajectories and the assembly of a sampled state (numba, ``nogil``).

The planner samples its :class:`~prrr_planner.core.execution.timeline.Timeline` at a handful of times per
path (the plausibility check of a joint state, the state at the take-over); through numpy that is some
seventy small array operations per call, far more than the arithmetic. These kernels are
:meth:`JointTrajectory.sample <prrr_planner.core.execution.trajectory.JointTrajectory.sample>` and the
forward kinematics written one scalar at a time with the reference's operations in its order, so that
they round as it does (the tests compare them bit for bit):

* :func:`positions_at`: positions at many times, every interpolation the controller knows (the motion
  check's own sampling twin);
* :func:`states_at`: positions, velocities and accelerations of the quintic (:class:`QuinticSpline`);
* :func:`swept_distance`: the distance of a joint state to the range the command swept (state_check);
* :func:`assemble`: :func:`~prrr_planner.core.kinematics.forward.forward_kinematics` of one joint state.
"""

from __future__ import annotations

import time

import numpy as np

from .. import jit as _jit
from ..jit import jit
from ..kinematics.compiled import elbows, fmax, fmin, forward_kinematics
from ..kinematics.geometry import as_geometry, warm_up_geometry
from .motion_check_compiled import _interval, _sample

QUINTIC = 5                  # degree of a trajectory with velocities and accelerations (1: lines, 3: Hermite)


@jit(nogil=True)
def positions_at(times, positions, velocities, accelerations, degree, start_ns, at_ns, out):
    """Positions of one trajectory (T ≥ 2 waypoints) at absolute times ``at_ns`` (n,) int64 into ``out`` (n, 6).

    Time on the trajectory is ``(at_ns - start_ns) * 1e-9`` s, as the timeline computes it from Python
    ints; ``degree`` 1, 3 or 5 as in the motion check (``velocities``/``accelerations`` unused below it).
    """
    for r in range(at_ns.shape[0]):
        _sample(times, positions, velocities, accelerations, degree, (at_ns[r] - start_ns) * 1e-9, out[r])


@jit(nogil=True)
def states_at(times, positions, velocities, accelerations, t, pos, vel, acc, seg):
    """JointTrajectory.sample of a quintic trajectory (T ≥ 2) at ``t`` (n,) s: fills pos, vel, acc (n, 6), seg (n,).

    QuinticSpline's coefficients (timing.quintic_coefficients) and Horner sums, then the reference's
    rules: a joint at rest at both ends of its segment stays put, the last waypoint is held after the
    end, velocities and accelerations are 0 outside the trajectory.
    """
    T = times.shape[0]
    for r in range(t.shape[0]):
        tr = t[r]
        s = _interval(times, tr)
        seg[r] = s
        tc = min(max(tr, times[0]), times[T - 1])
        i = _interval(times, tc)
        h = times[i + 1] - times[i]
        tau = (tc - times[i]) / h
        after = tr >= times[T - 1]
        outside = tr < times[0] or after
        for j in range(6):
            p0, p1 = positions[i, j], positions[i + 1, j]
            V0, V1 = velocities[i, j] * h, velocities[i + 1, j] * h
            A0, A1 = accelerations[i, j] * h * h, accelerations[i + 1, j] * h * h
            d = p1 - p0
            c1, c2 = V0, 0.5 * A0
            c3 = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 0.5 * (3.0 * A0 - A1)
            c4 = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 0.5 * (3.0 * A0 - 2.0 * A1)
            c5 = 6.0 * d - 3.0 * V0 - 3.0 * V1 + 0.5 * (A1 - A0)
            p = p0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
            v = (c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))) / h
            a = (2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))) / (h * h)
            if (positions[s, j] == positions[s + 1, j] and velocities[s, j] == 0.0 and velocities[s + 1, j] == 0.0
                    and accelerations[s, j] == 0.0 and accelerations[s + 1, j] == 0.0):
                p, v, a = positions[s, j], 0.0, 0.0
            if after:
                p = positions[T - 1, j]
            if outside:
                v, a = 0.0, 0.0
            pos[r, j], vel[r, j], acc[r, j] = p, v, a


@jit(nogil=True)
def swept_distance(commanded, positions):
    """state_check.deviation's distance of ``positions`` (6,) to the range of ``commanded`` (n, 6), NaN-propagating.

    max over joints of max(low - p, p - high, 0) with low, high the columns' min and max, m or rad.
    """
    worst = -np.inf
    for j in range(commanded.shape[1]):
        low = high = commanded[0, j]
        for r in range(1, commanded.shape[0]):
            low, high = fmin(low, commanded[r, j]), fmax(high, commanded[r, j])
        d = fmax(fmax(low - positions[j], positions[j] - high), 0.0)
        worst = fmax(worst, d) if j else d
    return worst


@jit(nogil=True)
def assemble(q, x, y, phi, geometry):
    """Forward kinematics of joints q = (λ, θ) (6,) by Newton from (x, y, φ): (converged, x, y, φ), the last iterate."""
    geo = as_geometry(geometry)
    mx, my = elbows(q, geo)[:2]
    return forward_kinematics(mx, my, x, y, phi, geo)[:4]


_warm = False


def warm_up() -> float:
    """Compile (first start) or load from the cache these kernels, once per process; seconds (0 without numba)."""
    global _warm
    if _warm or not _jit.available():
        return 0.0
    t0 = time.perf_counter()
    times, q = np.array([0.0, 1.0]), np.zeros((2, 6))
    for degree in (1, 3, QUINTIC):
        positions_at(times, q, q, q, degree, 0, np.zeros(1, dtype=np.int64), np.empty((1, 6)))
    states_at(times, q, q, q, np.zeros(1), np.empty((1, 6)), np.empty((1, 6)), np.empty((1, 6)),
              np.empty(1, dtype=np.int64))
    swept_distance(np.zeros((1, 6)), np.zeros(6))
    assemble(np.zeros(6), 0.0, 0.0, 0.0, warm_up_geometry())
    _warm = True
    return time.perf_counter() - t0
