"""trajectory_msgs/JointTrajectory and sensor_msgs/JointState as CDR bytes: numpy decode and encode."""

from __future__ import annotations

import struct

import numpy as np

from prrr_planner.nodes.cdr.base import (
    ENCAPSULATION,
    _align,
    _Blocks,
    _body,
    _garbled,
    _Irregular,
    _need,
    _rclpy,
    _strided,
    _string,
    _u32,
)
from prrr_planner.nodes.conversions import MessageError, duration_parts, stamp_parts
from prrr_planner.nodes.trajectory_messages import (
    TrajectoryArrays,
    TrajectoryCommand,
    check_trajectory,
    check_trajectory_head,
    joint_trajectory_arrays,
    trajectory_arrays,
)

_POINT_MIN = 24                               # bytes of the smallest JointTrajectoryPoint record


def _rclpy_trajectory(data):
    from trajectory_msgs.msg import JointTrajectory
    return _rclpy(data, JointTrajectory, "trajectory_msgs/JointTrajectory")


def _point_layout(start: int, counts) -> tuple[tuple[int, ...], tuple[int, ...], int, int]:
    """Offsets from a JointTrajectoryPoint record's ``start`` (4-aligned) for the given sizes.

    Returns (offsets of the 4 counts, offsets of the 4 float64 arrays, offset of time_from_start, record
    length in bytes) for ``counts`` = sizes of positions, velocities, accelerations, effort.
    """
    off, count_at, data_at = start, [], []
    for n in counts:
        off = _align(off, 4)
        count_at.append(off - start)
        off += 4
        if n:
            off = _align(off, 8)
        data_at.append(off - start)
        off += 8 * n
    off = _align(off, 4)
    return tuple(count_at), tuple(data_at), off - start, off + 8 - start


def _point_counts(body, start: int, e: str, what: str) -> tuple[int, int, int, int]:
    """Sizes of the four float64 sequences of the record at ``start``, bounds checked."""
    off, counts = start, []
    for _ in range(4):
        n, off = _u32(body, off, e, what)
        if n:
            off = _align(off, 8)
        if n > (len(body) - off) // 8:
            raise MessageError(f"garbled {what} bytes: a sequence of {n} doubles cannot fit")
        off += 8 * n
        counts.append(n)
    return tuple(counts)


def _trajectory_head(body, e: str, what: str):
    """(stamp, frame_id, joint_names, number of points, offset of the first point)."""
    _need(body, 8, what)
    stamp = struct.unpack_from(e + "iI", body, 0)
    frame_id, off = _string(body, 8, e, what)
    k, off = _u32(body, off, e, what)
    if k > (len(body) - off) // 4:
        raise MessageError(f"garbled {what} bytes: {k} joint names cannot fit")
    names = []
    for _ in range(k):
        name, off = _string(body, off, e, what)
        names.append(name)
    t, off = _u32(body, off, e, what)
    if t > (len(body) - off) // _POINT_MIN:
        raise MessageError(f"garbled {what} bytes: {t} points cannot fit")
    return tuple(stamp), frame_id, tuple(names), t, off


def _trajectory_points(body, e: str, what: str, head) -> TrajectoryArrays:
    """Decode the points with strided views; _Irregular unless all points have the same sizes."""
    stamp, frame_id, names, t, s0 = head
    f8, i4, u4 = np.dtype(e + "f8"), np.dtype(e + "i4"), np.dtype(e + "u4")
    if t == 0:
        return TrajectoryArrays(stamp, frame_id, names, np.empty(0), np.empty((0, 4), np.int64), np.empty(0),
                                np.empty(0), np.empty(0), np.empty(0), np.empty(0, np.int64))
    counts = _point_counts(body, s0, e, what)
    layout0 = _point_layout(s0, counts)
    s1 = s0 + layout0[3]
    layout1 = _point_layout(s1, counts)
    stride = layout1[3]
    if s1 + (t - 1) * stride > len(body) or stride % 8:       # not this layout (or truncated)
        raise _Irregular
    groups = [(s0, 1, layout0)] + ([(s1, t - 1, layout1)] if t > 1 else [])
    for j in range(4):
        if t > 1 and not (_strided(body, s1 + layout1[0][j], t - 1, stride, u4) == counts[j]).all():
            raise _Irregular

    def column(j: int) -> np.ndarray:
        return np.concatenate([_strided(body, s + lay[1][j], m, stride, f8, counts[j]).reshape(-1)
                               for s, m, lay in groups])

    sec = np.concatenate([_strided(body, s + lay[2], m, stride, i4) for s, m, lay in groups])
    nanosec = np.concatenate([_strided(body, s + lay[2] + 4, m, stride, u4) for s, m, lay in groups])
    return TrajectoryArrays(stamp, frame_id, names, sec + nanosec * 1e-9,
                            np.broadcast_to(np.array(counts, np.int64), (t, 4)), column(0), column(1), column(2),
                            column(3), sec.astype(np.int64) * 1_000_000_000 + nanosec.astype(np.int64))


def decode_trajectory_arrays(data, max_points: int | None = None) -> TrajectoryArrays:
    """Decode serialized trajectory_msgs/JointTrajectory bytes into :class:`TrajectoryArrays` (no checks).

    Raises MessageError for garbled or truncated bytes, and for more than ``max_points`` points (checked
    before any point is decoded; None for no limit).
    """
    what = "trajectory_msgs/JointTrajectory"
    e, body = _body(data, what)
    try:
        with _garbled(what):
            head = _trajectory_head(body, e, what)
            if max_points is not None and head[3] > max_points:
                raise MessageError(f"trajectory has {head[3]} points, more than max_waypoints = {max_points}")
            return _trajectory_points(body, e, what, head)
    except _Irregular:
        pass
    with _garbled(what):
        _trajectory_extent(body, e, what)
    return joint_trajectory_arrays(_rclpy_trajectory(data))


def _trajectory_extent(body, e: str, what: str) -> int:
    """End of a JointTrajectory's content, walking every point (bounds checked); see :func:`_path_extent`."""
    *_, t, off = _trajectory_head(body, e, what)
    for _ in range(t):
        off += _point_layout(off, _point_counts(body, off, e, what))[3]
        _need(body, off, what)
    return off


def decode_joint_trajectory(data, joint_names, lower, upper, max_points: int | None = None) -> TrajectoryCommand:
    """Decode and check serialized JointTrajectory bytes: exactly the checks of ``trajectory_arrays``.

    Parameters
    ----------
    data : bytes
        CDR bytes from a ``raw=True`` subscription.
    joint_names : sequence of K str, our joint order.
    lower, upper : array_like, shape (K,)
        Joint limits, m or rad.
    max_points : most points accepted (checked before any point is decoded); None for no limit.

    Returns
    -------
    TrajectoryCommand
        stamp_s, times (T,), positions (T, K), velocities (T, K) with NaN rows where absent.

    Raises
    ------
    MessageError
        Garbled bytes, or any reason of :func:`~prrr_planner.nodes.conversions.check_trajectory`.
    """
    what = "trajectory_msgs/JointTrajectory"
    e, body = _body(data, what)
    try:
        with _garbled(what):
            head = _trajectory_head(body, e, what)
            check_trajectory_head(head[2], head[3], joint_names, max_points)
            ta = _trajectory_points(body, e, what, head)
    except _Irregular:
        ta = None
    if ta is not None:
        return check_trajectory(ta, joint_names, lower, upper, max_points)
    with _garbled(what):
        _trajectory_extent(body, e, what)
    return trajectory_arrays(_rclpy_trajectory(data), joint_names, lower, upper, max_points)


def encode_joint_trajectory(joint_names, times, positions, velocities, frame_id: str, stamp=(0, 0),
                            accelerations=None) -> bytes:
    """Serialized trajectory_msgs/JointTrajectory (little-endian CDR), built with numpy.

    Parameters
    ----------
    joint_names : sequence of K str.
    times : array_like, shape (T,)
        time_from_start, s (exact: see :func:`~prrr_planner.nodes.conversions.duration`).
    positions : array_like, shape (T, K)
    velocities : array_like, shape (T, K), or None for none.
    frame_id : header frame.
    stamp : builtin_interfaces/Time, (sec, nanosec) or None; (0, 0) = start on receipt.
    accelerations : array_like, shape (T, K), or None for none (with velocities: the controller runs quintics).

    Returns
    -------
    bytes
        For ``Publisher.publish``; effort empty.
    """
    names = list(joint_names)
    k = len(names)
    t_sec, t_ns = duration_parts(np.asarray(times, dtype=np.float64).reshape(-1))
    t = len(t_sec)
    pos = np.asarray(positions, dtype=np.float64)
    vel = None if velocities is None else np.asarray(velocities, dtype=np.float64)
    acc = None if accelerations is None else np.asarray(accelerations, dtype=np.float64)
    for label, a in (("positions", pos), ("velocities", vel), ("accelerations", acc)):
        if a is not None and a.shape != (t, k) and not (t == 0 and a.size == 0):
            raise ValueError(f"{label} must have shape (T, K) = ({t}, {k}); got {a.shape}")
    pos = pos.reshape(t, k)
    vel = None if vel is None else vel.reshape(t, k)
    acc = None if acc is None else acc.reshape(t, k)
    counts = (k, 0 if vel is None else k, 0 if acc is None else k, 0)
    head = _Blocks()
    head.stamp(*stamp_parts(stamp))
    head.string(frame_id)
    head.strings(names)
    head.u32(t)
    s0 = head.size
    layout0 = _point_layout(s0, counts)
    s1 = s0 + layout0[3]
    layout1 = _point_layout(s1, counts)
    stride = layout1[3]
    body = np.zeros(s0 if t == 0 else s1 + (t - 1) * stride, dtype=np.uint8)
    body[:s0] = np.frombuffer(head.join(), np.uint8)
    for start, rows, lay in ((s0, slice(0, 1), layout0), (s1, slice(1, None), layout1)):
        m = len(pos[rows])
        if m == 0:
            continue
        for j, n in enumerate(counts):
            _strided(body, start + lay[0][j], m, stride, "<u4")[:] = n
        _strided(body, start + lay[1][0], m, stride, "<f8", k)[:] = pos[rows]
        if vel is not None:
            _strided(body, start + lay[1][1], m, stride, "<f8", k)[:] = vel[rows]
        if acc is not None:
            _strided(body, start + lay[1][2], m, stride, "<f8", k)[:] = acc[rows]
        _strided(body, start + lay[2], m, stride, "<i4")[:] = t_sec[rows]
        _strided(body, start + lay[2] + 4, m, stride, "<u4")[:] = t_ns[rows]
    return ENCAPSULATION + body.tobytes()


def encode_joint_state(names, position, velocity, frame_id: str, stamp, effort=None) -> bytes:
    """Serialized sensor_msgs/JointState (little-endian CDR).

    Parameters
    ----------
    names : sequence of K str.
    position : array_like, shape (K,) (m or rad).
    velocity : array_like, shape (K,) or (0,), or None for none (m/s or rad/s).
    frame_id : header frame.
    stamp : builtin_interfaces/Time or (sec, nanosec).
    effort : array_like, shape (K,) or (0,), or None for none (N or N m).
    """
    b = _Blocks()
    b.stamp(*stamp_parts(stamp))
    b.string(frame_id)
    b.strings(list(names))
    b.doubles(position)
    b.doubles(() if velocity is None else velocity)
    b.doubles(() if effort is None else effort)
    return ENCAPSULATION + b.join()
