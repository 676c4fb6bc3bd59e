"""A received trajectory_msgs/JointTrajectory as the JTC model's message: every field as given, nothing refused.

joint_trajectory_controller validates a message itself
(:func:`~prrr_planner.core.execution.jtc_validation.validate`); this edge only decodes: names in the
message's order, per point the four fields as given (empty where absent), ``time_from_start`` and the
header stamp as exact nanoseconds. NaN, out-of-limit values and duplicate names pass through, as they
reach a real JTC. Undecodable bytes and more points than ``max_points`` raise
:class:`~prrr_planner.nodes.conversions.MessageError`.
"""

from __future__ import annotations

import numpy as np

from prrr_planner.core.execution.jtc_validation import JointTrajectory
from prrr_planner.core.execution.spline import TrajectoryPoint
from prrr_planner.nodes.cdr import decode_trajectory_arrays
from prrr_planner.nodes.protocol import NS_PER_S
from prrr_planner.nodes.trajectory_messages import POINT_FIELDS, TrajectoryArrays


def _split(values: np.ndarray, sizes: np.ndarray) -> list[np.ndarray]:
    """The concatenated values of one field cut into the points' own arrays."""
    return np.split(np.asarray(values, dtype=np.float64), np.cumsum(sizes)[:-1])


def jtc_trajectory(ta: TrajectoryArrays) -> JointTrajectory:
    """The JTC model's message of a decoded trajectory (no checks)."""
    n = len(ta.times_ns)
    counts = np.asarray(ta.counts, dtype=np.int64).reshape(n, 4)
    fields = [_split(getattr(ta, f), counts[:, j]) if n else [] for j, f in enumerate(POINT_FIELDS)]
    points = tuple(TrajectoryPoint(int(t), *(f[i] for f in fields)) for i, t in enumerate(ta.times_ns.tolist()))
    return JointTrajectory(ta.joint_names, int(ta.stamp[0]) * NS_PER_S + int(ta.stamp[1]), points)


def decode_jtc_message(data, max_points: int | None = None) -> JointTrajectory:
    """Decode serialized JointTrajectory bytes into the JTC model's message; see the module docstring."""
    return jtc_trajectory(decode_trajectory_arrays(data, max_points))

