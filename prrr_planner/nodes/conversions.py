"""Conversions between ROS messages and the core's numpy arrays (the nodes' only edge to the core).

Each incoming message is handled in two steps: a *decode* into plain arrays (:class:`PathArrays`,
:class:`TrajectoryArrays`), which the CDR edge (:mod:`prrr_planner.nodes.cdr`) produces straight from the
serialized bytes as well, and one *check* shared by both forms (:func:`poses_from_path_arrays`,
:func:`check_trajectory`). The checks here are only those a message can get wrong (frames, planarity,
quaternions, joint names and sizes); what any path can get wrong (pose count, finiteness of x, y, φ,
workspace, length) is checked once, by the core (``RedundancyPlanner.validate``).
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

PLANAR_TOLERANCE = 1e-4       # m and rad: what "z, roll and pitch ~0" means
QUATERNION_TOLERANCE = 1e-3   # |norm - 1| accepted for an orientation quaternion
NS_PER_S = 1_000_000_000
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}
POINT_FIELDS = ("positions", "velocities", "accelerations", "effort")


class MessageError(ValueError):
    """A message the nodes refuse; the text is the one-line reason they report."""


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def yaw_from_quaternion(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_msg(pose) -> Pose:
    x, y, phi = (float(v) for v in pose)
    return Pose(position=Point(x=x, y=y, z=0.0), orientation=quaternion_from_yaw(phi))


# -- time -----------------------------------------------------------------------------------------
def duration_parts(seconds) -> tuple[np.ndarray, np.ndarray]:
    """Exact (sec, nanosec) of times in seconds, vectorised; the rule of :func:`duration`.

    Parameters
    ----------
    seconds : array_like, shape (T,)
        Finite times, s.

    Returns
    -------
    sec : ndarray of int64, shape (T,)
    nanosec : ndarray of int64, shape (T,)
        In [0, 1e9): a fraction that rounds to a whole second carries into ``sec``.

    Examples
    --------
    >>> [v.tolist() for v in duration_parts([2.9999999999999996, 0.25])]
    [[3, 0], [0, 250000000]]
    """
    t = np.asarray(seconds, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError("times must be finite to be encoded as durations")
    whole = np.floor(t)
    ns = np.rint((t - whole) * 1e9)            # t - floor(t) is exact in floating point
    carry = ns >= 1e9
    sec = whole + carry
    if np.any(sec < -2.0 ** 31) or np.any(sec >= 2.0 ** 31):
        raise ValueError("times must fit int32 seconds to be encoded as durations")
    return sec.astype(np.int64), np.where(carry, 0.0, ns).astype(np.int64)


def duration(seconds: float) -> Duration:
    """builtin_interfaces/Duration of ``seconds``, rounded to the nearest nanosecond.

    The fraction is rounded after the whole seconds are split off, and a fraction that rounds to 1e9 ns
    carries into ``sec``: ``duration(2.9999999999999996)`` is (3 s, 0 ns), so rounding never makes time go
    backwards (the encoding is monotone non-decreasing in ``seconds``).
    """
    seconds = float(seconds)
    if not math.isfinite(seconds):
        raise ValueError(f"duration of {seconds} s: times must be finite")
    sec = math.floor(seconds)
    ns = round((seconds - sec) * 1e9)          # same half-even rounding as np.rint in duration_parts
    if ns >= NS_PER_S:
        sec, ns = sec + 1, 0
    if not -2 ** 31 <= sec < 2 ** 31:
        raise ValueError(f"duration of {seconds} s does not fit int32 seconds")
    return Duration(sec=int(sec), nanosec=int(ns))


def stamp_parts(stamp) -> tuple[int, int]:
    """(sec, nanosec) of a header stamp: a builtin_interfaces Time, a (sec, nanosec) pair, or None/0 (0, 0)."""
    if stamp is None:
        return 0, 0
    if hasattr(stamp, "sec"):
        sec, nanosec = stamp.sec, stamp.nanosec
    elif isinstance(stamp, tuple | list):
        sec, nanosec = stamp
    elif stamp == 0:
        return 0, 0
    else:
        raise TypeError(f"stamp must be a builtin_interfaces/Time, (sec, nanosec) or None; got {stamp!r}")
    sec, nanosec = int(sec), int(nanosec)
    if not (-2 ** 31 <= sec < 2 ** 31 and 0 <= nanosec < NS_PER_S):
        raise ValueError(f"stamp ({sec}, {nanosec}) is not an int32 sec and a nanosec in [0, 1e9)")
    return sec, nanosec


# -- paths ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PathArrays:
    """A nav_msgs/Path decoded into arrays, not yet checked.

    Attributes
    ----------
    stamp : (sec, nanosec) of the path's header.
    frame_id : the path's header frame.
    pose_frame_ids : tuple of N str, each pose's header frame.
    values : ndarray of float64, shape (N, 7)
        x [m], y [m], z [m], qx, qy, qz, qw of each pose.
    """

    stamp: tuple[int, int]
    frame_id: str
    pose_frame_ids: tuple[str, ...]
    values: np.ndarray


def path_arrays(msg: Path) -> PathArrays:
    """Decode a nav_msgs/Path message object into :class:`PathArrays` (no checks)."""
    values = np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z, p.pose.orientation.x,
                        p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses],
                      dtype=np.float64).reshape(-1, 7)
    return PathArrays(stamp=(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)),
                      frame_id=msg.header.frame_id,
                      pose_frame_ids=tuple(p.header.frame_id for p in msg.poses), values=values)


def poses_from_path_arrays(pa: PathArrays, frame_id: str) -> np.ndarray:
    """Poses (N, 3) = (x [m], y [m], φ [rad]) of a decoded path, or MessageError with the reason.

    Checks only what a message can get wrong: the header frame (must be ``frame_id``), each pose's frame
    (``frame_id`` or empty), unit quaternions (NaN or inf refused) and planarity (z, roll, pitch within
    PLANAR_TOLERANCE of 0; NaN refused). x and y pass through as they are, NaN included: pose count,
    finiteness, workspace and length are the core's checks (``RedundancyPlanner.validate``).
    """
    if pa.frame_id != frame_id:
        raise MessageError(f"path frame_id '{pa.frame_id}' is not the expected '{frame_id}'")
    if set(pa.pose_frame_ids) - {"", frame_id}:
        i = next(i for i, f in enumerate(pa.pose_frame_ids) if f not in ("", frame_id))
        raise MessageError(f"pose {i} has frame_id '{pa.pose_frame_ids[i]}', not '{frame_id}'")
    x, y, z, qx, qy, qz, qw = np.asarray(pa.values, dtype=np.float64).reshape(-1, 7).T
    with np.errstate(over="ignore", invalid="ignore"):           # huge or inf components: refused below
        norm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        bad = ~(np.abs(norm - 1.0) <= QUATERNION_TOLERANCE)     # NaN-safe: NaN compares False
    if bad.any():
        i = int(np.argmax(bad))
        raise MessageError(f"pose {i} has a non-unit orientation quaternion (norm {norm[i]:.4f})")
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    roll = np.arctan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    planar = (np.abs(z) <= PLANAR_TOLERANCE) & (np.abs(roll) <= PLANAR_TOLERANCE) & (np.abs(pitch) <= PLANAR_TOLERANCE)
    if not planar.all():
        i = int(np.argmin(planar))
        raise MessageError(f"pose {i} is not planar (z = {z[i]:.4g} m, roll = {roll[i]:.4g} rad, "
                           f"pitch = {pitch[i]:.4g} rad; all must be ~0)")
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return np.column_stack([x, y, yaw])


def path_to_poses(msg: Path, frame_id: str) -> np.ndarray:
    """(N, 3) = (x [m], y [m], φ [rad]) from a nav_msgs/Path, or MessageError with the reason.

    :func:`path_arrays` then :func:`poses_from_path_arrays`; the core checks the rest.
    """
    return poses_from_path_arrays(path_arrays(msg), frame_id)


def poses_to_path(poses, frame_id: str, stamp=None) -> Path:
    msg = Path()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    for p in np.asarray(poses, dtype=float):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.pose = pose_msg(p)
        msg.poses.append(ps)
    return msg


# -- trajectories ---------------------------------------------------------------------------------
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
    positions, velocities : ndarray of float64, shapes (counts[:, 0].sum(),) and (counts[:, 1].sum(),)
        All points' values, concatenated in message order.
    """

    stamp: tuple[int, int]
    frame_id: str
    joint_names: tuple[str, ...]
    times: np.ndarray
    counts: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray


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
    """

    stamp_s: float
    stamp: tuple[int, int]
    frame_id: str
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray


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
    return TrajectoryArrays(stamp=(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)),
                            frame_id=msg.header.frame_id, joint_names=tuple(msg.joint_names),
                            times=tfs[:, 0] + tfs[:, 1] * 1e-9, counts=counts, positions=pos, velocities=vel)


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
    if times[0] < 0 or np.any(np.diff(times) <= 0):
        raise MessageError("time_from_start must be >= 0 and strictly increasing")
    below, above = pos < lower, pos > upper
    if below.any() or above.any():
        i, j = np.argwhere(below | above)[0]
        raise MessageError(f"point {i}: {joint_names[j]} = {pos[i, j]:.4f} is outside its limits "
                           f"[{lower[j]:.4f}, {upper[j]:.4f}]")
    return TrajectoryCommand(stamp_s=ta.stamp[0] + ta.stamp[1] * 1e-9, stamp=(int(ta.stamp[0]), int(ta.stamp[1])),
                             frame_id=ta.frame_id, times=times, positions=pos, velocities=vel)


def trajectory_arrays(msg: JointTrajectory, joint_names, lower, upper,
                      max_points: int | None = None) -> TrajectoryCommand:
    """Validate a JointTrajectory message object; see :func:`check_trajectory`.

    Names and the point count are checked before any point is decoded, so an oversized message is
    refused before any work.
    """
    check_trajectory_head(msg.joint_names, len(msg.points), joint_names, max_points)
    return check_trajectory(joint_trajectory_arrays(msg), joint_names, lower, upper, max_points)


# -- diagnostics ----------------------------------------------------------------------------------
def status(name: str, level: str, message: str, values: dict, hardware_id: str = "prrr") -> DiagnosticStatus:
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
