"""Subscriptions no executor serves: their messages wait in the history until the node takes them.

A 100 Hz stream that a node needs only now and then (the planner reads joint states when a path comes)
costs a Python callback per message through an executor, most of a robot's idle CPU. A subscription in an
:class:`OnDemand` callback group is never put in the executor's wait set; DDS keeps its newest messages
(KEEP_LAST, the QoS depth) and :func:`taker` takes them, with their arrival time, when asked. The take is
rclpy's own (``Subscription.handle.take_message``, what the Jazzy executor calls).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from prrr_planner.nodes.conversions import yaw_from_quaternion
from prrr_planner.nodes.joint_state_inbox import KEPT

ON_DEMAND = QoSProfile(depth=KEPT, reliability=ReliabilityPolicy.RELIABLE)   # the joint states' history
LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)         # only the newest matters


class OnDemand(CallbackGroup):
    """A callback group whose entities an executor never waits on or runs."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def unused(_message) -> None:
    """The callback of an on-demand subscription (never called)."""


def taker(subscription):
    """A function returning the next waiting message of ``subscription`` as (bytes, arrival ns), or None.

    The arrival time is the middleware's reception stamp (the system clock, which is the planner's ROS
    clock unless it runs on simulated time). For a ``raw=True`` subscription; None once it is destroyed.
    """
    def take():
        try:
            with subscription.handle:
                got = subscription.handle.take_message(subscription.msg_type, True)
        except InvalidHandle:
            return None
        if got is None:
            return None
        return got[0], int(got[1]["received_timestamp"])

    return take


class LatestPose:
    """The newest ``geometry_msgs/PoseStamped`` of an on-demand raw subscription, as (3,) x, y, yaw when asked."""

    def __init__(self, subscription):
        self._take = taker(subscription)
        self._data: bytes | None = None

    def __call__(self) -> np.ndarray | None:
        """The last reported pose, or None (none yet, garbage from someone else, or not finite)."""
        while (taken := self._take()) is not None:
            self._data = taken[0]
        if self._data is None:
            return None
        try:
            msg = deserialize_message(self._data, PoseStamped)
        except Exception:                         # someone else's garbage on the topic: no pose, not fatal
            return None
        pose = np.array([msg.pose.position.x, msg.pose.position.y, yaw_from_quaternion(msg.pose.orientation)])
        return pose if np.all(np.isfinite(pose)) else None
