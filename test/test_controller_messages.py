"""The controller node's edges without DDS: a trajectory decoded for the JTC model, its parameters, its outputs."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy.serialization", reason="ROS 2 Jazzy (rclpy) is not installed")

from builtin_interfaces.msg import Duration  # noqa: E402
from conftest import ROBOT_YAML  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from prrr_planner.core.execution.jtc import JtcParams, validate  # noqa: E402
from prrr_planner.core.kinematics.robot import Robot  # noqa: E402
from prrr_planner.nodes import cdr  # noqa: E402
from prrr_planner.nodes.controller_settings import (  # noqa: E402
    PARAMETERS,
    constraint_parameters,
    controller_settings,
    with_joints,
)
from prrr_planner.nodes.conversions import MessageError  # noqa: E402
from prrr_planner.nodes.jtc_messages import decode_jtc_message  # noqa: E402

JOINTS = Robot.from_yaml(ROBOT_YAML).config.joint_names
S = 1_000_000_000


def point(t_ns, positions, velocities=(), accelerations=(), effort=()):
    return JointTrajectoryPoint(positions=list(positions), velocities=list(velocities),
                                accelerations=list(accelerations), effort=list(effort),
                                time_from_start=Duration(sec=t_ns // S, nanosec=t_ns % S))


def message(points, names=JOINTS, stamp=(0, 0)) -> bytes:
    msg = JointTrajectory(joint_names=list(names), points=points)
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    return serialize_message(msg)


def test_every_field_is_passed_as_given_including_what_we_used_to_refuse():
    """NaN, out-of-limit, duplicate names, velocities on some points only: decoded as sent, JTC decides."""
    p6 = [np.nan, 5.0, 0.0, 0.0, 0.0, 0.0]
    names = JOINTS[:5] + JOINTS[:1]
    data = message([point(123_456_789, p6, [0.1] * 6), point(2 * S + 1, [0.0] * 6, [], [], [1.0] * 6)],
                   names=names, stamp=(17, 42))
    m = decode_jtc_message(data)
    assert m.joint_names == names and m.stamp_ns == 17 * S + 42
    a, b = m.points
    assert (a.time_from_start_ns, b.time_from_start_ns) == (123_456_789, 2 * S + 1)     # exact ns
    np.testing.assert_array_equal(a.positions, p6)
    np.testing.assert_array_equal(a.velocities, [0.1] * 6)
    assert a.accelerations.size == a.effort.size == 0 and b.velocities.size == 0
    np.testing.assert_array_equal(b.effort, [1.0] * 6)
    reason = validate(m, JtcParams(joints=JOINTS), 0).reason        # effort without an effort interface: JTC's line
    assert reason.startswith("Trajectories with effort fields are only supported")


@pytest.mark.parametrize("regular", [True, False])
def test_the_fast_decoder_and_rclpys_agree(regular):
    """The strided decoder and the rclpy fallback (irregular field sizes) give the same message."""
    rng = np.random.default_rng(3)
    pts = [point((k + 1) * 10_000_000, rng.normal(size=6), rng.normal(size=6) if regular or k % 2 else [])
           for k in range(9)]
    data = message(pts)
    m = decode_jtc_message(data)
    assert len(m.points) == 9
    for got, want in zip(m.points, pts):
        np.testing.assert_array_equal(got.positions, want.positions)
        np.testing.assert_array_equal(got.velocities, np.array(want.velocities))
        assert got.time_from_start_ns == want.time_from_start.sec * S + want.time_from_start.nanosec


def test_max_points_and_garbage_are_refused_with_one_line():
    data = cdr.encode_joint_trajectory(JOINTS, np.arange(1.0, 7.0), np.zeros((6, 6)), None, "f")   # no slack
    assert len(decode_jtc_message(data, 6).points) == 6
    with pytest.raises(MessageError, match="6 points, more than max_waypoints = 5"):
        decode_jtc_message(data, 5)
    for cut in (0, 3, 11, len(data) // 2, len(data) - 1):
        with pytest.raises(MessageError, match="garbled"):
            decode_jtc_message(data[:cut])


def test_joint_states_with_nan_effort_and_a_restamp_are_what_rclpy_reads():
    nan = np.full(6, np.nan)
    data = cdr.encode_joint_state(JOINTS, np.arange(6.0), nan, "", (5, 6), nan)
    again = deserialize_message(cdr.restamp(data, 7, 8), JointState)
    assert (again.header.stamp.sec, again.header.stamp.nanosec) == (7, 8) and tuple(again.name) == JOINTS
    np.testing.assert_array_equal(again.position, np.arange(6.0))
    assert np.all(np.isnan(again.velocity)) and np.all(np.isnan(again.effort)) and len(again.effort) == 6


def test_a_pose_stamped_is_what_rclpy_reads():
    msg = deserialize_message(cdr.encode_pose_stamped([0.6, 0.45, 0.3], "prrr_base", (3, 4)), PoseStamped)
    assert msg.header.frame_id == "prrr_base" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 4)
    p, q = msg.pose.position, msg.pose.orientation
    assert (p.x, p.y, p.z, q.x, q.y) == (0.6, 0.45, 0.0, 0.0, 0.0)
    assert q.z == pytest.approx(np.sin(0.15), abs=1e-15) and q.w == pytest.approx(np.cos(0.15), abs=1e-15)


def defaults(**changes) -> dict:
    table = {**with_joints(PARAMETERS, JOINTS), **constraint_parameters(JOINTS)}
    return {**{name: p.default for name, p in table.items()}, **changes}


def test_the_defaults_are_jtcs_over_ideal_hardware_and_the_joints_may_be_reordered():
    s = controller_settings(defaults(), JOINTS)
    assert s.jtc == JtcParams(joints=JOINTS, constraints=s.jtc.constraints) and s.hardware.model == "ideal"
    assert s.jtc.constraints.stopped_velocity_tolerance == 0.01 and s.jtc.constraints.goal_time == 0.0
    reordered = JOINTS[::-1]
    s = controller_settings(defaults(joints=list(reordered), **{f"constraints.{JOINTS[0]}.goal": 0.2}), JOINTS)
    assert s.jtc.joints == reordered and list(np.array(reordered)[s.order]) == list(JOINTS)
    assert s.jtc.constraints.of(JOINTS[0]).goal == 0.2
    lag = controller_settings(defaults(hardware="lag", hardware_time_constant_ms=25.0), JOINTS).hardware
    assert lag.model == "lag" and lag.time_constant == 0.025


@pytest.mark.parametrize("change, reason", [
    ({"hardware": "servo"}, "hardware must be one of"),
    ({"joints": ["prismatic_1"]}, "joints must be robot.yaml's joint names"),
    ({"state_interfaces": ["velocity"]}, "state_interfaces must be"),
    ({"command_interfaces": ["effort"]}, "command_interfaces must be"),
    ({"interpolation_method": "cubic"}, "interpolation_method must be"),
])
def test_a_bad_value_is_one_line_naming_the_parameter(change, reason):
    with pytest.raises(ValueError, match=reason):
        controller_settings(defaults(**change), JOINTS)
