"""sensor_msgs/JointState from CDR bytes: what the planner reads of the joint states, decoded on demand."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from prrr_planner.nodes.cdr.base import _align, _body, _garbled, _need, _skip_string, _string, _u32

_WHAT = "JointState"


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


def decode_joint_state(data) -> JointStateArrays:
    """Decode serialized sensor_msgs/JointState bytes (efforts are not read).

    Raises
    ------
    MessageError
        Garbled or truncated bytes.
    """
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
        position, off = _doubles(body, off, e)
        velocity, off = _doubles(body, off, e)
        return JointStateArrays(int(sec) * 1_000_000_000 + int(nanosec), tuple(names), position, velocity)
