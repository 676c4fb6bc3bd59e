"""joint_trajectory_controller's spline and trajectory sampling (ros2_controllers jazzy, trajectory.cpp).

A segment between two waypoints is interpolated by the fields *both* ends carry: positions only give
a straight line, positions and velocities a cubic Hermite, positions, velocities and accelerations a
quintic. Before the first waypoint the controller interpolates from the state it read when the
trajectory was first sampled (the "point before the trajectory"), after the last one it holds the last
waypoint. The arithmetic follows ``Trajectory::interpolate_between_points`` term by term (same powers,
same coefficients, same order of sums) so that the numbers are the C++ ones, not only close to them.

Times are integer nanoseconds, as ``rclcpp::Time``; a duration becomes seconds as ``ns / 1e9``, as
``rclcpp::Duration::seconds()`` does. Joint wraparound (continuous URDF joints) and the deduction of
positions from velocities or accelerations (``allow_integration_in_goal_trajectories``) are not
modelled: the planner's joints are bounded and its trajectories always carry positions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_EMPTY = np.zeros(0)


def _field(values) -> np.ndarray:
    """A float array of a message field; an absent field is the empty array, as in the message."""
    return _EMPTY if values is None else np.array(values, dtype=float).reshape(-1)


@dataclass(frozen=True, eq=False)
class TrajectoryPoint:
    """A ``trajectory_msgs/JointTrajectoryPoint``: every field may be empty.

    Attributes
    ----------
    time_from_start_ns : time of the point after the trajectory's start, ns.
    positions, velocities, accelerations, effort : (n,) or (0,), joint units (m, rad; per s, per s²).
    """

    time_from_start_ns: int = 0
    positions: np.ndarray = field(default_factory=lambda: _EMPTY)
    velocities: np.ndarray = field(default_factory=lambda: _EMPTY)
    accelerations: np.ndarray = field(default_factory=lambda: _EMPTY)
    effort: np.ndarray = field(default_factory=lambda: _EMPTY)

    def __post_init__(self):
        object.__setattr__(self, "time_from_start_ns", int(self.time_from_start_ns))
        for name in ("positions", "velocities", "accelerations", "effort"):
            object.__setattr__(self, name, _field(getattr(self, name)))

    def replace(self, **changes) -> TrajectoryPoint:
        """This point with some fields changed."""
        values = {name: getattr(self, name) for name in
                  ("time_from_start_ns", "positions", "velocities", "accelerations", "effort")}
        values.update(changes)
        return TrajectoryPoint(**values)


@dataclass(frozen=True, eq=False)
class SplineSample:
    """What ``interpolate_between_points`` writes: every field has the size of the positions.

    Attributes
    ----------
    positions, velocities, accelerations, effort : (..., n) at the sample time(s).
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray

    def point(self, time_from_start_ns: int = 0) -> TrajectoryPoint:
        """This sample as a trajectory point (one sample time only)."""
        return TrajectoryPoint(time_from_start_ns, self.positions, self.velocities, self.accelerations, self.effort)


def _powers(x, n: int) -> list:
    """[1, x, x², ..., xⁿ] by repeated products, as JTC's ``generate_powers``."""
    out = [np.ones_like(x)]
    for _ in range(n):
        out.append(out[-1] * x)
    return out


def _linear(a, b, T, t):
    c1 = (b - a) / T if T != 0.0 else np.zeros_like(a)
    return t[0] * a + t[1] * c1, t[0] * c1, np.zeros_like(t[1] * a)


def _cubic(pa, va, pb, vb, T, t):
    Tp = _powers(T, 3)
    c0, c1 = pa, va
    if T != 0.0:
        c2 = (-3.0 * pa + 3.0 * pb - 2.0 * va * Tp[1] - vb * Tp[1]) / Tp[2]
        c3 = (2.0 * pa - 2.0 * pb + va * Tp[1] + vb * Tp[1]) / Tp[3]
    else:
        c2 = c3 = np.zeros_like(pa)
    pos = t[0] * c0 + t[1] * c1 + t[2] * c2 + t[3] * c3
    vel = t[0] * c1 + t[1] * 2.0 * c2 + t[2] * 3.0 * c3
    acc = t[0] * 2.0 * c2 + t[1] * 6.0 * c3
    return pos, vel, acc


def _quintic(pa, va, aa, pb, vb, ab, T, t):
    Tp = _powers(T, 5)
    c0, c1, c2 = pa, va, 0.5 * aa
    if T != 0.0:
        c3 = (-20.0 * pa + 20.0 * pb - 3.0 * aa * Tp[2] + ab * Tp[2] - 12.0 * va * Tp[1] - 8.0 * vb * Tp[1]) / (
            2.0 * Tp[3])
        c4 = (30.0 * pa - 30.0 * pb + 3.0 * aa * Tp[2] - 2.0 * ab * Tp[2] + 16.0 * va * Tp[1] + 14.0 * vb * Tp[1]) / (
            2.0 * Tp[4])
        c5 = (-12.0 * pa + 12.0 * pb - aa * Tp[2] + ab * Tp[2] - 6.0 * va * Tp[1] - 6.0 * vb * Tp[1]) / (2.0 * Tp[5])
    else:
        c3 = c4 = c5 = np.zeros_like(pa)
    pos = t[0] * c0 + t[1] * c1 + t[2] * c2 + t[3] * c3 + t[4] * c4 + t[5] * c5
    vel = t[0] * c1 + t[1] * 2.0 * c2 + t[2] * 3.0 * c3 + t[3] * 4.0 * c4 + t[4] * 5.0 * c5
    acc = t[0] * 2.0 * c2 + t[1] * 6.0 * c3 + t[2] * 12.0 * c4 + t[3] * 20.0 * c5
    return pos, vel, acc


def segment_degree(a: TrajectoryPoint, b: TrajectoryPoint) -> str:
    """'linear', 'cubic', 'quintic' or 'none': the spline JTC runs between ``a`` and ``b``.

    'none' is JTC's gap: accelerations on both ends but velocities not on both gives no branch of
    ``interpolate_between_points``, which then leaves positions, velocities and accelerations at 0.
    """
    has_vel = a.velocities.size > 0 and b.velocities.size > 0
    has_acc = a.accelerations.size > 0 and b.accelerations.size > 0
    if not has_vel and not has_acc:
        return "linear"
    if has_vel:
        return "quintic" if has_acc else "cubic"
    return "none"


def interpolate_between_points(time_a_ns: int, a: TrajectoryPoint, time_b_ns: int, b: TrajectoryPoint,
                               sample_ns) -> SplineSample:
    """JTC's ``Trajectory::interpolate_between_points`` at one time or at an array of times.

    Parameters
    ----------
    time_a_ns, time_b_ns : absolute times of the two waypoints, ns.
    a, b : the waypoints; the spline's degree is :func:`segment_degree` of the two.
    sample_ns : int or (m,) int array, absolute sample time(s), ns. Outside [time_a, time_b] the time is
        clamped to the nearer end and the segment degrades to the straight line (JTC's rule): the
        position is that end's, the velocity the line's slope, the acceleration 0.

    Returns
    -------
    SplineSample with (n,) fields for a scalar time, (m, n) for an array of times.
    """
    T = (time_b_ns - time_a_ns) / 1e9
    scalar = np.ndim(sample_ns) == 0
    dt = (np.atleast_1d(np.asarray(sample_ns, dtype=np.int64)) - time_a_ns) / 1e9
    inside = (dt >= 0.0) & (dt <= T)
    tc = np.where(dt < 0.0, 0.0, np.where(dt > T, T, dt))[:, None]
    t = _powers(tc, 5)
    pa, pb = a.positions[None, :], b.positions[None, :]
    n = a.positions.size
    shape = (tc.shape[0], n)
    degree = segment_degree(a, b)
    lin = _linear(pa, pb, T, t)
    if degree == "cubic":
        fit = _cubic(pa, a.velocities[None, :], pb, b.velocities[None, :], T, t)
    elif degree == "quintic":
        fit = _quintic(pa, a.velocities[None, :], a.accelerations[None, :], pb, b.velocities[None, :],
                       b.accelerations[None, :], T, t)
    elif degree == "none":
        fit = (np.zeros(shape),) * 3
    else:
        fit = lin
    use = inside[:, None]
    pos, vel, acc = (np.broadcast_to(np.where(use, f, g), shape) for f, g in zip(fit, lin))
    if a.effort.size > 0 and b.effort.size > 0:
        effort = np.broadcast_to(_linear(a.effort[None, :], b.effort[None, :], T, t)[0], shape)
    else:
        effort = np.zeros(shape)
    out = (pos, vel, acc, effort)
    if scalar:
        out = tuple(f[0].copy() for f in out)
    else:
        out = tuple(f.copy() for f in out)
    return SplineSample(*out)


@dataclass(frozen=True, eq=False)
class TrajectorySample:
    """What ``Trajectory::sample`` returns.

    Attributes
    ----------
    valid : False before the point before the trajectory (time went back) or without points.
    point : the sampled state (None when not valid); its ``time_from_start_ns`` is that of the segment's
        end waypoint inside a segment, else 0 or the last waypoint's.
    start_index, end_index : JTC's segment iterators as indices; ``end_index == len(points)`` (``end()``)
        means past the last waypoint, ``0, 0`` before the first one.
    """

    valid: bool
    point: TrajectoryPoint | None
    start_index: int
    end_index: int


class Trajectory:
    """JTC's ``Trajectory``: a message's waypoints, its start time and the point before it.

    The start time is the message's stamp, or, for a stamp of 0, the time of the first sample (JTC starts
    such a trajectory "now", i.e. at the first controller update that samples it). Before the first
    waypoint it interpolates from the point before the trajectory, set by :meth:`set_point_before`.
    """

    def __init__(self, points, stamp_ns: int):
        self.points = tuple(points)
        self.start_ns = int(stamp_ns)
        self.sampled_already = False
        self.last_sample_index = 0
        self.time_before_ns = 0
        self.state_before: TrajectoryPoint | None = None
        self._after_last: TrajectoryPoint | None = None

    def set_point_before(self, time_ns: int, point: TrajectoryPoint) -> None:
        """The state the spline to the first waypoint starts from (JTC: ``set_point_before_trajectory_msg``).

        A state without velocities (accelerations) gets zeros where the first waypoint has them, so that
        the bridge has the degree of the rest of the trajectory.
        """
        first = self.points[0]
        if point.velocities.size == 0 and first.velocities.size > 0:
            point = point.replace(velocities=np.zeros(first.velocities.size))
        if point.accelerations.size == 0 and first.accelerations.size > 0:
            point = point.replace(accelerations=np.zeros(first.accelerations.size))
        self.time_before_ns = int(time_ns)
        self.state_before = point

    def sample(self, sample_ns: int, interpolation_method: str = "splines",
               search_monotonically_increasing: bool = True) -> TrajectorySample:
        """The trajectory's state at ``sample_ns`` (JTC: ``Trajectory::sample``)."""
        pts, last = self.points, len(self.points) - 1
        if not pts:
            return TrajectorySample(False, None, 0, 0)
        if not self.sampled_already:
            if self.start_ns == 0:
                self.start_ns = int(sample_ns)
            self.sampled_already = True
        if sample_ns < self.time_before_ns:
            return TrajectorySample(False, None, -1, -1)
        first_ns = self.start_ns + pts[0].time_from_start_ns
        if sample_ns < first_ns:
            if interpolation_method == "none":
                return TrajectorySample(True, self.state_before, 0, 0)
            s = interpolate_between_points(self.time_before_ns, self.state_before, first_ns, pts[0], sample_ns)
            return TrajectorySample(True, s.point(), 0, 0)
        for i in range(self.last_sample_index, last):
            t0 = self.start_ns + pts[i].time_from_start_ns
            t1 = self.start_ns + pts[i + 1].time_from_start_ns
            if t0 <= sample_ns < t1:
                if interpolation_method == "none":
                    out = pts[i + 1]
                else:
                    out = interpolate_between_points(t0, pts[i], t1, pts[i + 1], sample_ns).point(
                        pts[i + 1].time_from_start_ns)
                if search_monotonically_increasing:
                    self.last_sample_index = i
                return TrajectorySample(True, out, i, i + 1)
        # Jazzy sets the index here also for a look-ahead sample (Rolling only when monotonic).
        self.last_sample_index = last
        if self._after_last is None:          # the same every cycle after the end: built once (idle cost)
            end = pts[last]
            zeros = np.zeros(end.positions.size)
            self._after_last = end.replace(**{f: zeros for f in ("velocities", "accelerations", "effort")
                                              if getattr(end, f).size == 0})
        return TrajectorySample(True, self._after_last, last, last + 1)
