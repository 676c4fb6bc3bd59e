"""Zero-copy message edges: numpy over the CDR bytes of ``raw=True`` subscriptions and ``publish(bytes)``.

The bytes are what rmw hands to a ``create_subscription(..., raw=True)`` callback and what
``Publisher.publish(bytes)`` sends: a 4-byte encapsulation header (``00 01`` little-endian or ``00 00``
big-endian plain CDR, XCDR1, then two option bytes) and the fields in declaration order. Every primitive is
aligned to its own size (4 for int32/uint32 and for string and sequence lengths, 8 for float64) relative to
the first byte after the encapsulation header; a string is a uint32 length counting its NUL, the UTF-8 bytes
and the NUL; a sequence is a uint32 count and its elements (an empty float64 sequence adds no padding).

Records of a sequence of structs have a fixed stride once their variable parts have the same sizes (every
pose's frame_id the same length; every trajectory point the same number of positions, velocities,
accelerations and effort), whatever the first record's alignment: the decoders read the first record with
scalar reads and all the others through strided numpy views, and fall back to
``rclpy.serialization.deserialize_message`` for the layouts they do not handle. Garbled or truncated bytes
raise :class:`~prrr_planner.nodes.conversions.MessageError`, never anything else.
"""

from __future__ import annotations

import struct
from contextlib import contextmanager

import numpy as np

from prrr_planner.nodes.conversions import (
    MessageError,
    PathArrays,
    TrajectoryArrays,
    TrajectoryCommand,
    check_trajectory,
    check_trajectory_head,
    duration_parts,
    joint_trajectory_arrays,
    path_arrays,
    stamp_parts,
    trajectory_arrays,
)

ENCAPSULATION = b"\x00\x01\x00\x00"          # plain CDR (XCDR1), little-endian: what the encoders write
_ENDIAN = {b"\x00\x00": ">", b"\x00\x01": "<"}
_POSE_MIN = 68                                # bytes of the smallest PoseStamped record
_POINT_MIN = 24                               # bytes of the smallest JointTrajectoryPoint record
_U1 = np.dtype(np.uint8)


class _Irregular(Exception):  # noqa: N818 - an internal signal, not an error
    """A valid layout that the strided fast path does not handle: fall back to rclpy."""


# -- reading ----------------------------------------------------------------------------------------
def _align(offset: int, n: int) -> int:
    return (offset + n - 1) & -n


def _body(data, what: str) -> tuple[str, memoryview]:
    """(byte order '<' or '>', the bytes after the encapsulation header) of a serialized message."""
    if len(data) < 4:
        raise MessageError(f"garbled {what} bytes: {len(data)} bytes, shorter than the CDR header")
    e = _ENDIAN.get(bytes(data[:2]))
    if e is None:
        raise MessageError(f"garbled {what} bytes: encapsulation {bytes(data[:2]).hex()} is not plain CDR "
                           "(00 00 or 00 01)")
    return e, memoryview(data)[4:]


def _need(body, end: int, what: str) -> None:
    if end > len(body):
        raise MessageError(f"garbled {what} bytes: truncated (a field ends at byte {end + 4}, the message has "
                           f"{len(body) + 4})")


def _u32(body, off: int, e: str, what: str) -> tuple[int, int]:
    off = _align(off, 4)
    _need(body, off + 4, what)
    return struct.unpack_from(e + "I", body, off)[0], off + 4


def _text(raw: bytes) -> str:
    """A CDR string's bytes (without the NUL) as rclpy reads them: up to the first NUL, bad UTF-8 replaced."""
    return raw.split(b"\0", 1)[0].decode("utf-8", "replace")


def _string(body, off: int, e: str, what: str) -> tuple[str, int]:
    n, off = _u32(body, off, e, what)
    if n == 0:
        return "", off
    _need(body, off + n, what)
    if body[off + n - 1] != 0:
        raise MessageError(f"garbled {what} bytes: a string at byte {off + 4} is not NUL-terminated")
    return _text(bytes(body[off:off + n - 1])), off + n


def _skip_string(body, off: int, e: str, what: str) -> int:
    n, off = _u32(body, off, e, what)
    _need(body, off + n, what)
    return off + n


def _strided(body, start: int, n: int, stride: int, dtype, width: int | None = None) -> np.ndarray:
    """View (n,) or (n, width) of one field in ``n`` records ``stride`` bytes apart from byte ``start``."""
    dtype = np.dtype(dtype)
    if width is None:
        return np.ndarray((n,), dtype, buffer=body, offset=start, strides=(stride,))
    if width == 0 or n == 0:
        return np.empty((n, width), dtype)
    return np.ndarray((n, width), dtype, buffer=body, offset=start, strides=(stride, dtype.itemsize))


def _strings(body, start: int, n: int, stride: int, length: int, what: str) -> tuple[str, ...]:
    """The ``n`` strings of ``length`` bytes (NUL included) at ``start`` + i * ``stride``."""
    if n == 0 or length == 0:
        return ("",) * n
    raw = _strided(body, start, n, stride, _U1, length)
    if raw[:, -1].any():
        raise MessageError(f"garbled {what} bytes: a pose frame_id is not NUL-terminated")
    if (raw == raw[0]).all():
        return (_text(raw[0, :-1].tobytes()),) * n
    return tuple(_text(r[:-1].tobytes()) for r in raw)


@contextmanager
def _garbled(what: str):
    """Turn any failure of a hand-made parse into MessageError (bounds are checked; this is the net)."""
    try:
        yield
    except (MessageError, _Irregular):
        raise
    except (struct.error, ValueError, TypeError, OverflowError, IndexError) as exc:
        raise MessageError(f"garbled {what} bytes ({exc})") from exc


def _rclpy(data, msg_type, what: str):
    """Deserialize with rclpy, the fallback; its failures become MessageError."""
    from rclpy.serialization import deserialize_message
    try:
        return deserialize_message(bytes(data), msg_type)
    except Exception as exc:   # rclpy raises RMWError and others; every failure here is a refused message
        raise MessageError(f"garbled {what} bytes: rclpy cannot deserialize them ({exc})") from exc


def _rclpy_path(data) -> PathArrays:
    from nav_msgs.msg import Path
    return path_arrays(_rclpy(data, Path, "nav_msgs/Path"))


def _rclpy_trajectory(data):
    from trajectory_msgs.msg import JointTrajectory
    return _rclpy(data, JointTrajectory, "trajectory_msgs/JointTrajectory")


def header_stamp(data) -> tuple[int, int] | None:
    """(sec, nanosec) of the std_msgs/Header that starts a serialized message, or None if unreadable.

    For reporting a message refused as garbled or invalid; Path, JointTrajectory and JointState all
    start with their header.
    """
    if len(data) < 12 or bytes(data[:2]) not in _ENDIAN:
        return None
    return struct.unpack_from(_ENDIAN[bytes(data[:2])] + "iI", data, 4)


# -- nav_msgs/Path ----------------------------------------------------------------------------------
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


# -- trajectory_msgs/JointTrajectory ------------------------------------------------------------------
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
                                np.empty(0))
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
                            np.broadcast_to(np.array(counts, np.int64), (t, 4)), column(0), column(1))


def decode_trajectory_arrays(data) -> TrajectoryArrays:
    """Decode serialized trajectory_msgs/JointTrajectory bytes into :class:`TrajectoryArrays` (no checks).

    Raises MessageError for garbled or truncated bytes.
    """
    what = "trajectory_msgs/JointTrajectory"
    e, body = _body(data, what)
    try:
        with _garbled(what):
            return _trajectory_points(body, e, what, _trajectory_head(body, e, what))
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


# -- writing --------------------------------------------------------------------------------------
def _utf8(text: str) -> bytes:
    """A str as a CDR string's bytes: UTF-8, cut at the first NUL (as rclpy serializes it)."""
    return str(text).encode("utf-8").split(b"\0", 1)[0]


class _Blocks:
    """Little-endian CDR body under construction: byte blocks and the running size (for alignment)."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0

    def raw(self, block: bytes, align: int = 1) -> None:
        pad = -self.size % align
        if pad:
            self.parts.append(bytes(pad))
        self.parts.append(block)
        self.size += pad + len(block)

    def u32(self, value: int) -> None:
        self.raw(struct.pack("<I", value), 4)

    def stamp(self, sec: int, nanosec: int) -> None:
        self.raw(struct.pack("<iI", sec, nanosec), 4)

    def string(self, text: str) -> None:
        b = _utf8(text) + b"\0"
        self.raw(struct.pack("<I", len(b)) + b, 4)

    def strings(self, texts) -> None:
        self.u32(len(texts))
        for t in texts:
            self.string(t)

    def doubles(self, values) -> None:
        a = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
        self.u32(len(a))
        if len(a):
            self.raw(a.tobytes(), 8)

    def join(self) -> bytes:
        return b"".join(self.parts)


def encode_joint_trajectory(joint_names, times, positions, velocities, frame_id: str, stamp=(0, 0)) -> bytes:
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

    Returns
    -------
    bytes
        For ``Publisher.publish``; accelerations and effort empty.
    """
    names = list(joint_names)
    k = len(names)
    t_sec, t_ns = duration_parts(np.asarray(times, dtype=np.float64).reshape(-1))
    t = len(t_sec)
    pos = np.asarray(positions, dtype=np.float64)
    vel = None if velocities is None else np.asarray(velocities, dtype=np.float64)
    for label, a in (("positions", pos), ("velocities", vel)):
        if a is not None and a.shape != (t, k) and not (t == 0 and a.size == 0):
            raise ValueError(f"{label} must have shape (T, K) = ({t}, {k}); got {a.shape}")
    pos = pos.reshape(t, k)
    vel = None if vel is None else vel.reshape(t, k)
    counts = (k, 0 if vel is None else k, 0, 0)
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
        _strided(body, start + lay[2], m, stride, "<i4")[:] = t_sec[rows]
        _strided(body, start + lay[2] + 4, m, stride, "<u4")[:] = t_ns[rows]
    return ENCAPSULATION + body.tobytes()


def encode_joint_state(names, position, velocity, frame_id: str, stamp) -> bytes:
    """Serialized sensor_msgs/JointState (little-endian CDR), effort empty.

    Parameters
    ----------
    names : sequence of K str.
    position : array_like, shape (K,) (m or rad).
    velocity : array_like, shape (K,) or (0,), or None for none (m/s or rad/s).
    frame_id : header frame.
    stamp : builtin_interfaces/Time or (sec, nanosec).
    """
    b = _Blocks()
    b.stamp(*stamp_parts(stamp))
    b.string(frame_id)
    b.strings(list(names))
    b.doubles(position)
    b.doubles(() if velocity is None else velocity)
    b.u32(0)
    return ENCAPSULATION + b.join()
