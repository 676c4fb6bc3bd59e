"""Joint trajectories: reconfiguration then the path (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

from prrr_planner.core.execution.reconfiguration import search
from prrr_planner.core.execution.settings import MotionSettings
from prrr_planner.core.execution.trajectory import build_trajectory
from prrr_planner.core.motion import RobotState
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle


@pytest.fixture(scope="module")
def plan_and_robot():
    planner = RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz",
                                           time_budget=None, seed=1)
    plan = planner.plan(circle((0.6, 0.45), 0.12, 80))
    assert plan.success
    return plan, planner.robot


def home(robot):
    start = RobotState.at_rest(robot)
    return start.pose, start.joints[:3], start.joints[3:]


def from_home(plan, robot, cartesian_speed=0.1, reconfiguration_speed=0.05, min_dexterity=0.05):
    return build_trajectory(robot, plan, RobotState.at_rest(robot),
                            MotionSettings(cartesian_speed, reconfiguration_speed), min_dexterity=min_dexterity)


def test_trajectory_structure(plan_and_robot):
    plan, robot = plan_and_robot
    pose, lam, theta = home(robot)
    res = from_home(plan, robot)
    assert res.success, res.message
    tr = res.trajectory
    assert tr.times[0] == 0.0 and np.all(np.diff(tr.times) > 0)
    np.testing.assert_allclose(tr.positions[0], np.r_[lam, theta], atol=1e-12)     # starts where the robot is
    k = tr.reconfiguration_points
    np.testing.assert_allclose(tr.positions[k - 1:, :3], np.broadcast_to(plan.lambdas, (len(tr.times) - k + 1, 3)))
    np.testing.assert_allclose(tr.poses[k - 1:], plan.trajectory_points, atol=1e-12)
    # Every waypoint is the IK of its pose, θ continuous, at rest at the start, junction and end.
    th, ok = robot.inverse_kinematics(tr.poses, tr.positions[:, :3])
    assert ok.all()
    np.testing.assert_allclose(np.angle(np.exp(1j * (tr.positions[:, 3:] - th))), 0, atol=1e-9)
    assert np.abs(np.diff(tr.positions[:, 3:], axis=0)).max() < 0.2
    for i in (0, k - 1, -1):
        assert np.all(tr.velocities[i] == 0)
    # The path runs at the Cartesian speed; actuators never faster than the reconfiguration speed.
    steps = np.linalg.norm(np.diff(tr.poses[k - 1:, :2], axis=0), axis=1) / np.diff(tr.times[k - 1:])
    np.testing.assert_allclose(steps, 0.1, rtol=1e-9)
    lam_speed = np.abs(np.diff(tr.positions[:k, :3], axis=0)).max(axis=1) / np.diff(tr.times[:k])
    assert lam_speed.max() <= 0.05 + 1e-9
    assert tr.min_dexterity >= 0.05


def test_velocities_match_finite_differences(plan_and_robot):
    plan, robot = plan_and_robot
    tr = from_home(plan, robot, cartesian_speed=0.2, reconfiguration_speed=0.1, min_dexterity=0.0).trajectory
    k = tr.reconfiguration_points
    mid = slice(k + 1, len(tr.times) - 1)
    forward = (tr.positions[k + 2:] - tr.positions[k + 1:-1]) / np.diff(tr.times[k + 1:])[:, None]
    backward = (tr.positions[k + 1:-1] - tr.positions[k:-2]) / np.diff(tr.times[k:-1])[:, None]
    lo, hi = np.minimum(forward, backward), np.maximum(forward, backward)
    assert np.all((tr.velocities[mid] >= lo - 1e-9) & (tr.velocities[mid] <= hi + 1e-9))


def test_unsafe_reconfiguration_is_refused(plan_and_robot):
    plan, robot = plan_and_robot
    pose, lam, _ = home(robot)
    res = from_home(plan, robot, min_dexterity=0.999)
    assert not res.success and "not safe (min dexterity 0.999)" in res.message
    assert res.reconfiguration is not None and not res.reconfiguration.success
    r = search(robot, pose, lam, plan.trajectory_points[0], plan.lambdas, spacing=0.005, min_dexterity=0.0)
    poses, lams = r.poses, r.lambdas
    assert r.method in ("together", "actuators first", "platform first")
    assert np.max(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)) <= 0.005 + 1e-12
    np.testing.assert_allclose(lams[-1], plan.lambdas)


def test_bad_speeds_name_the_parameter():
    with pytest.raises(ValueError, match="cartesian_speed must be a finite speed > 0 m/s, got 0.0"):
        MotionSettings(cartesian_speed=0.0)
    with pytest.raises(ValueError, match="reconfiguration_speed must be a finite speed > 0 m/s, got -1"):
        MotionSettings(reconfiguration_speed=-1)


def test_joint_limits_are_respected(plan_and_robot):
    """θ is unwrapped from the current angles; a start near the revolute limit would leave it: refused."""
    import dataclasses

    from prrr_planner.core.kinematics.robot import Robot
    plan, robot = plan_and_robot
    pose, lam, theta = home(robot)
    tight = Robot(dataclasses.replace(robot.config, revolute_limits=(-0.5, 0.5)))
    res = build_trajectory(tight, plan, RobotState.at_rest(robot), MotionSettings(), min_dexterity=0.0)
    assert not res.success and "would leave its limits [-0.5000, 0.5000]" in res.message
    ok = from_home(plan, robot, min_dexterity=0.0).trajectory
    lower, upper = robot.config.joint_limits()
    assert np.all((ok.positions >= lower) & (ok.positions <= upper))
