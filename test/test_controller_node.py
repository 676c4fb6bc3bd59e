"""The controller node in-process (real rclpy, no DDS peers): execution failures and the robot markers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from rclpy.context import Context  # noqa: E402

from prrr_planner.core.execution.trajectory import JointTrajectory  # noqa: E402
from prrr_planner.core.kinematics.robot import Robot  # noqa: E402
from prrr_planner.nodes.cdr import encode_joint_trajectory  # noqa: E402
from prrr_planner.nodes.controller_node import ControllerNode  # noqa: E402
from prrr_planner.nodes.markers import robot_markers  # noqa: E402

ROBOT = Robot.from_yaml(ROBOT_YAML)


@pytest.fixture
def controller():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=0)
    node = ControllerNode(context=ctx)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def elbow_flipped(joints, pose):
    cfg = ROBOT.config
    p = ROBOT.platform_joints(pose)
    d = np.array([p.px[0, 0], p.py[0, 0]]) - (cfg.base_joints[0] + joints[0] * cfg.rail_directions[0])
    out = joints.copy()
    out[3] = 2 * np.arctan2(d[1], d[0]) - joints[3]
    return out


def test_a_failure_during_execution_holds_the_last_assembled_state(controller):
    """Bypassing validation, a motion that cannot be assembled is executed: the robot holds, no jam."""
    sim = controller.sim
    here, pose = sim.joints.copy(), sim.pose.copy()
    flip = JointTrajectory(np.array([0.0, 1.0]), np.vstack([here, elbow_flipped(here, pose)]), np.zeros((2, 6)),
                           poses=np.vstack([pose, pose]))
    now = controller.get_clock().now().nanoseconds
    with sim.lock:
        sim.timeline.switch(now - 500_000_000, flip)              # half-way through the flip
    controller._tick()
    assert sim.state == "error" and "holding the last pose" in sim.reason
    np.testing.assert_array_equal(sim.joints, here)              # the last assembled state
    np.testing.assert_array_equal(sim.pose, pose)
    assert sim.timeline.segments == ()
    for _ in range(3):                                           # and it stays there
        controller._tick()
        np.testing.assert_array_equal(sim.joints, here)
    # The next valid trajectory starts from the held state: accepted and executed.
    target = here + np.r_[0.004, 0.0, 0.0, 0.0, 0.0, 0.0]
    controller._accept(encode_joint_trajectory(ROBOT.config.joint_names, [0.0, 0.2], [here, target], None,
                                               "prrr_base"))
    assert sim.accepted == 1 and len(sim.timeline.segments) == 1
    start = sim.timeline.segments[0].start_ns
    with sim.lock:
        sample = sim.timeline.sample(start + 300_000_000)
    np.testing.assert_array_equal(sample.positions, target)


def test_robot_markers_are_the_kinematics(controller):
    pose = np.array([0.62, 0.47, 0.15])
    lam = np.array([0.05, 0.1, -0.05])
    theta = ROBOT.inverse_kinematics(pose[None], lam).theta[0]
    joints = np.r_[lam, theta]
    arr = robot_markers(ROBOT, pose, joints, "prrr_base", controller.get_clock().now().to_msg())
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
