"""LatestPose against what it gave before 428a4da: rclpy's own deserialization of the PoseStamped bytes.

428a4da replaced ``deserialize_message(data, PoseStamped)`` by a hand-made read of the bytes and claims
the same poses. rclpy (Fast-CDR) reads a string by its length and does not require the NUL at its end;
the new reader refuses such a frame_id, so a pose that was used before is now dropped (no pose: the
planner assembles the robot's state from its last hold pose instead of the one the controller reports).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message, serialize_message

from prrr_planner.nodes.conversions import yaw_from_quaternion
from prrr_planner.nodes.on_demand import LatestPose


class _Handle:
    """rclpy's subscription handle as ``on_demand.taker`` uses it: one waiting message, then none."""

    def __init__(self, data: bytes):
        self._waiting = [data]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        return (self._waiting.pop(), {"received_timestamp": 0}) if self._waiting else None


class _Subscription:
    msg_type = PoseStamped

    def __init__(self, data: bytes):
        self.handle = _Handle(data)


def _rclpy_pose(data: bytes):
    """LatestPose before 428a4da (59ff3b7:prrr_planner/nodes/on_demand.py)."""
    try:
        msg = deserialize_message(data, PoseStamped)
    except Exception:
        return None
    pose = np.array([msg.pose.position.x, msg.pose.position.y, yaw_from_quaternion(msg.pose.orientation)])
    return pose if np.all(np.isfinite(pose)) else None


def test_a_frame_id_without_its_nul_gives_the_pose_rclpy_reads():
    msg = PoseStamped()
    msg.header.frame_id = "map"
    msg.pose.position.x, msg.pose.position.y = 0.6, 0.45
    msg.pose.orientation.z, msg.pose.orientation.w = 0.14943813247359922, 0.9887710779360422   # yaw 0.3
    data = bytearray(serialize_message(msg))
    # body: stamp (8), frame_id length 4 at body offset 8, then "map\0" at 12..16; the NUL is data[4 + 15].
    assert bytes(data[16:20]) == b"map\0"
    data[19] = ord("s")                        # "maps", length 4, no NUL: another writer's CDR string
    data = bytes(data)
    expected = _rclpy_pose(data)
    assert expected is not None                # rclpy reads it (and so did LatestPose)
    got = LatestPose(_Subscription(data))()
    assert got is not None, "the pose rclpy deserializes is dropped"
    assert got.tobytes() == expected.tobytes()
