"""Was a path executed as planned? An independent check from recorded joint states and the message sent.

The planner says "ok" once its own tracker sees the joint states follow the new motion. This module
checks that claim apart from the planner's code, from two records only: the ``trajectory_msgs/JointTrajectory``
the planner published and the ``sensor_msgs/JointState`` messages the controller published.

- The message is evaluated as joint_trajectory_controller does, per segment by the fields both of its
  ends carry: a quintic Hermite with positions, velocities and accelerations, a cubic Hermite with
  positions and velocities, else linear; before the first point it holds point 0, after the last it
  holds the last (:func:`evaluate`). The polynomials are written here, not taken from the core.
- A joint state agrees with a commanded motion if each position lies within ``tolerance`` of the range
  the command swept from ``lag`` before the state's stamp to ``lead`` after it (:func:`deviations`): a
  lagging servo trails the command; and JTC writes the trajectory sampled one update period ahead, so a
  servo that mirrors its command (ideal or mock hardware) reads up to one period ahead of its stamp
  whenever a controller cycle comes early after a late one.
- An ok path was executed as planned (:func:`check_ok_path`) if every joint state stamped in its window
  (from its stamp + the lag until a later trajectory takes over, at most its end + ``settle``; before
  the stamp the command is not the message's, so the lag window would reach outside it) agrees with its
  message, and, if it ran to its end, the platform pose of the settled joint states by our own forward
  kinematics (:mod:`.loop_closure_fk`) is the path's last pose within ``pose_tolerance``.
- An error path's trajectory moved the robot (:func:`check_error_path`) if some joint state after its
  take-over agrees with it and not with the motion the robot had without it (before the take-over it is
  the continuation of that motion, so only a state after it can tell them apart).

Times are integer nanoseconds of the controller's clock (the joint states' and the trajectories' stamps).
Pure numpy (the message is decoded by :func:`trajectory_from_message`, which imports the CDR decoder).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prrr_planner.tools.loop_closure_fk import Geometry, platform_pose

LAG_SAMPLES = 16              # command samples over the window from the lag before to the lead after


@dataclass(frozen=True)
class Commanded:
    """A joint trajectory as commanded: what a JointTrajectory message says, in arrays.

    Attributes
    ----------
    stamp_ns : header stamp, ns (time 0 of ``times``).
    joint_names : K names, the columns of the arrays.
    times : (T,) time_from_start, s, increasing.
    positions : (T, K) m, rad.
    velocities, accelerations : (T, K) with NaN rows where a point carries none.
    """

    stamp_ns: int
    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @property
    def end_ns(self) -> int:
        """Absolute time of the last point, ns."""
        return self.stamp_ns + round(float(self.times[-1]) * 1e9)

    @classmethod
    def hold(cls, joint_names, positions, stamp_ns: int = 0) -> Commanded:
        """A motion that holds ``positions`` (K,) at all times (a robot at rest)."""
        p = np.asarray(positions, dtype=float).reshape(1, -1)
        nan = np.full_like(p, np.nan)
        return cls(int(stamp_ns), tuple(joint_names), np.zeros(1), p, nan, nan)


def _per_point(values: np.ndarray, counts: np.ndarray, k: int) -> np.ndarray:
    """(T, K) from the concatenated values of points with ``counts`` (T,) each 0 or K; NaN rows where 0."""
    out = np.full((len(counts), k), np.nan)
    has = counts == k
    out[has] = values.reshape(-1, k) if has.any() else out[has]
    return out


def commanded_from_arrays(ta) -> Commanded:
    """A :class:`Commanded` from decoded :class:`~prrr_planner.nodes.trajectory_messages.TrajectoryArrays`.

    Raises ValueError if some point has a number of positions other than the joint count, or a
    partial velocity or acceleration vector.
    """
    k = len(ta.joint_names)
    counts = np.asarray(ta.counts)
    if len(counts) == 0 or not np.all(counts[:, 0] == k) or not np.all(np.isin(counts[:, 1:3], (0, k))):
        raise ValueError("a trajectory point without one position per joint, or with partial velocities")
    stamp_ns = int(ta.stamp[0]) * 1_000_000_000 + int(ta.stamp[1])
    return Commanded(stamp_ns, tuple(ta.joint_names), np.asarray(ta.times, dtype=float),
                     np.asarray(ta.positions, dtype=float).reshape(-1, k),
                     _per_point(np.asarray(ta.velocities, float), counts[:, 1], k),
                     _per_point(np.asarray(ta.accelerations, float), counts[:, 2], k))


def trajectory_from_message(data: bytes) -> Commanded:
    """Decode a serialized JointTrajectory (CDR bytes, as a raw subscription gets them)."""
    from prrr_planner.nodes.cdr import decode_trajectory_arrays
    return commanded_from_arrays(decode_trajectory_arrays(data))


def _hermite(p0, v0, a0, p1, v1, a1, h, s, mode):
    """Positions at ``s`` in [0, 1] of segments of length ``h`` (s); mode 0 linear, 1 cubic, 2 quintic."""
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    linear = p0 + (p1 - p0) * s
    cubic = ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * v0
             + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * v1)
    quintic = ((1 - 10 * s3 + 15 * s4 - 6 * s5) * p0 + (s - 6 * s3 + 8 * s4 - 3 * s5) * h * v0
               + (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5) * h * h * a0
               + (10 * s3 - 15 * s4 + 6 * s5) * p1 + (-4 * s3 + 7 * s4 - 3 * s5) * h * v1
               + (0.5 * s3 - s4 + 0.5 * s5) * h * h * a1)
    return np.where(mode == 2, quintic, np.where(mode == 1, cubic, linear))


def evaluate(traj: Commanded, times_ns) -> np.ndarray:
    """The commanded positions (n, K) at absolute times ``times_ns`` (n,), ns."""
    t = (np.asarray(times_ns, dtype=np.int64) - traj.stamp_ns) * 1e-9
    n_points = len(traj.times)
    if n_points == 1:
        return np.broadcast_to(traj.positions[0], (t.size, traj.positions.shape[1])).copy()
    i = np.clip(np.searchsorted(traj.times, t, side="right") - 1, 0, n_points - 2)
    h = (traj.times[i + 1] - traj.times[i])[:, None]
    s = np.clip((t - traj.times[i])[:, None] / h, 0.0, 1.0)     # holds point 0 before, the last one after
    vel, acc = np.nan_to_num(traj.velocities), np.nan_to_num(traj.accelerations)
    has_v = np.isfinite(traj.velocities).all(axis=1)
    has_a = np.isfinite(traj.accelerations).all(axis=1) & has_v
    mode = np.where(has_a[i] & has_a[i + 1], 2, np.where(has_v[i] & has_v[i + 1], 1, 0))[:, None]
    return _hermite(traj.positions[i], vel[i], acc[i], traj.positions[i + 1], vel[i + 1], acc[i + 1], h, s, mode)


@dataclass(frozen=True)
class JointStates:
    """Recorded joint states, oldest first: stamps (n,) ns, positions (n, K) in ``joint_names`` order."""

    joint_names: tuple[str, ...]
    stamps_ns: np.ndarray
    positions: np.ndarray

    def ordered(self, joint_names) -> JointStates:
        """The same states with columns in ``joint_names`` order (KeyError if one is missing)."""
        index = [self.joint_names.index(n) for n in joint_names]
        return JointStates(tuple(joint_names), self.stamps_ns, self.positions[:, index])

    def between(self, from_ns: int, to_ns: int) -> JointStates:
        """The states stamped in [from_ns, to_ns]."""
        keep = (self.stamps_ns >= from_ns) & (self.stamps_ns <= to_ns)
        return JointStates(self.joint_names, self.stamps_ns[keep], self.positions[keep])


@dataclass(frozen=True)
class Tolerances:
    """How closely joint states must follow a commanded motion.

    Attributes
    ----------
    tolerance : m, rad beyond the range the command swept over the lag window.
    lag_ns : the joint states may trail the command by up to this long, ns.
    lead_ns : ... and lead it by up to this long (JTC's one update period ahead: 10 ms at 100 Hz), ns.
    settle_ns : after the last point, the joint states are checked this long, ns; the last of them gives the
        final pose.
    pose_tolerance : m, rad between the final platform pose and the path's last pose.
    """

    tolerance: float = 1e-4
    lag_ns: int = 20_000_000
    lead_ns: int = 10_000_000
    settle_ns: int = 300_000_000
    pose_tolerance: float = 1e-4


def deviations(traj: Commanded, states: JointStates, lag_ns: int, lead_ns: int = 0) -> np.ndarray:
    """Per joint state (n,): largest distance (m, rad) of its positions to the range ``traj`` swept around it.

    The range is over [stamp - ``lag_ns``, stamp + ``lead_ns``] (:data:`LAG_SAMPLES` samples).
    """
    if not len(states.stamps_ns):
        return np.zeros(0)
    back = np.linspace(-lead_ns, lag_ns, LAG_SAMPLES).astype(np.int64)
    at = (states.stamps_ns[:, None] - back[None, :]).reshape(-1)
    commanded = evaluate(traj, at).reshape(len(states.stamps_ns), LAG_SAMPLES, -1)
    low, high = commanded.min(axis=1), commanded.max(axis=1)
    outside = np.maximum(low - states.positions, states.positions - high).clip(min=0.0)
    return outside.max(axis=1)


@dataclass(frozen=True)
class OkCheck:
    """The check of one ok path.

    Attributes
    ----------
    checked : joint states compared with the message.
    max_deviation : largest :func:`deviations` of them, m or rad (0 if none).
    worst_ns : stamp of the joint state with it (0 if none).
    gap_before_ns : time from the joint state before it to it, ns (0 if none): a late controller cycle shows
        as a gap beyond the lag + lead (the joint stood still in it, so it trails the command by the gap).
    late_states : joint states in the window from a late controller cycle (more than lag + lead after the one
        before) or up to lag + lead after one (the servo's recovery).
    max_deviation_on_time : largest deviation of the others, m or rad (0 if none).
    ran_to_end : whether no later trajectory took over before its end + settle.
    final_pose_error : max |FK(settled joint state) - last pose| (m, rad); None if it did not run to its end.
    planned_pose_error : the same for the message's last point (the plan's own end); None without a last pose.
    reason : '' if executed as planned, else why not.
    on_time : whether it was, judged by the joint states after on-time controller cycles only.
    """

    checked: int
    max_deviation: float
    worst_ns: int
    gap_before_ns: int
    late_states: int
    max_deviation_on_time: float
    ran_to_end: bool
    final_pose_error: float | None
    planned_pose_error: float | None
    reason: str
    on_time: bool

    @property
    def executed(self) -> bool:
        return not self.reason


def _pose_error(geometry: Geometry, q: np.ndarray, pose: np.ndarray) -> float:
    """The largest |FK(q) - pose| (m, rad), FK started at ``pose``; inf if it does not assemble there."""
    fk = platform_pose(geometry, q, pose)
    return float("inf") if fk is None else float(np.abs(fk - pose).max())


def _gaps_before(states: JointStates, stamps_ns: np.ndarray) -> np.ndarray:
    """For each of ``stamps_ns`` (stamps of ``states``): the time since the joint state before it, ns (0 first)."""
    i = np.searchsorted(states.stamps_ns, stamps_ns)
    return np.where(i > 0, stamps_ns - states.stamps_ns[np.maximum(i - 1, 0)], 0)


def _after_late_cycles(stamps_ns: np.ndarray, gaps_ns: np.ndarray, limit_ns: int) -> np.ndarray:
    """Which joint states (bool, like ``stamps_ns``) come from a late controller cycle or its recovery.

    A late cycle: the joint state comes more than ``limit_ns`` after the one before. Its recovery: the
    joint states up to ``limit_ns`` after it (a lagging servo catches up with the command it missed).
    """
    late_at = stamps_ns[gaps_ns > limit_ns]
    if not late_at.size:
        return np.zeros(stamps_ns.shape, dtype=bool)
    i = np.searchsorted(late_at, stamps_ns, side="right") - 1          # the last late cycle at or before
    return (i >= 0) & (stamps_ns - late_at[np.maximum(i, 0)] <= limit_ns)


def _pose_reasons(traj: Commanded, window: JointStates, geometry: Geometry, pose: np.ndarray, ran_to_end: bool,
                  tol: Tolerances) -> tuple[float, float | None, list[str]]:
    """(error of the message's last point, error of the settled joint state or None, reasons) against ``pose``."""
    order = [traj.joint_names.index(n) for n in geometry.joint_names]
    planned = _pose_error(geometry, traj.positions[-1][order], pose)
    reasons = [f"its last point is {planned:.3g} from the path's last pose"] if planned > tol.pose_tolerance else []
    final = None
    if ran_to_end and window.stamps_ns.size and window.stamps_ns[-1] >= traj.end_ns + tol.lag_ns:
        final = _pose_error(geometry, window.positions[-1][order], pose)
        if final > tol.pose_tolerance:
            reasons.append(f"the robot ended {final:.3g} from the path's last pose")
    elif ran_to_end and window.stamps_ns.size:
        reasons.append("no settled joint state after its end")
    return planned, final, reasons


def check_ok_path(traj: Commanded, states: JointStates, geometry: Geometry, last_pose=None,
                  until_ns: int | None = None, tol: Tolerances = Tolerances()) -> OkCheck:
    """Whether an ok path's trajectory ``traj`` was executed as planned, from the joint ``states``.

    Parameters
    ----------
    traj : the published message (its joints in any order; ``states`` must hold them all).
    states : the joint states recorded around it (any window; only those in this path's window count).
    geometry : the robot's geometry (and joint names: ``traj`` must carry them all).
    last_pose : (3,) the path's last pose (x, y, yaw), or None to skip the pose checks.
    until_ns : when a later trajectory took over (None: none did).
    tol : the tolerances.
    """
    end = traj.end_ns + tol.settle_ns
    ran_to_end = until_ns is None or until_ns >= end
    window = states.ordered(traj.joint_names).between(traj.stamp_ns + tol.lag_ns, end if ran_to_end else until_ns - 1)
    dev = deviations(traj, window, tol.lag_ns, tol.lead_ns)
    gaps = _gaps_before(states, window.stamps_ns)
    late = _after_late_cycles(window.stamps_ns, gaps, tol.lag_ns + tol.lead_ns)
    worst = int(np.argmax(dev)) if dev.size else -1
    on_time = float(dev[~late].max()) if (~late).any() else 0.0
    reasons = [] if dev.size else ["no joint states in its window"]
    if dev.size and dev[worst] > tol.tolerance:
        reasons.append(f"joint states {dev[worst]:.3g} off its motion at {window.stamps_ns[worst]} ns "
                       f"({gaps[worst] / 1e6:.1f} ms after the one before)")
    planned = final = None
    pose_reasons = []
    if last_pose is not None:
        planned, final, pose_reasons = _pose_reasons(traj, window, geometry, np.asarray(last_pose, float),
                                                     ran_to_end, tol)
    return OkCheck(int(dev.size), float(dev[worst]) if dev.size else 0.0,
                   int(window.stamps_ns[worst]) if dev.size else 0, int(gaps[worst]) if dev.size else 0,
                   int(late.sum()), on_time, ran_to_end, final, planned, "; ".join(reasons + pose_reasons),
                   bool(dev.size) and on_time <= tol.tolerance and not pose_reasons)


@dataclass(frozen=True)
class ErrorCheck:
    """The check of one error path's published trajectory: whether it moved the robot.

    Attributes
    ----------
    checked : joint states compared.
    moved : whether one followed it and not the motion without it.
    moved_ns : stamp of the first such joint state (0 if none).
    deviation_from_expected : that state's deviation from the motion without it, m or rad (0 if none).
    """

    checked: int
    moved: bool
    moved_ns: int
    deviation_from_expected: float


def parting_ns(traj: Commanded, expected: Commanded, tolerance: float) -> int:
    """Where ``traj`` leaves ``expected``: the time of its last point before the first one off it (ns).

    A planner's trajectory begins with the continuation of the running motion, whose points lie on it; its
    new motion begins at the take-over, the last point on it. Without any point off it, its end.
    """
    at = traj.stamp_ns + np.round(traj.times * 1e9).astype(np.int64)
    on = evaluate(expected, at)
    off = np.abs(traj.positions[:, [expected.joint_names.index(n) for n in traj.joint_names]] - on).max(axis=1)
    first = int(np.argmax(off > tolerance)) if (off > tolerance).any() else len(at)
    return int(at[max(first - 1, 0)])


def check_error_path(traj: Commanded, states: JointStates, expected: Commanded, until_ns: int | None = None,
                     tol: Tolerances = Tolerances()) -> ErrorCheck:
    """Whether an error path's trajectory ``traj`` moved the robot, rather than the motion ``expected`` without it.

    ``expected`` is what the robot should do instead: the last ok path's trajectory, or a hold of its
    state at rest. Only joint states stamped from ``traj``'s take-over (:func:`parting_ns`) + the lag until
    ``until_ns`` (a later ok trajectory's take-over; None: its end + settle) count: before it, ``traj`` is
    the continuation of the running motion, which the robot may well execute.
    """
    end = traj.end_ns + tol.settle_ns if until_ns is None else min(until_ns - 1, traj.end_ns + tol.settle_ns)
    start = parting_ns(traj, expected, tol.tolerance) + tol.lag_ns
    window = states.ordered(traj.joint_names).between(start, end)
    on_it = deviations(traj, window, tol.lag_ns, tol.lead_ns) <= tol.tolerance
    off_expected = deviations(expected, window.ordered(expected.joint_names), tol.lag_ns, tol.lead_ns)
    moved = on_it & (off_expected > tol.tolerance)
    first = int(np.argmax(moved)) if moved.any() else -1
    return ErrorCheck(int(window.stamps_ns.size), bool(moved.any()),
                      int(window.stamps_ns[first]) if first >= 0 else 0,
                      float(off_expected[first]) if first >= 0 else 0.0)
