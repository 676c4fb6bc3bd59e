"""The CDR primitives every message family shares: the encapsulation header, bounded reads, byte blocks.

Offsets count from the first byte after the 4-byte encapsulation header; every primitive is aligned to
its own size. Readers check bounds and raise :class:`~prrr_planner.nodes.conversions.MessageError`;
the rclpy fallback turns its own failures into the same.
"""

from __future__ import annotations

import struct
from contextlib import contextmanager

import numpy as np

from prrr_planner.nodes.conversions import MessageError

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


def header_stamp(data) -> tuple[int, int] | None:
    """(sec, nanosec) of the std_msgs/Header that starts a serialized message, or None if unreadable.

    For reporting a message refused as garbled or invalid; Path, JointTrajectory and JointState all
    start with their header.
    """
    if len(data) < 12 or bytes(data[:2]) not in _ENDIAN:
        return None
    return struct.unpack_from(_ENDIAN[bytes(data[:2])] + "iI", data, 4)


# -- writing --------------------------------------------------------------------------------------
def restamp(data: bytes, sec: int, nanosec: int) -> bytes:
    """Serialized little-endian bytes of a message that starts with a std_msgs/Header, with another stamp.

    A message published again with only its time changed (joint states and a pose at rest) is not
    encoded again: the stamp is the first field, bytes 4..12 after the encapsulation header's start.
    """
    return data[:4] + struct.pack("<iI", sec, nanosec) + data[12:]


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
