"""The planner's tracker without ROS: the timeline of trajectories sent, checked against joint states."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML

from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.execution.state_check import StateCheck, at_rest, deviation
from prrr_planner.core.execution.timeline import Timeline
from prrr_planner.core.execution.tracker import JointReading, RestNotYetKnown, StateUnknown, Tracker, Verdict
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


MS = NS // 1000
TOLERANCE = StateCheck().tolerance


def at_rest_reading(stamp_ns: int = T0, positions=None, velocities=None) -> JointReading:
    home = RobotState.at_rest(ROBOT)
    return JointReading(stamp_ns, home.joints if positions is None else np.asarray(positions),
                        np.zeros(6) if velocities is None else np.asarray(velocities))


def still(stamp_ns: int = T0, positions=None, velocities=None) -> list[JointReading]:
    """Readings of a robot at rest over the last 150 ms up to ``stamp_ns`` (oldest first)."""
    return [at_rest_reading(stamp_ns - k * 50 * MS, positions, velocities) for k in (3, 2, 1, 0)]


def test_robot_state_is_one_type_for_execution_and_the_motion_facade():
    assert FacadeRobotState is RobotState


def test_a_robot_at_rest_is_held_where_it_is():
    tracker = Tracker(ROBOT)
    reading = at_rest_reading()
    timeline = tracker.follow(still())
    assert timeline is tracker.timeline
    state = tracker.state_at(T0 + 5 * NS)
    np.testing.assert_array_equal(state.joints, reading.positions)
    np.testing.assert_array_equal(state.velocities, np.zeros(6))
    np.testing.assert_allclose(state.pose, ROBOT.config.home_pose, atol=1e-9)


def test_a_robot_moving_on_a_motion_not_sent_is_never_guessed_at():
    tracker = Tracker(ROBOT)
    moving = at_rest_reading(velocities=np.r_[0.01, np.zeros(5)])
    with pytest.raises(StateUnknown, match="did not send"):
        tracker.follow([moving])
    with pytest.raises(StateUnknown, match="not known yet"):
        tracker.state_at(T0)


def test_an_unassemblable_joint_state_is_unknown():
    tracker = Tracker(ROBOT)
    apart = RobotState.at_rest(ROBOT).joints + np.r_[0.0, 0.0, 0.0, 2.0, -2.0, 2.0]   # the loops cannot close
    with pytest.raises(StateUnknown, match="forward kinematics"):
        tracker.follow(still(positions=apart))


def test_a_committed_trajectory_is_followed_and_sampled():
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    traj = motion_from_home()
    start = T0 + NS // 10
    tracker.send(start, start, traj, forget_before_ns=T0)
    tracker.commit()
    halfway = start + NS // 4
    on_it = JointReading(halfway, traj.sample(0.25).positions[0], traj.sample(0.25).velocities[0])
    assert tracker.follow([on_it]).segments[0].start_ns == start
    end = tracker.state_at(start + NS)
    np.testing.assert_array_equal(end.joints, traj.positions[-1])
    np.testing.assert_allclose(end.pose, traj.poses[-1], atol=1e-9)
    middle = tracker.state_at(halfway)
    np.testing.assert_allclose(ROBOT.inverse_kinematics(middle.pose[None], middle.joints[:3]).theta[0],
                               middle.joints[3:], atol=1e-9)         # the pose is the FK of the joints


def test_a_refused_trajectory_is_rolled_back():
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    tracker.send(T0 + NS // 10, T0 + NS // 10, motion_from_home(), forget_before_ns=T0)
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
        tracker.follow(still())
        tracker.send(start, start, traj, forget_before_ns=T0)
        tracker.roll_back(unanswered=True)
        later = start + NS // 4
        positions = traj.sample(0.25).positions[0] if runs else RobotState.at_rest(ROBOT).joints
        timeline = tracker.follow([JointReading(later, positions, np.zeros(6))])
        assert len(timeline.segments) == (1 if runs else 0)


def test_a_joint_state_off_the_timeline_by_more_than_the_tolerance_is_not_matched():
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    traj = motion_from_home()
    tracker.send(T0, T0, traj, forget_before_ns=T0)
    tracker.commit()
    off = traj.sample(0.25).positions[0] + np.r_[2 * TOLERANCE, np.zeros(5)]
    with pytest.raises(StateUnknown, match="did not send"):
        tracker.follow([JointReading(T0 + NS // 4, off, np.r_[0.02, np.zeros(5)])])
    with pytest.raises(RestNotYetKnown, match="not enough joint states.*; 1 over 0 ms"):
        tracker.follow([JointReading(T0 + NS // 4, off, None)])     # one still reading tells nothing of rest


def test_old_segments_are_forgotten_when_a_trajectory_is_sent():
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    first, second = motion_from_home(0.01), motion_from_home(0.02)
    tracker.send(T0, T0, first, forget_before_ns=T0)
    tracker.commit()
    tracker.send(T0 + 2 * NS, T0 + 2 * NS, second, forget_before_ns=T0)
    tracker.commit()
    assert len(tracker.timeline.segments) == 2
    tracker.send(T0 + 4 * NS, T0 + 4 * NS, first, forget_before_ns=T0 + 3 * NS)  # the first ended at T0 + 2 s
    assert [s.start_ns for s in tracker.timeline.segments] == [T0 + 2 * NS, T0 + 4 * NS]


# -- joint states from real hardware (issue 15, item 3) ---------------------------------------------------
def committed(traj, start=T0 + NS // 10):
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    tracker.send(start, start, traj, forget_before_ns=T0)
    tracker.commit()
    return tracker


def lagging(traj, start_ns, tau, times_ns):
    """A first-order servo (time constant ``tau`` s) following ``traj`` (started at ``start_ns``), sampled finely."""
    fine = np.arange(start_ns - 50 * MS, times_ns.max() + 1, MS // 10)
    u = traj.sample((fine - start_ns) * 1e-9).positions
    x, out = u[0].copy(), {}
    wanted = {int(t) for t in times_ns}
    for t, uk in zip(fine, u):
        x = uk + (x - uk) * np.exp(-1e-4 / tau)
        if int(t) in wanted:
            out[int(t)] = x.copy()
    return np.array([out[int(t)] for t in times_ns])


def fast_motion(duration=0.3, dx=0.05):
    traj = motion_from_home(dx, duration)
    return JointTrajectory(traj.times, traj.positions, np.gradient(traj.positions, traj.times, axis=0), traj.poses)


def test_a_servo_lagging_10_ms_agrees_with_the_commanded_motion_within_the_default_check():
    traj, start = fast_motion(0.3, 0.1), T0 + NS // 10
    tracker = committed(traj, start)
    times = start + np.arange(20, 300, 10) * MS
    measured = lagging(traj, start, 0.01, times)
    commanded = traj.sample((times - start) * 1e-9).positions
    assert np.abs(measured - commanded).max() > 5 * TOLERANCE          # far from the command at the same time
    for t, q in zip(times, measured):
        assert tracker.agrees(tracker.timeline, JointReading(int(t), q, None))
    assert not tracker.agrees(tracker.timeline, JointReading(int(times[5]), measured[5] + 3 * TOLERANCE, None))


def test_a_servo_lagging_far_more_than_the_lag_window_does_not_agree():
    traj, start = fast_motion(), T0 + NS // 10
    tracker = committed(traj, start)
    times = start + np.arange(60, 200, 20) * MS
    measured = lagging(traj, start, 0.1, times)
    assert not all(tracker.agrees(tracker.timeline, JointReading(int(t), q, None)) for t, q in zip(times, measured))


def test_at_rest_an_offset_and_noise_within_the_tolerance_are_the_commanded_state():
    rng = np.random.default_rng(4)
    tracker = Tracker(ROBOT)
    home = RobotState.at_rest(ROBOT).joints
    tracker.follow(still())
    noisy = [JointReading(T0 + k * 10 * MS, home + 1e-5 + rng.normal(0, 1e-6, 6), rng.normal(0, 1e-6, 6))
             for k in range(20)]
    timeline = tracker.follow(noisy)
    np.testing.assert_array_equal(tracker.state_at(T0 + NS).joints, home)   # planned from what was commanded
    assert timeline.segments == ()


def test_rest_is_told_from_positions_over_time_never_from_a_zero_velocity():
    home = RobotState.at_rest(ROBOT).joints
    check = StateCheck()
    moving_mock = [JointReading(T0 + k * 10 * MS, home + np.r_[0.002 * k, np.zeros(5)], np.zeros(6)) for k in range(12)]
    assert not at_rest(moving_mock, check)                              # velocity reads 0, positions move
    nan_still = [JointReading(T0 + k * 10 * MS, home, None) for k in range(12)]
    assert at_rest(nan_still, check)                                    # no velocity interface, positions still
    assert not at_rest(nan_still[-2:], check)                           # too few over too short a time
    proves_motion = nan_still[:-1] + [JointReading(T0 + 110 * MS, home, np.r_[0.1, np.zeros(5)])]
    assert not at_rest(proves_motion, check)
    tracker = Tracker(ROBOT)
    with pytest.raises(StateUnknown, match="did not send"):
        tracker.follow(moving_mock)


def test_deviation_is_the_distance_to_the_range_swept_from_the_lag_before_to_half_of_it_after():
    timeline = Timeline(np.zeros(6))
    traj = JointTrajectory(np.array([0.0, 1.0]), np.vstack([np.zeros(6), np.r_[1.0, np.zeros(5)]]), None)
    timeline.switch(T0, traj)
    reading = JointReading(T0 + NS // 2, np.r_[0.49, np.zeros(5)], None)   # 10 ms behind the command
    assert deviation(timeline, reading, 0) == pytest.approx(0.01)
    assert deviation(timeline, reading, 20 * MS) == 0.0
    ahead = JointReading(T0 + NS // 2, np.r_[0.51, np.zeros(5)], None)      # 10 ms ahead: a controller's cycle
    assert deviation(timeline, ahead, 0) == pytest.approx(0.01) and deviation(timeline, ahead, 20 * MS) == 0.0
    far = JointReading(T0 + NS // 2, np.r_[0.6, np.zeros(5)], None)
    assert deviation(timeline, far, 20 * MS) == pytest.approx(0.09)          # beyond the window's end, 0.51


def test_the_verdict_waits_until_the_motions_part_then_tells_them_apart():
    traj, start = fast_motion(0.5, 0.05), T0 + NS // 10
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    tracker.send(start, start, traj, forget_before_ns=T0)
    lag = tracker.check.lag_ns
    home = RobotState.at_rest(ROBOT).joints
    assert tracker.verdict(JointReading(start + lag // 2, home, None)) is None              # before take-over + lag
    assert tracker.verdict(JointReading(start + lag, traj.positions[0], None)) is None      # not parted yet
    assert tracker.verdict(JointReading(start + lag, traj.positions[0], None), settle_ns=start) is Verdict.TAKEN_OVER
    t = start + 300 * MS
    on_new = traj.sample(0.3).positions[0]
    assert tracker.verdict(JointReading(t, on_new, None)) is Verdict.TAKEN_OVER
    assert tracker.verdict(JointReading(t, home, None)) is None                     # it may still arrive late
    assert tracker.verdict(JointReading(t, home, None), refused=True) is Verdict.NOT_EXECUTED
    assert tracker.verdict(JointReading(start + 600 * MS, home, None)) is Verdict.NOT_EXECUTED   # its end passed
    assert tracker.verdict(JointReading(t, on_new + 0.05, None)) is Verdict.DEVIATED
    tracker.roll_back(unanswered=True)
    assert tracker.unconfirmed_runs(JointReading(t, on_new, None))
    assert not tracker.unconfirmed_runs(JointReading(t, home, None))


def test_a_check_swapped_during_a_verdict_does_not_mix_into_it(monkeypatch):
    """A node may set ``tracker.check`` while a verdict runs (a parameter change): the verdict uses one check."""
    import prrr_planner.core.execution.tracker as tracker_module
    traj, start = fast_motion(0.5, 0.05), T0 + NS // 10
    tracker = Tracker(ROBOT)
    tracker.follow(still())
    tracker.send(start, start, traj, forget_before_ns=T0)
    loose = StateCheck(tolerance=10.0)                      # under it the robot agrees with both motions
    inner = tracker_module.deviation

    def swapping(*args):
        tracker.check = loose                               # the change lands after the first comparison
        return inner(*args)

    monkeypatch.setattr(tracker_module, "deviation", swapping)
    on_new = traj.sample(0.3).positions[0]
    assert tracker.verdict(JointReading(start + 300 * MS, on_new, None)) is Verdict.TAKEN_OVER
    assert tracker.check is loose
