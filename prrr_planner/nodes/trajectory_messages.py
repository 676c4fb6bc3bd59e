"""trajectory_msgs/JointTrajectory and the core's arrays: build a message, decode one, check it.

A received trajectory is decoded into plain arrays (:class:`TrajectoryArrays`; the CDR edge decodes the
serialized bytes into the same) and checked once, as joint_trajectory_controller does
(:func:`check_trajectory`), into a :class:`TrajectoryCommand` in our joint order.
"""

from __future__ import annotations

import dataclasses
from array import array
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from prrr_planner.nodes.conversions import MessageError, duration_parts, stamp_parts

POINT_FIELDS = ("positions", "velocities", "accelerations", "effort")


def trajectory_msg(joint_names, times, positions, velocities, frame_id: str, stamp=None) -> JointTrajectory:
    """trajectory_msgs/JointTrajectory with positions and velocities for every waypoint.

    Parameters
    ----------
    joint_names : sequence of K str.
    times : array_like, shape (T,)
        time_from_start of each waypoint, s (encoded exactly, see :func:`duration`).
    positions, velocities : array_like, shape (T, K)
        m or rad, m/s or rad/s, in ``joint_names`` order.
    frame_id : header frame.
    stamp : builtin_interfaces/Time, (sec, nanosec) or None
        Absolute start time of the trajectory; None or 0 = start on receipt (the
        joint_trajectory_controller convention).
    """
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_parts(stamp)
    msg.joint_names = list(joint_names)
    sec, nanosec = duration_parts(np.asarray(times, dtype=np.float64).reshape(-1))
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    vel = np.ascontiguousarray(velocities, dtype=np.float64)
    points = []
    for s, ns, p, v in zip(sec.tolist(), nanosec.tolist(), pos, vel):
        pt = JointTrajectoryPoint(time_from_start=Duration(sec=s, nanosec=ns))
        # array('d') is what rclpy stores for float64[]: handing it over skips a per-element check.
        pt.positions, pt.velocities = array("d", p.tobytes()), array("d", v.tobytes())
        points.append(pt)
    msg.points = points
    return msg


@dataclass(frozen=True)
class TrajectoryArrays:
    """A trajectory_msgs/JointTrajectory decoded into arrays, not yet checked.

    Attributes
    ----------
    stamp : (sec, nanosec) of the header (0, 0 = start on receipt).
    frame_id : header frame.
    joint_names : tuple of K str, in the message's order.
    times : ndarray of float64, shape (T,)
        time_from_start of each point, s.
    counts : ndarray of int64, shape (T, 4)
        Lengths of each point's positions, velocities, accelerations and effort.
    positions, velocities, accelerations, effort : ndarray of float64, shapes (counts[:, j].sum(),)
        All points' values, concatenated in message order.
    times_ns : ndarray of int64, shape (T,)
        time_from_start of each point, exactly, ns (sec * 1e9 + nanosec).
    """

    stamp: tuple[int, int]
    frame_id: str
    joint_names: tuple[str, ...]
    times: np.ndarray
    counts: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray = dataclasses.field(default_factory=lambda: np.empty(0))
    effort: np.ndarray = dataclasses.field(default_factory=lambda: np.empty(0))
    times_ns: np.ndarray = dataclasses.field(default_factory=lambda: np.empty(0, np.int64))


@dataclass(frozen=True)
class TrajectoryCommand:
    """A checked trajectory, in our joint order.

    Attributes
    ----------
    stamp_s : absolute start time, s since the epoch of the header's clock; 0.0 = start on receipt.
    stamp : the same start time exactly, (sec, nanosec) of the header; (0, 0) = start on receipt.
    frame_id : header frame.
    times : ndarray, shape (T,)
        time_from_start, s, >= 0 and strictly increasing.
    positions : ndarray, shape (T, K)
        m or rad, within the joint limits.
    velocities : ndarray, shape (T, K)
        m/s or rad/s; NaN rows where the point gave none.
    accelerations : ndarray, shape (T, K)
        m/s² or rad/s²; NaN rows where the point gave none.
    """

    stamp_s: float
    stamp: tuple[int, int]
    frame_id: str
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray | None = None


def check_trajectory_head(names, n_points: int, joint_names, max_points: int | None = None) -> list[int]:
    """Check a trajectory's joint names and point count; return the indices putting it in ``joint_names`` order.

    Cheap, and done before any point is decoded: MessageError for wrong or duplicate names, no points, or
    more than ``max_points`` points.
    """
    names = list(names)
    if sorted(names) != sorted(joint_names) or len(set(names)) != len(names):
        raise MessageError(f"joint_names must be exactly {list(joint_names)} (any order); got {names}")
    if n_points == 0:
        raise MessageError("trajectory has no points")
    if max_points is not None and n_points > max_points:
        raise MessageError(f"trajectory has {n_points} points, more than max_waypoints = {max_points}")
    return [names.index(n) for n in joint_names]


def joint_trajectory_arrays(msg: JointTrajectory) -> TrajectoryArrays:
    """Decode a JointTrajectory message object into :class:`TrajectoryArrays` (no checks)."""
    pts = msg.points
    counts = np.array([(len(p.positions), len(p.velocities), len(p.accelerations), len(p.effort)) for p in pts],
                      dtype=np.int64).reshape(-1, 4)
    tfs = np.array([(p.time_from_start.sec, p.time_from_start.nanosec) for p in pts], dtype=np.int64).reshape(-1, 2)
    empty = np.empty(0)
    pos = np.concatenate([empty, *(np.asarray(p.positions, dtype=np.float64) for p in pts)])
    vel = np.concatenate([empty, *(np.asarray(p.velocities, dtype=np.float64) for p in pts)])
    acc = np.concatenate([empty, *(np.asarray(p.accelerations, dtype=np.float64) for p in pts)])
    eff = np.concatenate([empty, *(np.asarray(p.effort, dtype=np.float64) for p in pts)])
    return TrajectoryArrays(stamp=(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)),
                            frame_id=msg.header.frame_id, joint_names=tuple(msg.joint_names),
                            times=tfs[:, 0] + tfs[:, 1] * 1e-9, counts=counts, positions=pos, velocities=vel,
                            accelerations=acc, effort=eff, times_ns=tfs[:, 0] * 1_000_000_000 + tfs[:, 1])


def check_trajectory(ta: TrajectoryArrays, joint_names, lower, upper,
                     max_points: int | None = None) -> TrajectoryCommand:
    """Check a decoded trajectory as joint_trajectory_controller does and put it in ``joint_names`` order.

    Parameters
    ----------
    ta : the decoded message (from :func:`joint_trajectory_arrays` or ``cdr.decode_joint_trajectory``).
    joint_names : sequence of K str, our joint order.
    lower, upper : array_like, shape (K,)
        Joint limits, m or rad.
    max_points : most points accepted; None for no limit.

    Raises
    ------
    MessageError
        Wrong or duplicate joint names, no points, more than ``max_points`` points, a point whose
        positions are not one per joint or whose velocities, accelerations or effort are neither empty
        nor one per joint, non-finite positions, velocities or times, times not >= 0 and strictly
        increasing, or positions outside [lower, upper].
    """
    order = check_trajectory_head(ta.joint_names, len(ta.times), joint_names, max_points)
    k, n = len(joint_names), len(ta.times)
    counts = np.asarray(ta.counts).reshape(n, 4)
    ok = np.column_stack([counts[:, 0] == k, *((counts[:, j] == 0) | (counts[:, j] == k) for j in (1, 2, 3))])
    if not ok.all():
        i, j = np.argwhere(~ok)[0]
        hint = "" if j == 0 else f" (give 0 or {k})"
        raise MessageError(f"point {i} has {counts[i, j]} {POINT_FIELDS[j]} for {k} joints{hint}")
    times = np.asarray(ta.times, dtype=np.float64)
    pos = np.asarray(ta.positions, dtype=np.float64).reshape(n, k)[:, order]
    given = counts[:, 1] == k
    vel = np.full((n, k), np.nan)
    vel[given] = np.asarray(ta.velocities, dtype=np.float64).reshape(-1, k)[:, order]
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(times))):
        raise MessageError("trajectory has non-finite positions or times")
    if not np.all(np.isfinite(vel[given])):
        raise MessageError("trajectory has non-finite velocities")
    with_acc = counts[:, 2] == k
    acc = np.full((n, k), np.nan)
    acc[with_acc] = np.asarray(ta.accelerations, dtype=np.float64).reshape(-1, k)[:, order]
    if not np.all(np.isfinite(acc[with_acc])):
        raise MessageError("trajectory has non-finite accelerations")
    if times[0] < 0 or np.any(np.diff(times) <= 0):
        raise MessageError("time_from_start must be >= 0 and strictly increasing")
    below, above = pos < lower, pos > upper
    if below.any() or above.any():
        i, j = np.argwhere(below | above)[0]
        raise MessageError(f"point {i}: {joint_names[j]} = {pos[i, j]:.4f} is outside its limits "
                           f"[{lower[j]:.4f}, {upper[j]:.4f}]")
    return TrajectoryCommand(stamp_s=ta.stamp[0] + ta.stamp[1] * 1e-9, stamp=(int(ta.stamp[0]), int(ta.stamp[1])),
                             frame_id=ta.frame_id, times=times, positions=pos, velocities=vel, accelerations=acc)


def trajectory_arrays(msg: JointTrajectory, joint_names, lower, upper,
                      max_points: int | None = None) -> TrajectoryCommand:
    """Validate a JointTrajectory message object; see :func:`check_trajectory`.

    Names and the point count are checked before any point is decoded, so an oversized message is
    refused before any work.
    """
    check_trajectory_head(msg.joint_names, len(msg.points), joint_names, max_points)
    return check_trajectory(joint_trajectory_arrays(msg), joint_names, lower, upper, max_points)
