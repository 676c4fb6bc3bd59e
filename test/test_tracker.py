"""The planner's tracker without ROS: the timeline of trajectories sent, matched against joint states."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML

from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.execution.tracker import MATCH_TOLERANCE, JointReading, StateUnknown, Tracker
from prrr_planner.core.execution.trajectory import JointTrajectory
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.motion import RobotState as FacadeRobotState

ROBOT = Robot.from_yaml(ROBOT_YAML)
NS = 1_000_000_000
T0 = 1_000 * NS                                 # an absolute ROS time, ns


def motion_from_home(dx: float = 0.01, duration: float = 0.5) -> JointTrajectory:
    """A straight platform motion from home by ``dx`` (m) with every λ = 0, with its waypoint poses."""
    home = RobotState.at_rest(ROBOT)
    poses = home.pose + np.outer(np.linspace(0.0, 1.0, 6), [dx, 0.0, 0.0])
    theta = ROBOT.inverse_kinematics(poses, np.zeros(3)).theta
    positions = np.column_stack([np.zeros((6, 3)), theta])
    return JointTrajectory(np.linspace(0.0, duration, 6), positions, None, poses)


def at_rest_reading(stamp_ns: int = T0, positions=None, velocities=None) -> JointReading:
    home = RobotState.at_rest(ROBOT)
    return JointReading(stamp_ns, home.joints if positions is None else np.asarray(positions),
                        np.zeros(6) if velocities is None else np.asarray(velocities))


def test_robot_state_is_one_type_for_execution_and_the_motion_facade():
    assert FacadeRobotState is RobotState


def test_a_robot_at_rest_is_held_where_it_is():
    tracker = Tracker(ROBOT)
    reading = at_rest_reading()
    timeline = tracker.follow(reading)
    assert timeline is tracker.timeline
    state = tracker.state_at(T0 + 5 * NS)
    np.testing.assert_array_equal(state.joints, reading.positions)
    np.testing.assert_array_equal(state.velocities, np.zeros(6))
    np.testing.assert_allclose(state.pose, ROBOT.config.home_pose, atol=1e-9)


def test_a_robot_moving_on_a_motion_not_sent_is_never_guessed_at():
    tracker = Tracker(ROBOT)
    moving = at_rest_reading(velocities=np.r_[0.01, np.zeros(5)])
    with pytest.raises(StateUnknown, match="did not send"):
        tracker.follow(moving)
    with pytest.raises(StateUnknown, match="not known yet"):
        tracker.state_at(T0)


def test_an_unassemblable_joint_state_is_unknown():
    tracker = Tracker(ROBOT)
    apart = RobotState.at_rest(ROBOT).joints + np.r_[0.0, 0.0, 0.0, 2.0, -2.0, 2.0]   # the loops cannot close
    with pytest.raises(StateUnknown, match="forward kinematics"):
        tracker.follow(at_rest_reading(positions=apart))


def test_a_committed_trajectory_is_followed_and_sampled():
    tracker = Tracker(ROBOT)
    tracker.follow(at_rest_reading())
    traj = motion_from_home()
    start = T0 + NS // 10
    tracker.send(start, traj, forget_before_ns=T0)
    tracker.commit()
    halfway = start + NS // 4
    on_it = JointReading(halfway, traj.sample(0.25).positions[0], traj.sample(0.25).velocities[0])
    assert tracker.follow(on_it).segments[0].start_ns == start
    end = tracker.state_at(start + NS)
    np.testing.assert_array_equal(end.joints, traj.positions[-1])
    np.testing.assert_allclose(end.pose, traj.poses[-1], atol=1e-9)
    middle = tracker.state_at(halfway)
    np.testing.assert_allclose(ROBOT.inverse_kinematics(middle.pose[None], middle.joints[:3]).theta[0],
                               middle.joints[3:], atol=1e-9)         # the pose is the FK of the joints


def test_a_controller_that_starts_later_moves_the_timeline_to_its_clock():
    tracker = Tracker(ROBOT)
    tracker.follow(at_rest_reading())
    traj = motion_from_home()
    tracker.send(T0 + NS // 10, traj, forget_before_ns=T0)
    tracker.commit(takes_over_ns=T0 + NS)
    assert [s.start_ns for s in tracker.timeline.segments] == [T0 + NS]
    np.testing.assert_array_equal(tracker.state_at(T0 + NS // 2).joints, traj.positions[0])


def test_a_refused_trajectory_is_rolled_back():
    tracker = Tracker(ROBOT)
    tracker.follow(at_rest_reading())
    tracker.send(T0 + NS // 10, motion_from_home(), forget_before_ns=T0)
    tracker.roll_back()
    assert tracker.timeline.segments == ()
    np.testing.assert_array_equal(tracker.state_at(T0 + NS).joints, RobotState.at_rest(ROBOT).joints)
    with pytest.raises(RuntimeError):
        tracker.commit()                        # nothing is pending any more


def test_an_unanswered_trajectory_is_followed_if_the_joint_states_do():
    traj = motion_from_home()
    start = T0 + NS // 10
    for runs in (True, False):
        tracker = Tracker(ROBOT)
        tracker.follow(at_rest_reading())
        tracker.send(start, traj, forget_before_ns=T0)
        tracker.roll_back(unanswered=True)
        later = start + NS // 4
        positions = traj.sample(0.25).positions[0] if runs else RobotState.at_rest(ROBOT).joints
        timeline = tracker.follow(JointReading(later, positions, np.zeros(6)))
        assert len(timeline.segments) == (1 if runs else 0)


def test_a_joint_state_off_the_timeline_by_more_than_the_tolerance_is_not_matched():
    tracker = Tracker(ROBOT)
    tracker.follow(at_rest_reading())
    traj = motion_from_home()
    tracker.send(T0, traj, forget_before_ns=T0)
    tracker.commit()
    off = traj.sample(0.25).positions[0] + np.r_[2 * MATCH_TOLERANCE, np.zeros(5)]
    with pytest.raises(StateUnknown, match="did not send"):
        tracker.follow(JointReading(T0 + NS // 4, off, np.r_[0.02, np.zeros(5)]))


def test_old_segments_are_forgotten_when_a_trajectory_is_sent():
    tracker = Tracker(ROBOT)
    tracker.follow(at_rest_reading())
    first, second = motion_from_home(0.01), motion_from_home(0.02)
    tracker.send(T0, first, forget_before_ns=T0)
    tracker.commit()
    tracker.send(T0 + 2 * NS, second, forget_before_ns=T0)
    tracker.commit()
    assert len(tracker.timeline.segments) == 2
    tracker.send(T0 + 4 * NS, first, forget_before_ns=T0 + 3 * NS)   # the first stopped running at T0 + 2 s
    assert [s.start_ns for s in tracker.timeline.segments] == [T0 + 2 * NS, T0 + 4 * NS]
