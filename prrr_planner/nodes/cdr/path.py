"""nav_msgs/Path as CDR bytes: numpy decode (strided over the pose records) and encode."""

from __future__ import annotations

import struct

import numpy as np

from prrr_planner.nodes.cdr.base import (
    _U1,
    ENCAPSULATION,
    _align,
    _Blocks,
    _body,
    _garbled,
    _Irregular,
    _need,
    _rclpy,
    _skip_string,
    _strided,
    _string,
    _strings,
    _u32,
    _utf8,
)
from prrr_planner.nodes.conversions import MessageError, PathArrays, path_arrays, stamp_parts

_POSE_MIN = 68                                # bytes of the smallest PoseStamped record


def _rclpy_path(data) -> PathArrays:
    from nav_msgs.msg import Path
    return path_arrays(_rclpy(data, Path, "nav_msgs/Path"))


def _pose_data_offset(start: int, length: int) -> int:
    """Offset from a PoseStamped record's start to its 7 doubles (stamp 8, frame_id 4 + length, align 8)."""
    return _align(start + 12 + length, 8) - start


def decode_path(data) -> PathArrays:
    """Decode serialized nav_msgs/Path bytes into :class:`PathArrays` with numpy.

    Parameters
    ----------
    data : bytes
        CDR bytes as a ``raw=True`` subscription delivers them (encapsulation header included).

    Returns
    -------
    PathArrays
        Header stamp and frame, every pose's frame, values (N, 7) = x, y, z, qx, qy, qz, qw (float64).
        Unchecked: give it to :func:`~prrr_planner.nodes.conversions.poses_from_path_arrays`.

    Raises
    ------
    MessageError
        Garbled or truncated bytes.
    """
    what = "nav_msgs/Path"
    e, body = _body(data, what)
    f8, u4 = np.dtype(e + "f8"), np.dtype(e + "u4")
    try:
        with _garbled(what):
            _need(body, 8, what)
            stamp = struct.unpack_from(e + "iI", body, 0)
            frame_id, off = _string(body, 8, e, what)
            n, s0 = _u32(body, off, e, what)
            if n > (len(body) - s0) // _POSE_MIN:
                raise MessageError(f"garbled {what} bytes: {n} poses cannot fit in {len(data)} bytes")
            if n == 0:
                return PathArrays(tuple(stamp), frame_id, (), np.empty((0, 7)))
            out = np.empty((n, 7))
            first, end = _string(body, s0 + 8, e, what)         # pose 0: an alignment of its own
            d0 = _pose_data_offset(s0, end - s0 - 12)
            _need(body, s0 + d0 + 56, what)
            out[0] = np.frombuffer(body, f8, 7, s0 + d0)
            s1 = s0 + d0 + 56                                     # 8-aligned: later poses have one stride
            rest = ()
            if n > 1:
                l1, _ = _u32(body, s1 + 8, e, what)
                d1 = _pose_data_offset(s1, l1)
                stride = d1 + 56
                if s1 + (n - 1) * stride > len(body):             # not this layout (or truncated)
                    raise _Irregular
                if not (_strided(body, s1 + 8, n - 1, stride, u4) == l1).all():
                    raise _Irregular
                rest = _strings(body, s1 + 12, n - 1, stride, l1, what)
                out[1:] = _strided(body, s1 + d1, n - 1, stride, f8, 7)
            return PathArrays(tuple(stamp), frame_id, (first, *rest), out)
    except _Irregular:
        pass
    with _garbled(what):
        _path_extent(body, e, what)
    return _rclpy_path(data)


def _path_extent(body, e: str, what: str) -> int:
    """End of a Path's content, walking every pose (bounds checked) before the rclpy fallback reads it.

    rclpy's deserialize_message does not refuse every truncated message (some come back with the
    missing tail zero-filled), so the fallback only hands it bytes that hold a whole message.
    """
    off = _skip_string(body, 8, e, what)
    n, off = _u32(body, off, e, what)
    for _ in range(n):
        off = _align(_skip_string(body, _align(off, 4) + 8, e, what), 8) + 56
        _need(body, off, what)
    return off


def encode_path(poses, frame_id: str, stamp=(0, 0)) -> bytes:
    """Serialized nav_msgs/Path (little-endian CDR) of poses, every pose in ``frame_id`` with stamp 0.

    Parameters
    ----------
    poses : array_like, shape (N, 3) or (N, 7)
        x [m], y [m], φ [rad] (planar: z = 0, quaternion of the yaw), or x, y, z, qx, qy, qz, qw.
    frame_id : header and pose frame.
    stamp : builtin_interfaces/Time, (sec, nanosec) or None (0).
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.size == 0:
        p = p.reshape(0, 7)
    if p.ndim != 2 or p.shape[1] not in (3, 7):
        raise ValueError(f"poses must have shape (N, 3) or (N, 7); got {p.shape}")
    if p.shape[1] == 3:
        half, z = 0.5 * p[:, 2], np.zeros(len(p))
        with np.errstate(invalid="ignore"):                  # a non-finite yaw gives a NaN quaternion
            p = np.column_stack([p[:, 0], p[:, 1], z, z, z, np.sin(half), np.cos(half)])
    head = _Blocks()
    head.stamp(*stamp_parts(stamp))
    head.string(frame_id)
    head.u32(len(p))
    s0, name = head.size, _utf8(frame_id) + b"\0"
    n, length = len(p), len(name)
    d0 = _pose_data_offset(s0, length)
    s1 = s0 + d0 + 56
    d1 = _pose_data_offset(s1, length)
    stride = d1 + 56
    body = np.zeros(s0 if n == 0 else s1 + (n - 1) * stride, dtype=np.uint8)
    body[:s0] = np.frombuffer(head.join(), np.uint8)
    for start, rows, d in ((s0, p[:1], d0), (s1, p[1:], d1)):
        m = len(rows)
        if m:
            _strided(body, start + 8, m, stride, "<u4")[:] = length
            _strided(body, start + 12, m, stride, _U1, length)[:] = np.frombuffer(name, np.uint8)
            _strided(body, start + d, m, stride, "<f8", 7)[:] = rows
    return ENCAPSULATION + body.tobytes()


def encode_pose_stamped(pose, frame_id: str, stamp=(0, 0)) -> bytes:
    """Serialized geometry_msgs/PoseStamped (little-endian CDR) of a planar pose.

    Parameters
    ----------
    pose : array_like, shape (3,)
        x [m], y [m], φ [rad] (z = 0, the quaternion of the yaw).
    frame_id : header frame.
    stamp : builtin_interfaces/Time, (sec, nanosec) or None (0).
    """
    x, y, phi = (float(v) for v in pose)
    b = _Blocks()
    b.stamp(*stamp_parts(stamp))
    b.string(frame_id)
    b.raw(np.array([x, y, 0.0, 0.0, 0.0, np.sin(0.5 * phi), np.cos(0.5 * phi)], dtype="<f8").tobytes(), 8)
    return ENCAPSULATION + b.join()
