"""A smooth stop: from a moving robot's state to rest, within the joints' limits.

A robot that is moving when a new path takes over first comes to rest, then reconfigures and runs the
path (each timed from rest, see :mod:`~prrr_planner.core.execution.timing`). The stop is one quintic in
joint space from the state (q₀, v₀, a₀) to rest at q₁ = q₀ + v₀ D / 2 + a₀ D² / 12 (about where a steady
deceleration over D would end), the shortest D that keeps every joint within its velocity, acceleration
and jerk limits. It continues the running motion's position, velocity and acceleration, so the
controller's quintic (or any interpolation) starts without a step; over a few millimetres it leaves the
running path along its tangent, and the motion check verifies it like the rest of the motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.limits import JointLimits
from ..kinematics.robot import Robot
from .timing import segment_peaks

_BISECTIONS = 24


@dataclass(frozen=True)
class Stop:
    """Result of :func:`smooth_stop`.

    Attributes
    ----------
    times : (2,) 0 and the stop's duration D, s.
    positions, velocities, accelerations : (2, 6) at both ends (zeros at the end), m and rad.
    poses : (2, 3) platform poses at both ends (x, y [m], φ [rad]).
    success : a stop within the limits exists and its end assembles.
    message : why not, or a summary.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    poses: np.ndarray
    success: bool
    message: str


def _ratio(D: float, q0, v0, a0, vmax, amax, jmax) -> float:
    q1 = q0 + 0.5 * v0 * D + a0 * (D * D / 12.0)
    zero = np.zeros_like(q0)
    peaks = segment_peaks(np.array([0.0, D]), np.vstack([q0, q1]), np.vstack([v0, zero]), np.vstack([a0, zero]))
    return float(max((peaks[0, 0] / vmax).max(), (peaks[1, 0] / amax).max(), (peaks[2, 0] / jmax).max()))


def stop_duration(q0, v0, a0, limits: JointLimits) -> float:
    """The shortest D (s) whose stop quintic stays within ``limits`` (to 2⁻²⁴ of D)."""
    vmax, amax, jmax = limits.max_velocity, limits.max_acceleration, limits.max_jerk
    hi = max(1e-3, float(np.max(2.0 * np.abs(v0) / amax)), float(np.max(np.sqrt(np.abs(a0) * 6.0 / amax))))
    while _ratio(hi, q0, v0, a0, vmax, amax, jmax) > 1.0:
        hi *= 2.0
        if hi > 60.0:
            raise ValueError("no stop within the joint limits (is the robot faster than its own velocity limit?)")
    lo = 0.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _ratio(mid, q0, v0, a0, vmax, amax, jmax) > 1.0:
            lo = mid
        else:
            hi = mid
    return hi


def smooth_stop(robot: Robot, start, limits: JointLimits) -> Stop:
    """Bring ``start`` (a moving :class:`~prrr_planner.core.motion.RobotState`) to rest within ``limits``."""
    q0 = np.asarray(start.joints, dtype=np.float64)
    v0 = np.asarray(start.velocities, dtype=np.float64)
    a0 = np.asarray(getattr(start, "accelerations", np.zeros(6)), dtype=np.float64)
    zero = np.zeros(6)
    nan = np.full((2, 6), np.nan)
    try:
        D = stop_duration(q0, v0, a0, limits)
    except ValueError as exc:
        return Stop(np.zeros(2), nan, nan, nan, np.full((2, 3), np.nan), False, str(exc))
    q1 = q0 + 0.5 * v0 * D + a0 * (D * D / 12.0)
    fk = robot.forward_kinematics(q1[3:], q1[:3], start.pose)
    if not fk.converged:
        return Stop(np.zeros(2), nan, nan, nan, np.full((2, 3), np.nan), False,
                    "the robot cannot come to rest smoothly: the stop's end does not assemble")
    return Stop(np.array([0.0, D]), np.vstack([q0, q1]), np.vstack([v0, zero]), np.vstack([a0, zero]),
                np.vstack([np.asarray(start.pose, dtype=np.float64), fk.pose]), True,
                f"stop in {D * 1e3:.0f} ms over {np.abs(q1 - q0).max() * 1e3:.2f} mm/mrad")
