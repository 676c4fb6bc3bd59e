"""The result of the time-optimal timing and the rules both its forms share (numpy reference and numba twin).

See :mod:`~prrr_planner.core.execution.timing`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.limits import JointLimits

SWEEP_MARGIN = 0.997   # the sweep aims this far inside the limits, so the quintics' small overshoots fit
SLOW_DOWN = 0.99        # extra factor on a segment's x when it is slowed down (fewer rounds)
WIDTH = 3              # half-width of a slow-down, segments
END_POINTS = 3         # waypoints inserted in the first and the last segment (at 1/27, 1/9, 1/3)
MAX_ROUNDS = 60        # slow-down rounds before the uniform stretch
UNBOUNDED = ("the timing is unbounded: some moving joint has neither a velocity nor an acceleration limit "
             "(has_*_limits: false) and nothing else bounds it")


@dataclass(frozen=True)
class Timing:
    """Times, velocities and accelerations at the waypoints of a joint path.

    The waypoints are the given ones plus ``END_POINTS`` inserted on the path's spline inside the
    first and the last segment (the acceleration ramps up from 0 there; a coarse first segment
    would make that ramp, and the whole motion, slower). M = N + 2 END_POINTS (N for N = 2).

    Attributes
    ----------
    positions : (M, 6) the waypoints to send, m and rad.
    source : (M,) index of each waypoint in the given path, -1 for an inserted one.
    times : (M,) s from the start, times[0] = 0, strictly increasing.
    velocities : (M, 6) m/s and rad/s, zero at both ends.
    accelerations : (M, 6) m/s² and rad/s², zero at both ends.
    path_speed : (M,) ṡ at the waypoints, path-parameter units per s.
    peaks : (3, 6) largest |velocity|, |acceleration| and |jerk| of the quintics, per joint.
    rounds : slow-down rounds run (0: the sweep's timing was within the limits at once).
    stretch : factor of the final uniform stretch (1.0: none was needed).
    """

    times: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    path_speed: np.ndarray
    peaks: np.ndarray
    rounds: int
    stretch: float
    positions: np.ndarray | None = None
    source: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def ratios(self, limits: JointLimits) -> np.ndarray:
        """(3, 6) peaks as shares of the limits (0 where a joint has no such limit)."""
        top = np.stack([limits.max_velocity, limits.max_acceleration, limits.max_jerk])
        return self.peaks / top
