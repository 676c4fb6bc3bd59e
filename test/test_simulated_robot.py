"""The simulated robot without ROS: joint_trajectory_controller's take-over rule and the execution step."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML
from independent import independent_fk

from prrr_planner.core.execution.simulated_robot import NOW_LEAD_NS, Refused, SimulatedRobot, Step
from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.execution.trajectory import JointTrajectory
from prrr_planner.core.kinematics.robot import Robot

ROBOT = Robot.from_yaml(ROBOT_YAML)
NS = 1_000_000_000
T0 = 1_000 * NS


class Clock:
    """A settable clock in ns (what the node reads from ROS time)."""

    def __init__(self, now: int = T0):
        self.now = now

    def __call__(self) -> int:
        return self.now


def straight(dx: float = 0.01, n: int = 6, duration: float = 0.5):
    """Times (n,) and joints (n, 6) of a straight platform motion from home by ``dx`` m, every λ = 0."""
    poses = RobotState.at_rest(ROBOT).pose + np.outer(np.linspace(0.0, 1.0, n), [dx, 0.0, 0.0])
    theta = ROBOT.inverse_kinematics(poses, np.zeros(3)).theta
    return np.linspace(0.0, duration, n), np.column_stack([np.zeros((n, 3)), theta]), poses


def elbow_flipped(joints, pose):
    cfg = ROBOT.config
    p = ROBOT.platform_joints(pose)
    d = np.array([p.px[0, 0], p.py[0, 0]]) - (cfg.base_joints[0] + joints[0] * cfg.rail_directions[0])
    out = joints.copy()
    out[3] = 2 * np.arctan2(d[1], d[0]) - joints[3]
    return out


def run_to_the_end(sim: SimulatedRobot, start_ns: int, duration: float, rate_hz: float = 100.0) -> list[Step]:
    steps = []
    for t in np.arange(start_ns, start_ns + int((duration + 0.05) * NS), int(NS / rate_hz)):
        steps.append(sim.step(int(t)))
    return steps


def test_it_starts_at_rest_at_home():
    sim = SimulatedRobot(ROBOT)
    snap = sim.snapshot()
    assert snap.state == "idle" and snap.accepted == snap.executed == 0
    np.testing.assert_array_equal(snap.joints, RobotState.at_rest(ROBOT).joints)
    assert sim.step(T0) is Step.HOLDING


def test_a_trajectory_stamped_now_runs_to_its_end_on_the_validated_assembly():
    sim, clock = SimulatedRobot(ROBOT), Clock()
    times, joints, poses = straight()
    accepted = sim.accept(0, times, joints, None, clock)
    assert accepted.start_ns == T0 and sim.snapshot().accepted == 1
    steps = run_to_the_end(sim, T0, times[-1])
    assert steps[0] is Step.MOVING and steps.count(Step.DONE) == 1 and steps[-1] is Step.HOLDING
    snap = sim.snapshot()
    assert snap.state == "done" and snap.executed == 1
    np.testing.assert_array_equal(snap.joints, joints[-1])
    np.testing.assert_allclose(snap.pose, independent_fk(ROBOT.config, snap.joints[None], poses[-1])[0], atol=1e-9)
    assert snap.max_tracking_error < 1e-6 and 0 < snap.min_dexterity < 1


def test_a_stamp_in_the_future_takes_over_then_and_the_motion_before_goes_on():
    sim, clock = SimulatedRobot(ROBOT), Clock()
    times, joints, _ = straight()
    sim.accept(0, times, joints, None, clock)
    later = T0 + NS // 4
    here = sim.timeline.sample(later).positions
    back = np.vstack([here, joints[0]])
    accepted = sim.accept(later, [0.0, 0.3], back, None, clock)
    assert accepted.start_ns == later
    np.testing.assert_array_equal(sim.timeline.sample(later - 1).positions,
                                  JointTrajectory(times, joints, None).sample((later - 1 - T0) * 1e-9).positions[0])


def test_a_stamp_0_for_a_moving_robot_takes_over_a_little_ahead():
    sim, clock = SimulatedRobot(ROBOT), Clock()
    times, joints, _ = straight()
    sim.accept(0, times, joints, None, clock)
    clock.now = T0 + NS // 10
    sim.step(clock.now)
    accepted = sim.accept(0, [0.2], joints[:1], None, clock)      # first point later: reached from there
    assert accepted.start_ns == clock.now + NOW_LEAD_NS
    np.testing.assert_array_equal(accepted.trajectory.positions[0], sim.timeline.segments[0].trajectory.sample(
        (accepted.start_ns - T0) * 1e-9).positions[0])


def test_a_stamp_in_the_past_is_refused_while_moving_and_starts_now_at_rest():
    sim, clock = SimulatedRobot(ROBOT), Clock()
    times, joints, _ = straight()
    at_rest = sim.accept(T0 - NS, times, joints, None, clock)
    assert at_rest.start_ns == T0
    clock.now = T0 + NS // 10
    with pytest.raises(Refused, match="start time passed"):
        sim.accept(T0, times, joints, None, clock)


def test_a_first_point_off_the_state_where_it_takes_over_is_refused():
    sim, clock = SimulatedRobot(ROBOT), Clock()
    times, joints, _ = straight()
    off = joints.copy()
    off[0, 0] += 1e-3
    with pytest.raises(Refused, match="not the joint state where it takes over"):
        sim.accept(0, times, off, None, clock)
    assert sim.snapshot().accepted == 0 and sim.timeline.segments == ()


def test_a_motion_that_does_not_assemble_is_refused():
    sim, clock = SimulatedRobot(ROBOT), Clock()
    home = RobotState.at_rest(ROBOT)
    with pytest.raises(Refused):
        sim.accept(0, [0.0, 1.0], [home.joints, elbow_flipped(home.joints, home.pose)], None, clock)


def test_a_validation_that_outlasts_the_start_of_a_moving_robot_is_refused():
    sim = SimulatedRobot(ROBOT)
    times, joints, _ = straight(duration=5.0)
    sim.accept(0, times, joints, None, Clock())
    reads = iter([T0 + NS // 10, T0 + NS // 10 + NS])               # before and after the validation

    def slow_clock():
        return next(reads)

    with pytest.raises(Refused, match="validation ended"):
        sim.accept(T0 + NS // 10 + NS // 2, [0.3], joints[-1:], None, slow_clock)


def test_a_failure_during_execution_holds_the_last_assembled_state_and_accepts_from_there():
    sim = SimulatedRobot(ROBOT)
    here, pose = sim.joints.copy(), sim.pose.copy()
    flip = JointTrajectory(np.array([0.0, 1.0]), np.vstack([here, elbow_flipped(here, pose)]), np.zeros((2, 6)),
                           poses=np.vstack([pose, pose]))
    with sim.lock:                              # bypassing validation
        sim.timeline.switch(T0 - NS // 2, flip)
    assert sim.step(T0) is Step.FAILED
    snap = sim.snapshot()
    assert snap.state == "error" and "holding the last pose" in snap.reason
    np.testing.assert_array_equal(snap.joints, here)
    assert sim.step(T0 + NS // 100) is Step.HOLDING
    times, joints, _ = straight()
    sim.accept(0, times, joints, None, Clock(T0 + NS))
    assert sim.step(T0 + NS + NS // 10) is Step.MOVING and sim.snapshot().state == "executing"


def test_a_quintic_trajectory_beyond_the_drives_limits_is_refused():
    """The simulated drives refuse a motion their limits do not allow (they do not saturate it)."""
    sim = SimulatedRobot(ROBOT)
    times, joints, _ = straight(dx=0.01, n=6, duration=0.5)
    vel, acc = np.zeros_like(joints), np.zeros_like(joints)
    with pytest.raises(Refused, match="beyond the drives' limits: revolute_"):
        sim.accept(0, times * 0.01, joints, vel, Clock(), accelerations=acc)     # 5 ms for 1 cm: far too fast
    ok = sim.accept(0, times * 4.0, joints, vel, Clock(), accelerations=acc)     # 2 s: within every limit
    assert ok.trajectory.accelerations is not None
