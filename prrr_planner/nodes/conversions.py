"""Conversions between ROS messages and the core's numpy arrays: poses, times, paths, diagnostic statuses.

Each incoming message is handled in two steps: a *decode* into plain arrays (:class:`PathArrays`; for
trajectories see :mod:`prrr_planner.nodes.trajectory_messages`), which the CDR edge
(:mod:`prrr_planner.nodes.cdr`) produces straight from the serialized bytes as well, and one *check*
shared by both forms (:func:`poses_from_path_arrays`). The checks here are only those a message can get
wrong (frames, planarity, quaternions); what any path can get wrong (pose count, finiteness of x, y, φ,
workspace, length) is checked once, by the core (``RedundancyPlanner.validate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path

PLANAR_TOLERANCE = 1e-4       # m and rad: what "z, roll and pitch ~0" means
QUATERNION_TOLERANCE = 1e-3   # |norm - 1| accepted for an orientation quaternion
NS_PER_S = 1_000_000_000
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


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


# -- diagnostics ----------------------------------------------------------------------------------
def status(name: str, level: str, message: str, values: dict, hardware_id: str = "prrr") -> DiagnosticStatus:
    return DiagnosticStatus(level=LEVELS[level], name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
