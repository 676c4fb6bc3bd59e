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

from prrr_planner.nodes.cdr.base import ENCAPSULATION, header_stamp, restamp
from prrr_planner.nodes.cdr.joint_state import JointStateArrays, decode_joint_state
from prrr_planner.nodes.cdr.path import decode_path, encode_path, encode_pose_stamped
from prrr_planner.nodes.cdr.trajectory import (
    decode_joint_trajectory,
    decode_trajectory_arrays,
    encode_joint_state,
    encode_joint_trajectory,
)

__all__ = ["ENCAPSULATION", "JointStateArrays", "decode_joint_state", "decode_joint_trajectory", "decode_path",
           "decode_trajectory_arrays", "encode_joint_state", "encode_joint_trajectory", "encode_path",
           "encode_pose_stamped", "header_stamp", "restamp"]
