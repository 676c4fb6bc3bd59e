"""Subscriptions no executor serves: their messages wait in the history until the node takes them.

A 100 Hz stream that a node needs only now and then (the planner reads joint states when a path comes)
costs a Python callback per message through an executor, most of a robot's idle CPU. A subscription in an
:class:`OnDemand` callback group is never put in the executor's wait set; DDS keeps its newest messages
(KEEP_LAST, the QoS depth) and :func:`taker` takes them, with their arrival time, when asked. The take is
rclpy's own (``Subscription.handle.take_message``, what the Jazzy executor calls).
"""

from __future__ import annotations

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.qos import QoSProfile, ReliabilityPolicy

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
