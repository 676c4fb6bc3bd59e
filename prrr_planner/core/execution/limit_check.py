"""The joints' velocity, acceleration and jerk limits on the continuous motion, as the controller runs it.

A trajectory with positions, velocities and accelerations is run as quintics (joint_trajectory_controller's
rule): :func:`~prrr_planner.core.execution.timing.segment_peaks` gives the exact peaks of every segment over
continuous time, so the check bounds the motion, it does not sample it.
"""

from __future__ import annotations

import numpy as np

from .. import jit
from ..kinematics.limits import JointLimits
from .timing import segment_peaks

# Peaks may exceed a limit by this relative amount: the timing aims at the limit itself, and the times a
# message carries (whole nanoseconds) move a jerk peak of a 5 ms segment by ~1e-7 relative.
RELATIVE_TOLERANCE = 1e-6
_UNITS = {"velocity": ("m/s", "rad/s"), "acceleration": ("m/s^2", "rad/s^2"), "jerk": ("m/s^3", "rad/s^3")}


def _peaks(times, q, vel, acc, compiled: bool | None) -> np.ndarray:
    """The largest exact peaks over the segments (3, 6): the compiled twin when numba is available, else numpy."""
    if jit.use_compiled(compiled):
        from . import timing_quintic_compiled
        c = np.ascontiguousarray
        return timing_quintic_compiled.peak_maxima(c(times, dtype=np.float64), c(q, dtype=np.float64),
                                                   c(vel, dtype=np.float64), c(acc, dtype=np.float64))
    return segment_peaks(times, q, vel, acc).max(axis=1)


def peak_ratios(times, q, vel, acc, limits: JointLimits, compiled: bool | None = None) -> np.ndarray:
    """Largest |v| / v_max, |a| / a_max, |jerk| / j_max of each joint over quintic waypoints, (3, 6).

    ``times`` (T,), ``q``, ``vel``, ``acc`` (T, 6) as a trajectory carries them; 0 where a joint has no
    such limit.
    """
    if len(times) < 2:
        return np.zeros((3, 6))
    peaks = _peaks(times, q, vel, acc, compiled)
    tops = np.array([limits.max_velocity, limits.max_acceleration, limits.max_jerk], dtype=np.float64)
    return np.where(np.isfinite(tops), peaks / tops, 0.0)


def limit_ratios(trajectory, limits: JointLimits, compiled: bool | None = None) -> np.ndarray:
    """Largest |v| / v_max, |a| / a_max, |jerk| / j_max of each joint over the whole motion, (3, 6).

    0 where a joint has no such limit. Straight-line or cubic trajectories (no accelerations) are
    checked as the quintic with zero accelerations would not be: they are refused by the caller.
    """
    return peak_ratios(trajectory.times, trajectory.positions, trajectory.velocities, trajectory.accelerations,
                       limits, compiled)


def limits_exceeded(trajectory, limits: JointLimits, compiled: bool | None = None) -> str:
    """'' if the motion stays within every limit, else which joint exceeds which limit by how much."""
    if trajectory.velocities is None or trajectory.accelerations is None:
        return "the trajectory has no accelerations (the limits are checked on the quintic motion)"
    ratios = limit_ratios(trajectory, limits, compiled)
    kind, joint = np.unravel_index(int(np.argmax(ratios)), ratios.shape)
    if ratios[kind, joint] <= 1.0 + RELATIVE_TOLERANCE:
        return ""
    name = ("velocity", "acceleration", "jerk")[kind]
    top = (limits.max_velocity, limits.max_acceleration, limits.max_jerk)[kind][joint]
    unit = _UNITS[name][0 if joint < 3 else 1]
    return (f"{limits.joint_names[joint]} reaches {ratios[kind, joint] * top:.4g} {unit}, beyond its "
            f"max_{name} of {top:.4g} {unit}")
