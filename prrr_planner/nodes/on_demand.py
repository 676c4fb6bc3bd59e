"""Subscriptions no executor serves: their messages wait in the history until the node takes them.

A 100 Hz stream that a node needs only now and then (the planner reads joint states when a path comes)
costs a Python callback per message through an executor, most of a robot's idle CPU. A subscription in an
:class:`OnDemand` callback group is never put in the executor's wait set; DDS keeps its newest messages
(KEEP_LAST, the QoS depth) and :func:`taker` takes them, with their arrival time, when asked. The take is
rclpy's own (``Subscription.handle.take_message``, what the Jazzy executor calls). :class:`LatestPose` reads
the pose from the CDR bytes (:func:`pose_stamped_xy_yaw`): rclpy's deserialization builds a message object,
a quarter of a millisecond of each path's robot state.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.qos import QoSProfile, ReliabilityPolicy

from prrr_planner.nodes.cdr.base import _align, _body, _garbled, _need, _skip_string
from prrr_planner.nodes.conversions import MessageError, yaw_from_quaternion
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


class _Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


def pose_stamped_xy_yaw(data) -> np.ndarray:
    """(3,) x [m], y [m], yaw [rad] of serialized geometry_msgs/PoseStamped bytes (stamp and frame_id not kept).

    The header (stamp, frame_id), then position x, y, z and orientation x, y, z, w: seven float64 from
    the next multiple of 8. Raises MessageError for garbled or truncated bytes.
    """
    what = "PoseStamped"
    e, body = _body(data, what)
    with _garbled(what):
        _need(body, 8, what)
        off = _align(_skip_string(body, 8, e, what), 8)    # frame_id not kept: no NUL needed, as in rclpy
        _need(body, off + 56, what)
        x, y, _z, qx, qy, qz, qw = struct.unpack_from(e + "7d", body, off)
    return np.array([x, y, yaw_from_quaternion(_Quaternion(qx, qy, qz, qw))])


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
            pose = pose_stamped_xy_yaw(self._data)
        except MessageError:                      # someone else's garbage on the topic: no pose, not fatal
            return None
        return pose if np.isfinite(pose).all() else None
