"""The controller node in-process (real rclpy, no DDS peers): its cycle driven by the test, and the robot markers."""

from __future__ import annotations

import threading
import time
import weakref

import numpy as np
import pytest
from conftest import ROBOT_YAML

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from rclpy.context import Context  # noqa: E402

from prrr_planner.core.execution.assembly_monitor import FK_FAILED  # noqa: E402
from prrr_planner.core.kinematics.robot import Robot  # noqa: E402
from prrr_planner.nodes.cdr import encode_joint_trajectory  # noqa: E402
from prrr_planner.nodes.common import stamp_key_of  # noqa: E402
from prrr_planner.nodes.controller_node import ControllerNode  # noqa: E402
from prrr_planner.nodes.jtc_messages import decode_jtc_message  # noqa: E402
from prrr_planner.nodes.markers import robot_markers  # noqa: E402
from prrr_planner.nodes.trajectory_inbox import Received  # noqa: E402

ROBOT = Robot.from_yaml(ROBOT_YAML)


@pytest.fixture
def controller(domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(domain_id))
    node = ControllerNode(context=ctx)
    node._stop.set()                       # the test drives the cycles itself
    node._ticker.join()
    reports = []
    node.diagnostics.report = lambda what, level, message, values: reports.append((level, message, values))
    try:
        yield node, reports
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def hand_over(node, data: bytes, receipt_ns: int) -> None:
    """What the decoder thread does with a message that reached the controller."""
    node.inbox._waiting.append(Received(receipt_ns, decode_jtc_message(data), stamp_key_of(data)))


def cycle(node, t_ns: int) -> None:
    node._now_ns = lambda: t_ns
    node._tick()


def test_a_platform_that_cannot_be_followed_is_an_error_and_the_next_trajectory_runs(controller):
    """JTC moves the joints where no linkage closes (it does not check kinematics): reported, not hidden."""
    node, reports = controller
    home = node.hardware.positions.copy()
    far = home.copy()
    far[0] = 3.0                                                 # beyond any reach of chain 1
    t = node.loop.time_ns + 10_000_000
    hand_over(node, encode_joint_trajectory(ROBOT.config.joint_names, [0.1], far[None], None, "f"), t)
    for k in range(30):
        cycle(node, t + k * 10_000_000)
    levels = [(level, message) for level, message, _ in reports]
    assert levels[0][0] == "ok" and levels[0][1].startswith("accepted")
    failed = [m for level, m in levels if level == "error"]
    assert failed == [FK_FAILED], levels                         # once, not every cycle
    assert node.state == "error" and node.reason == FK_FAILED
    np.testing.assert_array_equal(node.hardware.positions, far)  # JTC executed it all the same
    assert node.pose.tolist() != [0.0, 0.0, 0.0]
    t += 30 * 10_000_000
    hand_over(node, encode_joint_trajectory(ROBOT.config.joint_names, [0.3], home[None], None, "f"), t)
    for k in range(40):
        cycle(node, t + k * 10_000_000)
    messages = [m for _, m, _ in reports]
    # The way back crosses the same unreachable joints: reported again (once), done at home.
    assert messages[3:] == [messages[0], FK_FAILED, "trajectory done"], messages
    np.testing.assert_array_equal(node.hardware.positions, home)
    np.testing.assert_allclose(node.pose, ROBOT.config.home_pose, atol=1e-12)
    assert node.state == "error"                                 # until a trajectory runs cleanly
    t += 40 * 10_000_000
    hand_over(node, encode_joint_trajectory(ROBOT.config.joint_names, [0.2], (home + 1e-3)[None], None, "f"), t)
    for k in range(30):
        cycle(node, t + k * 10_000_000)
    assert [m for _, m, _ in reports][6:] == [messages[0], "trajectory done"] and node.state == "done"


def test_robot_markers_are_the_kinematics(controller):
    pose = np.array([0.62, 0.47, 0.15])
    lam = np.array([0.05, 0.1, -0.05])
    theta = ROBOT.inverse_kinematics(pose[None], lam).theta[0]
    joints = np.r_[lam, theta]
    arr = robot_markers(ROBOT, pose, joints, "prrr_base", controller[0].get_clock().now().to_msg())
    assert all(m.header.frame_id == "prrr_base" for m in arr.markers)
    assert len({(m.ns, m.id) for m in arr.markers}) == len(arr.markers)
    cfg = ROBOT.config
    c, s = np.cos(pose[2]), np.sin(pose[2])
    platform = pose[:2] + cfg.platform_joints @ np.array([[c, s], [-s, c]])
    for i in range(3):
        chain = next(m for m in arr.markers if m.ns == "chains" and m.id == i)
        g, m_, p = (np.array([pt.x, pt.y]) for pt in chain.points)
        np.testing.assert_allclose(g, cfg.base_joints[i] + lam[i] * cfg.rail_directions[i], atol=1e-12)
        np.testing.assert_allclose(m_, g + cfg.link1[i] * np.array([np.cos(theta[i]), np.sin(theta[i])]), atol=1e-12)
        np.testing.assert_allclose(p, platform[i], atol=1e-12)
        assert np.linalg.norm(p - m_) == pytest.approx(cfg.link2[i], abs=1e-9)     # the loop closes
    tri = next(m for m in arr.markers if m.ns == "platform")
    np.testing.assert_allclose([[q.x, q.y] for q in tri.points], np.vstack([platform, platform[:1]]), atol=1e-12)
    colours = {(m.color.r, m.color.g, m.color.b) for m in arr.markers if m.ns == "chains"}
    assert len(colours) == 3                                     # one colour per chain


def test_a_replaced_or_refused_trajectory_is_freed_on_the_decoder_thread(controller):
    """Freeing a long message holds the GIL: the tick retires it, the decoder thread frees it a slice at a time."""
    node, reports = controller
    home = node.hardware.positions.copy()
    names = ROBOT.config.joint_names
    t = node.loop.time_ns + 10_000_000
    first = encode_joint_trajectory(names, 0.01 * np.arange(1, 3001), home + np.zeros((3000, 6)), None, "f")
    late = encode_joint_trajectory(names, [0.1], home[None], None, "f", stamp=(1, 0))     # ends in the past
    second = encode_joint_trajectory(names, [0.1], (home + 1e-3)[None], None, "f")
    freed = {}

    def watch(name: str, obj) -> None:
        weakref.finalize(obj, lambda: freed.setdefault(name, threading.current_thread().name))

    hand_over(node, first, t)
    watch("first", node.inbox._waiting[-1].msg.points[-1])
    hand_over(node, late, t + 10_000_000)
    watch("late", node.inbox._waiting[-1].msg)
    for k in range(3):
        cycle(node, t + k * 10_000_000)
    assert node.running is not None and len(node.running.msg.points) == 3000
    hand_over(node, second, t + 30_000_000)
    for k in range(3, 6):
        cycle(node, t + k * 10_000_000)
    assert len(node.running.msg.points) == 1                       # the first one replaced
    deadline = time.monotonic() + 10.0
    while len(freed) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert freed == {"first": "prrr_controller_decoder", "late": "prrr_controller_decoder"}, freed
    assert [level for level, message, _ in reports if "refused" in message] == ["error"]
