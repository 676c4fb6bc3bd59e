"""Joint trajectories: reconfiguration then the path (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

from prrr_planner.core.execution.limit_check import limit_ratios
from prrr_planner.core.execution.reconfiguration import search
from prrr_planner.core.execution.settings import MotionSettings
from prrr_planner.core.execution.trajectory import build_trajectory
from prrr_planner.core.kinematics.angles import wrap_angle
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
    settings = MotionSettings(cartesian_speed, reconfiguration_speed)
    return build_trajectory(robot, plan, RobotState.at_rest(robot), settings,
                            limits=robot.config.motion_limits, min_dexterity=min_dexterity)


def test_trajectory_structure(plan_and_robot):
    plan, robot = plan_and_robot
    pose, lam, theta = home(robot)
    res = from_home(plan, robot)
    assert res.success, res.message
    tr = res.trajectory
    assert tr.times[0] == 0.0 and np.all(np.diff(tr.times) > 0) and tr.accelerations is not None
    np.testing.assert_array_equal(tr.positions[0], np.r_[lam, theta])              # starts where the robot is
    k = tr.reconfiguration_points
    np.testing.assert_allclose(tr.positions[k - 1:, :3], np.broadcast_to(plan.lambdas, (len(tr.times) - k + 1, 3)))
    # Every path point is a waypoint, in order (the timing inserts a few more near the ends of each part).
    known = [int(np.argmin(np.abs(tr.poses[k - 1:] - p).sum(axis=1))) for p in plan.trajectory_points]
    assert known == sorted(known)
    np.testing.assert_allclose(tr.poses[k - 1:][known], plan.trajectory_points, atol=1e-12)
    # Every waypoint is the IK of its pose, θ continuous, at rest (v = a = 0) at the start, junction and end.
    th, ok = robot.inverse_kinematics(tr.poses, tr.positions[:, :3])
    assert ok.all()
    np.testing.assert_allclose(wrap_angle(tr.positions[:, 3:] - th), 0, atol=1e-9)
    assert np.abs(np.diff(tr.positions[:, 3:], axis=0)).max() < 0.2
    for i in (0, k - 1, -1):
        assert np.all(tr.velocities[i] == 0) and np.all(tr.accelerations[i] == 0)
    # The platform never faster than the Cartesian speed at the waypoints, the rails never faster than the
    # reconfiguration speed while reconfiguring, every joint within its limits over continuous time.
    L = robot.config.characteristic_length
    jac = np.gradient(tr.poses, axis=0)
    speed = np.linalg.norm(robot_twist(robot, tr) * [1, 1, L], axis=1)
    assert speed.max() <= 0.1 * 1.01          # the cap holds at the waypoints (by a finite difference here)
    assert np.abs(tr.velocities[:k, :3]).max() <= 0.05 * (1 + 1e-9)
    assert limit_ratios(tr, robot.config.motion_limits).max() <= 1.0 + 1e-9
    assert np.isnan(tr.min_dexterity) and jac.shape == tr.poses.shape   # the motion check reports it
    assert np.abs(tr.times * 1e9 - np.round(tr.times * 1e9)).max() < 1e-3     # whole nanoseconds, as sent


def robot_twist(robot, tr):
    """Platform velocity (x', y', φ') at every waypoint from the joint velocities: A ẋ = B θ̇ (with λ̇ terms)."""
    eps = 1e-6
    out = []
    for i in range(len(tr.times)):
        q1 = tr.positions[i] + eps * tr.velocities[i]
        fk = robot.forward_kinematics(q1[3:], q1[:3], tr.poses[i])
        out.append((fk.pose - tr.poses[i]) / eps)
    return np.array(out)


def test_the_acceleration_is_continuous(plan_and_robot):
    """Quintics through positions, velocities and accelerations: v and a agree on both sides of every waypoint."""
    plan, robot = plan_and_robot
    tr = from_home(plan, robot, cartesian_speed=0.2, reconfiguration_speed=0.1, min_dexterity=0.0).trajectory
    eps = 1e-7
    inner = tr.times[1:-1]
    before, after = tr.sample(inner - eps), tr.sample(inner + eps)
    scale = np.abs(tr.accelerations).max()
    np.testing.assert_allclose(before.accelerations, after.accelerations, atol=1e-4 * scale)
    np.testing.assert_allclose(after.accelerations, tr.accelerations[1:-1], atol=1e-4 * scale)
    np.testing.assert_allclose(after.velocities, tr.velocities[1:-1], atol=1e-6)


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
    res = build_trajectory(tight, plan, RobotState.at_rest(robot), MotionSettings(), limits=robot.config.motion_limits,
                           min_dexterity=0.0)
    assert not res.success and "would leave its limits [-0.5000, 0.5000]" in res.message
    ok = from_home(plan, robot, min_dexterity=0.0).trajectory
    lower, upper = robot.config.joint_limits()
    assert np.all((ok.positions >= lower) & (ok.positions <= upper))
