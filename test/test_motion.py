"""Motions as the robot executes them: checked with kinematics written here, not the package's (no ROS).

Every motion :meth:`RedundancyPlanner.plan_motion` reports successful is sampled the way the
controller interpolates it, 100 times a second, and the platform pose is found at every sample by an
independent forward kinematics (scipy's root finder on the loop closure, continued sample by sample).
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import ROBOT_YAML, ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from independent import independent_dexterity, independent_fk

from prrr_planner.core.execution.motion_check import assemble_waypoints, check_motion, pose_distance_to_segment
from prrr_planner.core.execution.timeline import Timeline
from prrr_planner.core.execution.trajectory import JointTrajectory
from prrr_planner.core.motion import MotionSettings, RobotState
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle

MAP3 = ROOT / "config" / "maps" / "radius_map_r3.npz"
MIN_DEXTERITY = 0.05


def execute(robot, trajectory, start_pose, rate_hz: float = 100.0):
    """The platform poses and joints at the controller's ticks (and the end), by independent FK."""
    t = np.r_[np.arange(0.0, trajectory.duration, 1.0 / rate_hz), trajectory.duration]
    q = trajectory.sample(t).positions
    return independent_fk(robot.config, q, start_pose), q


def at_home(robot) -> RobotState:
    pose = robot.config.home_pose
    return RobotState(pose, np.r_[np.zeros(3), robot.inverse_kinematics(pose[None], np.zeros(3)).theta[0]])


def assert_executes(planner, path, start, motion=None):
    """plan_motion succeeds, and executed the motion ends at the path's last pose, safe all along."""
    m = planner.plan_motion(path, start, motion)
    assert m.success, m.message
    tr = m.trajectory
    assert tr.times[0] == 0 and np.all(np.diff(tr.times) > 0)
    np.testing.assert_array_equal(tr.positions[0], start.joints)
    np.testing.assert_array_equal(tr.velocities[0], start.velocities)
    poses, q = execute(planner.robot, tr, start.pose)
    end = poses[-1]
    assert np.hypot(*(end[:2] - path[-1, :2])) < 1e-6
    assert abs(np.angle(np.exp(1j * (end[2] - path[-1, 2])))) < 1e-6
    cfg = planner.robot.config
    lower, upper = cfg.joint_limits()
    assert np.all((q >= lower) & (q <= upper))
    f = np.array([independent_dexterity(cfg, p, qq) for p, qq in zip(poses, q)])
    assert f.min() >= MIN_DEXTERITY, f.min()
    return m, poses


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, MAP3, time_budget=None, stagnation=20, seed=3,
                                        min_dexterity=MIN_DEXTERITY)


@pytest.mark.parametrize("turn", [0.3, 0.6, 1.0, -0.3, -1.0])
def test_in_place_rotation_ends_at_the_turned_pose(planner, turn):
    path = np.array([[0.6, 0.45, 0.0], [0.6, 0.45, turn]])
    m, poses = assert_executes(planner, path, at_home(planner.robot))
    k = m.trajectory.reconfiguration_points - 1
    # Along the path part the platform stays on the spot and turns monotonically.
    path_part = m.trajectory.poses[k:]
    # (waypoints the timing inserts lie on the joint-space spline: within the interpolation's tracking error,
    # tens of micrometres, of the spot)
    np.testing.assert_allclose(path_part[:, :2], [[0.6, 0.45]] * len(path_part), atol=5e-5)
    assert np.all(np.sign(np.diff(path_part[:, 2])) == np.sign(turn))


def test_yaw_across_pi_turns_the_short_way(tmp_path):
    data = yaml.safe_load(ROBOT_YAML.read_text())
    data["robot"]["home_pose"] = [0.6, 0.45, 3.0]           # a robot that starts turned by 3 rad
    robot_yaml = tmp_path / "robot.yaml"
    robot_yaml.write_text(yaml.safe_dump(data))
    planner = RedundancyPlanner.from_files(robot_yaml, MAP3, time_budget=None, seed=1, min_dexterity=MIN_DEXTERITY)
    path = np.array([[0.6, 0.45, 3.0], [0.62, 0.45, -3.0]])
    m, poses = assert_executes(planner, path, at_home(planner.robot))
    turned = poses[:, 2] - poses[0, 2]
    assert turned.min() > -1e-3 and turned.max() == pytest.approx(2 * np.pi - 6.0, abs=1e-6)


def test_the_straight_line_that_once_went_back_in_time(planner):
    path = np.column_stack([np.linspace(0.46380, 0.37134, 8), np.linspace(0.39371, 0.40480, 8), np.zeros(8)])
    assert_executes(planner, path, at_home(planner.robot))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cx=st.floats(0.45, 0.75), cy=st.floats(0.35, 0.55), radius=st.floats(0.02, 0.12),
       yaw=st.floats(-0.5, 0.5), wobble=st.floats(0.0, 0.4))
def test_reported_motions_are_safe_between_waypoints(planner, cx, cy, radius, yaw, wobble):
    path = circle((cx, cy), radius, 24, phi=yaw)
    path[:, 2] += wobble * np.sin(np.linspace(0, 2 * np.pi, len(path)))
    m = planner.plan_motion(path, at_home(planner.robot), MotionSettings(cartesian_speed=0.3,
                                                                          reconfiguration_speed=0.2))
    if m.success:                 # refusing is allowed; reporting ok for an unsafe motion is not
        assert_executes(planner, path, at_home(planner.robot), MotionSettings(0.3, 0.2))


def test_a_moving_start_is_taken_over_smoothly(planner):
    robot = planner.robot
    first = planner.plan_motion(circle((0.6, 0.45), 0.08, 30), at_home(robot))
    assert first.success, first.message
    tr = first.trajectory
    t = 0.6 * tr.duration
    js = tr.sample(t)
    pose = independent_fk(robot.config, tr.sample(np.linspace(0, t, 400)).positions, robot.config.home_pose)[-1]
    start = RobotState(pose, js.positions[0], js.velocities[0])
    assert np.abs(start.velocities).max() > 1e-3                 # really moving
    assert_executes(planner, circle((0.55, 0.5), 0.05, 20), start)


def test_moving_start_beyond_the_velocity_limits_is_refused(planner):
    robot = planner.robot
    home = at_home(robot)
    wild = RobotState(home.pose, home.joints, np.array([0.0, 0.0, 0.0, 40.0, -40.0, 40.0]))
    m = planner.plan_motion(circle((0.6, 0.45), 0.05, 20), wild)
    assert not m.success and "no stop within the joint limits" in m.message


def elbow_flip(robot):
    """Two waypoints at the same pose, chain 1 elbow right then elbow left: each assembles."""
    pose = robot.config.home_pose
    right = robot.inverse_kinematics(pose[None], np.zeros(3)).theta[0]
    cfg = robot.config
    p1 = robot.platform_joints(pose).px[0, 0], robot.platform_joints(pose).py[0, 0]
    d = np.array(p1) - cfg.base_joints[0]
    left = right.copy()
    left[0] = 2 * np.arctan2(d[1], d[0]) - right[0]              # mirror link 1 about G-P
    return pose, np.r_[np.zeros(3), right], np.r_[np.zeros(3), left]


def test_an_elbow_flip_between_waypoints_is_refused(robot):
    pose, right, left = elbow_flip(robot)
    both = independent_fk(robot.config, np.vstack([right, left]), pose)
    np.testing.assert_allclose(both, [pose, pose], atol=1e-9)   # each waypoint assembles at the pose
    tr = JointTrajectory(np.array([0.0, 1.0]), np.vstack([right, left]), np.zeros((2, 6)))
    check = check_motion(robot, tr, start_pose=pose, min_dexterity=0.0)
    assert not check.ok and "cannot be assembled" in check.reason, check.reason


def test_check_motion_refuses_a_trajectory_through_a_type_two_singularity(robot):
    # Joints interpolated from a pose to its mirror assembly: the platform cannot follow continuously.
    pose = robot.config.home_pose
    q0 = np.r_[np.zeros(3), robot.inverse_kinematics(pose[None], np.zeros(3)).theta[0]]
    q1 = q0 + np.r_[0.0, 0.0, 0.0, 0.9, -0.9, 0.9]
    tr = JointTrajectory(np.array([0.0, 1.0]), np.vstack([q0, q1]), np.zeros((2, 6)))
    check = check_motion(robot, tr, start_pose=pose, min_dexterity=MIN_DEXTERITY)
    assert not check.ok, "a 0.9 rad swing of every crank cannot be a safe motion"


def test_assemble_waypoints_matches_independent_fk(planner):
    m = planner.plan_motion(circle((0.6, 0.45), 0.1, 40), at_home(planner.robot))
    assert m.success
    tr = m.trajectory
    poses, count = assemble_waypoints(planner.robot, tr.positions, planner.robot.config.home_pose)
    assert count == len(tr.times)
    np.testing.assert_allclose(poses, independent_fk(planner.robot.config, tr.positions,
                                                     planner.robot.config.home_pose), atol=1e-10)
    np.testing.assert_allclose(poses, tr.poses, atol=1e-10)
    fk = planner.robot.forward_kinematics_batch(tr.positions[:, 3:], tr.positions[:, :3], tr.poses + 1e-3)
    assert fk.converged.all()
    np.testing.assert_allclose(fk.poses, tr.poses, atol=1e-10)


def test_linkage_closes_the_loops(planner):
    robot = planner.robot
    pose = np.array([[0.62, 0.47, 0.2]])
    lam = np.array([0.1, 0.2, -0.1])
    theta = robot.inverse_kinematics(pose, lam).theta
    link = robot.linkage(pose, lam, theta)
    cfg = robot.config
    np.testing.assert_allclose(np.linalg.norm(link.elbow - link.base, axis=-1)[0], cfg.link1)
    np.testing.assert_allclose(np.linalg.norm(link.platform - link.elbow, axis=-1)[0], cfg.link2)
    np.testing.assert_allclose(link.base[0], cfg.base_joints + lam[:, None] * cfg.rail_directions)
    centroid = link.platform[0].mean(axis=0)
    np.testing.assert_allclose(centroid, pose[0, :2], atol=1e-12)   # the platform joints' centroid is x, y


def test_sample_is_cubic_hermite_and_keeps_locked_joints_exact():
    times = np.array([0.0, 0.3, 1.0])
    pos = np.array([[-0.2, 0, 0, 0, 0, 0], [-0.2, 1, 0, 0, 0, 0], [-0.2, 2, 0, 0, 0, 0.5]], dtype=float)
    vel = np.array([[0, 0, 0, 0, 0, 0], [0, 2, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]], dtype=float)
    tr = JointTrajectory(times, pos, vel)
    t = np.linspace(-0.5, 1.5, 101)
    js = tr.sample(t)
    assert np.all(js.positions[:, 0] == -0.2)                    # exactly, not -0.2 ± 1e-17
    h, s = 0.3, 0.5                                              # the Hermite basis at mid-segment
    mid = tr.sample(0.15).positions[0, 1]
    assert mid == pytest.approx((2 * s**3 - 3 * s**2 + 1) * 0 + (-2 * s**3 + 3 * s**2) * 1 + (s**3 - s**2) * 2 * h)
    np.testing.assert_array_equal(js.positions[t < 0], np.repeat(pos[:1], (t < 0).sum(), axis=0))
    np.testing.assert_array_equal(js.positions[t >= 1.0], np.repeat(pos[-1:], (t >= 1.0).sum(), axis=0))
    assert np.all(js.velocities[(t < 0) | (t >= 1)] == 0)
    linear = JointTrajectory(times, pos, None).sample(0.15).positions[0]
    assert linear[1] == pytest.approx(0.5)


def test_timeline_switches_at_the_stamp_like_a_joint_trajectory_controller():
    a = JointTrajectory(np.array([0.0, 2.0]), np.array([[0.0] * 6, [1.0] * 6]), None)
    b = JointTrajectory(np.array([0.0, 1.0]), np.array([[0.5] * 6, [0.0] * 6]), None)
    tl = Timeline(np.zeros(6))
    assert tl.sample(5).segment is None and np.all(tl.sample(5).positions == 0)
    tl.switch(1_000_000_000, a)                                  # a from t = 1 s
    assert tl.sample(999_999_999).segment is None
    assert tl.sample(2_000_000_000).positions[0] == pytest.approx(0.5)
    tl.switch(2_000_000_000, b)                                  # b takes over at 2 s, where a is at 0.5
    assert tl.sample(1_500_000_000).positions[0] == pytest.approx(0.25)      # still a before 2 s
    assert tl.sample(2_500_000_000).positions[0] == pytest.approx(0.25)      # b after
    assert tl.sample(9_000_000_000).finished and tl.sample(9_000_000_000).positions[0] == 0.0
    assert not tl.at_rest_after(2_500_000_000) and tl.at_rest_after(3_000_000_000)
    tl.switch(1_500_000_000, b)                                  # an earlier take-over drops b at 2 s
    assert [s.start_ns for s in tl.segments] == [1_000_000_000, 1_500_000_000]
    tl.prune(2_000_000_000)
    assert [s.start_ns for s in tl.segments] == [1_500_000_000]
    tl.hold(np.full(6, 0.7))
    assert tl.segments == () and tl.sample(0).positions[3] == 0.7


def test_pose_distance_counts_rotation():
    L = 0.1
    a, b = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    assert pose_distance_to_segment([0.5, 0.0, 0.2], a, b, L) == pytest.approx(0.02)
    assert pose_distance_to_segment([0.5, 0.03, 0.0], a, b, L) == pytest.approx(0.03)
    assert pose_distance_to_segment([2.0, 0.0, 0.0], a, b, L) == pytest.approx(1.0)


def test_batch_fk_agrees_with_the_single_fk(robot, rng):
    from conftest import random_feasible
    poses, lams = random_feasible(robot, rng, 50, min_dexterity=0.1)
    theta = robot.inverse_kinematics(poses, lams).theta
    guess = poses + rng.normal(0, 2e-3, poses.shape)
    batch = robot.forward_kinematics_batch(theta, lams, guess)
    assert batch.converged.all()
    for k in range(len(poses)):
        single = robot.forward_kinematics(theta[k], lams[k], guess[k])
        np.testing.assert_allclose(batch.poses[k], single.pose, atol=1e-10)
    np.testing.assert_allclose(batch.poses, poses, atol=1e-10)

