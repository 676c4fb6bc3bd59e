"""sensor_msgs/JointState from CDR bytes: what the planner reads of the joint states, decoded on demand.

:class:`JointStateDecoder` reads a stream of one robot's joint states at the offsets of the first (their
frame_id and names do not change), without parsing the names again; :meth:`JointStateDecoder.numbers`
gives the numbers as Python floats, for a reader that picks six of them (no numpy for so few).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from prrr_planner.nodes.cdr.base import _align, _body, _garbled, _need, _skip_string, _string, _u32

_WHAT = "JointState"
KEPT_LAYOUTS = 4              # layouts a JointStateDecoder knows (another publisher does not evict the robot's)


@dataclass(frozen=True, eq=False)
class JointStateArrays:
    """A decoded joint state.

    Attributes
    ----------
    stamp_ns : header stamp, ns.
    names : K joint names.
    position : (K,) or shorter/longer if the sender gave another count.
    velocity : (V,) as given (V = 0 when it gives none).
    """

    stamp_ns: int
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray


def _doubles(body, off: int, e: str) -> tuple[np.ndarray, int]:
    n, off = _u32(body, off, e, _WHAT)
    if n == 0:
        return np.empty(0), off
    off = _align(off, 8)
    _need(body, off + 8 * n, _WHAT)
    return np.frombuffer(body, np.dtype(e + "f8"), n, off).astype(np.float64), off + 8 * n


def _decode(data) -> tuple[JointStateArrays, int]:
    """(the decoded joint state, the body offset just after its last name)."""
    e, body = _body(data, _WHAT)
    with _garbled(_WHAT):
        _need(body, 8, _WHAT)
        sec, nanosec = struct.unpack_from(e + "iI", body, 0)
        off = _skip_string(body, 8, e, _WHAT)
        count, off = _u32(body, off, e, _WHAT)
        _need(body, off + 4 * count, _WHAT)          # every name takes at least its length field
        names = []
        for _ in range(count):
            name, off = _string(body, off, e, _WHAT)
            names.append(name)
        names_end = off
        position, off = _doubles(body, off, e)
        velocity, off = _doubles(body, off, e)
        return JointStateArrays(int(sec) * 1_000_000_000 + int(nanosec), tuple(names), position, velocity), names_end


def decode_joint_state(data) -> JointStateArrays:
    """Decode serialized sensor_msgs/JointState bytes (efforts are not read).

    Raises
    ------
    MessageError
        Garbled or truncated bytes.
    """
    return _decode(data)[0]


class JointStateNumbers(NamedTuple):
    """:class:`JointStateArrays` with the numbers as Python floats: what a reader that picks joints takes.

    stamp_ns : header stamp, ns. names : K joint names. position : (K,) as given, m or rad.
    velocity : (V,) as given, m/s or rad/s (V = 0 when the sender gives none).
    """

    stamp_ns: int
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]


class _Layout(NamedTuple):
    head: bytes                  # the byte order (2 bytes), then the body from the frame_id to the last name
    names: tuple[str, ...]
    names_end: int               # body offset of the position sequence's length
    e: str                       # struct byte order
    record: struct.Struct        # from the body's start: sec, nanosec, the counts and values of both sequences
    counts: tuple[int, int]      # the position and velocity counts ``record`` reads


def _record(e: str, names_end: int, positions: int, velocities: int) -> struct.Struct:
    """The stamp and the two float64 sequences after the names, with their CDR padding, as one struct.

    Read from the body's first byte: the stamp (int32, uint32), the frame_id and names skipped up to
    ``names_end``, then each sequence's count (uint32, 4-aligned) and values (float64, 8-aligned).
    """
    fmt, off = f"{e}iI{names_end - 8}x", names_end
    for n in (positions, velocities):
        a = _align(off, 4)
        fmt, off = fmt + f"{a - off}xI", a + 4
        if n:
            a = _align(off, 8)
            fmt, off = fmt + f"{a - off}x{n}d", a + 8 * n
    return struct.Struct(fmt)


class JointStateDecoder:
    """:func:`decode_joint_state` that reads a message laid out as the last one it decoded at that one's offsets.

    A robot's joint states all carry the same frame_id, joint names and counts, so their bytes agree
    from the frame_id to the last name: a message whose bytes there (and byte order) are those of the
    last one decoded in full parses to the same names and offsets, and only its stamp and numbers are
    read (one struct for the stamp and both sequences while the counts are the same). Any other
    message is decoded in full and its layout kept (the :data:`KEPT_LAYOUTS` most recently used). The
    same result as :func:`decode_joint_state`, the same MessageError for garbled bytes. Thread-safe
    (the layouts are replaced whole).
    """

    def __init__(self):
        self._layouts: tuple[_Layout, ...] = ()      # at most KEPT_LAYOUTS, the most recently used first

    def __call__(self, data) -> JointStateArrays:
        msg = self.numbers(data)
        return JointStateArrays(msg.stamp_ns, msg.names, np.array(msg.position, dtype=np.float64),
                                np.array(msg.velocity, dtype=np.float64))

    def numbers(self, data) -> JointStateNumbers:
        """The decoded joint state with its numbers as tuples of floats (no numpy: a handful of them)."""
        layouts = self._layouts
        for i, layout in enumerate(layouts):
            if bytes(data[:2]) + bytes(data[12:4 + layout.names_end]) == layout.head:
                if i:                               # the most recently used first: the robot's stays
                    self._layouts = (layout, *layouts[:i], *layouts[i + 1:])
                return self._known(data, layout)
        msg, names_end = _decode(data)
        e = _body(data, _WHAT)[0]
        counts = (len(msg.position), len(msg.velocity))
        layout = _Layout(bytes(data[:2]) + bytes(data[12:4 + names_end]), msg.names, names_end, e,
                         _record(e, names_end, *counts), counts)
        self._layouts = (layout, *self._layouts[:KEPT_LAYOUTS - 1])
        return JointStateNumbers(msg.stamp_ns, msg.names, tuple(msg.position.tolist()), tuple(msg.velocity.tolist()))

    @staticmethod
    def _known(data, layout: _Layout) -> JointStateNumbers:
        """A message with the names and offsets of ``layout``: its stamp, positions and velocities."""
        n, m = layout.counts
        try:
            values = layout.record.unpack_from(data, 4)
        except struct.error:                      # shorter than the numbers of the layout: read them one by one
            values = None
        if values is not None and values[2] == n and values[n + 3] == m:
            sec, nanosec = values[0], values[1]
            position, velocity = values[3:n + 3], values[n + 4:]
        else:                                     # other counts (or truncated): the general reads
            e, body = layout.e, memoryview(data)[4:]
            with _garbled(_WHAT):
                sec, nanosec = struct.unpack_from(e + "iI", body, 0)
                pos, off = _doubles(body, layout.names_end, e)
                vel, _ = _doubles(body, off, e)
            position, velocity = tuple(pos.tolist()), tuple(vel.tolist())
        return JointStateNumbers(int(sec) * 1_000_000_000 + int(nanosec), layout.names, position, velocity)
