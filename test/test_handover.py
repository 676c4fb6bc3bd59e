"""The hand-over against the JTC model over each hardware model, and against keep-until-stamp (issue 15, item 2).

The planner's side is emulated with the core only (planner, tracker, hand_over); the controller is the
model of Jazzy's joint_trajectory_controller (replace at receipt, bridge before point 0, one period ahead)
over the hardware models; the platform is checked with the tests' own forward kinematics.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT
from independent import independent_fk

from prrr_planner.core.execution.handover import continuation, hand_over, withdrawal
from prrr_planner.core.execution.hardware import ControlLoop, Hardware, HardwareConfig
from prrr_planner.core.execution.jtc import JointTrajectory as Message
from prrr_planner.core.execution.jtc import JointTrajectoryController, JtcParams
from prrr_planner.core.execution.spline import Trajectory, TrajectoryPoint
from prrr_planner.core.execution.tracker import JointReading, Tracker
from prrr_planner.core.motion import MotionSettings, RobotState, motion_for_plan
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle

MS = 1_000_000
T0 = 1_000_000 * MS                       # an absolute ROS time, ns
LEAD = 100 * MS                           # takeover_lead_ms
EARLY = 20 * MS                           # max_clock_offset_ms: the stamp is this far before publication
PERIOD = 10 * MS                          # the JTC's update period (100 Hz)


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz", time_budget=None,
                                        stagnation=20, seed=5)


def message(names, handover) -> Message:
    """The hand-over as the controller receives it (times rounded to ns, as on the wire)."""
    t = handover.trajectory
    points = [TrajectoryPoint(round(t.times[i] * 1e9), t.positions[i], t.velocities[i], t.accelerations[i])
              for i in range(len(t.times))]
    return Message(names, handover.stamp_ns, points)


def old_style_message(names, motion, takeover_ns) -> Message:
    """What the planner sent before the hand-over: the new motion only, stamped at its take-over."""
    points = [TrajectoryPoint(round(motion.times[i] * 1e9), motion.positions[i], motion.velocities[i],
                              motion.accelerations[i]) for i in range(len(motion.times))]
    return Message(names, takeover_ns, points)


def two_paths(planner):
    """Path A from rest, then path B sent while A runs: the planned timeline and what was sent, planner side."""
    robot = planner.robot
    home = RobotState.at_rest(robot)
    tracker = Tracker(robot)
    tracker.follow([JointReading(T0 - k * 50 * MS, home.joints, None) for k in (3, 2, 1, 0)])
    sent, settings = [], MotionSettings()
    published = T0
    for path in (circle((0.6, 0.45), 0.05, 40), circle((0.55, 0.5), 0.04, 30)):
        takeover = published + LEAD
        start = tracker.state_at(takeover)
        plan = planner.plan(path, tracker.state_at(published))
        motion = motion_for_plan(planner, plan, start, settings)
        assert motion.success, motion.message
        before = tracker.timeline.copy()
        ho = hand_over(robot, tracker.timeline, published - EARLY, takeover, motion.trajectory, tracker.hold_pose)
        tracker.send(ho.stamp_ns, takeover, ho.trajectory, published - 500 * MS)
        tracker.commit()
        sent.append(SimpleNamespace(published=published, handover=ho, motion=motion.trajectory, before=before))
        published = takeover + round(0.4 * motion.trajectory.duration * 1e9)      # B comes mid-motion of A
    return tracker.timeline, sent


@pytest.fixture(scope="module")
def scenario(planner):
    return two_paths(planner)


def run(planner, sent, config, state_interfaces, delay_ns, old_style=False, offset_ns=0):
    """The JTC over ``config`` receiving the two messages ``delay_ns`` after publication.

    ``offset_ns``: the controller's clock minus the planner's (the loop runs on the controller's clock).
    """
    names = planner.robot.config.joint_names
    home = RobotState.at_rest(planner.robot)
    start = T0 - 300 * MS
    jtc = JointTrajectoryController(JtcParams(joints=names, state_interfaces=state_interfaces))
    hw = Hardware(config, names, home.joints, start)
    loop = ControlLoop(jtc, hw, start, PERIOD)
    msgs = [old_style_message(names, s.motion, s.handover.takeover_ns) if old_style and k
            else message(names, s.handover) for k, s in enumerate(sent)]
    end = sent[-1].handover.stamp_ns + round(sent[-1].handover.trajectory.duration * 1e9) + 300 * MS
    return loop.run(end, [(s.published + delay_ns + offset_ns, m) for s, m in zip(sent, msgs)]), jtc


def planned_at(timeline, times_ns) -> np.ndarray:
    return np.array([timeline.sample(int(t)).positions for t in times_ns])


def reference_run(config, names, home, timeline, times_ns) -> np.ndarray:
    """The same hardware driven by the planned motion itself, one period ahead: its own tracking."""
    hw = Hardware(config, names, home, int(times_ns[0]) - PERIOD)
    out = []
    hw.write(SimpleNamespace(positions=timeline.sample(int(times_ns[0])).positions, velocities=None))
    for t in times_ns:
        hw.read(int(t))
        out.append(hw.positions.copy())
        hw.write(SimpleNamespace(positions=timeline.sample(int(t) + PERIOD).positions, velocities=None))
    return np.array(out)


@pytest.mark.parametrize("delay_ms", [0.5, 4.0, 15.0, 60.0])
def test_against_an_ideal_servo_with_velocity_state_the_robot_executes_the_planned_motion(planner, scenario, delay_ms):
    """Item 2: ≤ 1e-6 rad and 1 µm everywhere, whenever the message arrives before its take-over."""
    timeline, sent = scenario
    rec, jtc = run(planner, sent, HardwareConfig("ideal"), ("position", "velocity"), round(delay_ms * MS))
    assert not [line for line in jtc.log if line.level == "ERROR"]
    planned = planned_at(timeline, rec.times_ns)
    moving = rec.times_ns >= T0
    assert np.abs(rec.positions[moving] - planned[moving]).max() <= 1e-6
    cfg, home = planner.robot.config, RobotState.at_rest(planner.robot)
    fk_run = independent_fk(cfg, rec.positions[moving][::3], home.pose)
    fk_plan = independent_fk(cfg, planned[moving][::3], home.pose)
    assert np.abs(fk_run[:, :2] - fk_plan[:, :2]).max() <= 1e-6


@pytest.mark.parametrize("model, interfaces", [("lag", ("position", "velocity")), ("mock", ("position", "velocity")),
                                               ("ideal", ("position",)), ("lag", ("position",))])
def test_with_lag_mock_or_position_only_state_it_stays_within_the_hardware_s_own_tracking(planner, scenario, model,
                                                                                          interfaces):
    """Item 2: the JTC's commands are the planned motion one period ahead (no bridge, no velocity step)."""
    timeline, sent = scenario
    config = HardwareConfig(model, time_constant=0.01 if model == "lag" else 0.0, state_interfaces=interfaces)
    rec, _ = run(planner, sent, config, interfaces, 3 * MS)
    ahead = planned_at(timeline, rec.times_ns + PERIOD)
    assert np.abs(rec.commands - ahead).max() <= 1e-6
    names, home = planner.robot.config.joint_names, RobotState.at_rest(planner.robot).joints
    own = reference_run(config, names, home, timeline, rec.times_ns)
    planned = planned_at(timeline, rec.times_ns)
    assert np.abs(rec.positions - planned).max() <= np.abs(own - planned).max() + 1e-4


def test_without_the_continuation_position_only_state_makes_a_velocity_step(planner, scenario):
    """The failure the hand-over removes: an old-style message is bridged from velocity 0 (observation 1)."""
    timeline, sent = scenario
    rec, _ = run(planner, sent, HardwareConfig("ideal", state_interfaces=("position",)), ("position",), 3 * MS,
                 old_style=True)
    v = np.diff(rec.commands, axis=0) / (PERIOD * 1e-9)
    planned_v = np.diff(planned_at(timeline, rec.times_ns + PERIOD), axis=0) / (PERIOD * 1e-9)
    assert np.abs(v - planned_v).max() > 0.05


def test_a_controller_clock_behind_within_the_early_stamp_changes_nothing(planner, scenario):
    timeline, sent = scenario
    rec, _ = run(planner, sent, HardwareConfig("ideal", state_interfaces=("position",)), ("position",), 1 * MS,
                 offset_ns=-15 * MS)
    assert np.abs(rec.commands - planned_at(timeline, rec.times_ns + PERIOD)).max() <= 1e-6


def test_kept_until_its_stamp_the_old_motion_equals_the_new_message_there(planner, scenario):
    """Keep-until-stamp (ROS 1, Rolling): the old trajectory runs to the stamp, then the message.

    Sampled by the JTC model's own spline code, the message is the same motion from there to the take-over.
    """
    _, sent = scenario
    b = sent[1]
    msg = message(planner.robot.config.joint_names, b.handover)
    spline = Trajectory(msg.points, msg.stamp_ns)
    spline.set_point_before(msg.stamp_ns, msg.points[0])
    times = np.linspace(b.handover.stamp_ns, b.handover.takeover_ns, 97).astype(np.int64)
    jtc = np.array([spline.sample(int(t)).point.positions for t in times])
    old = planned_at(b.before, times)
    assert np.abs(jtc - old).max() <= 1e-9


def test_the_continuation_holds_the_running_waypoints_and_exact_ends(planner, scenario):
    timeline, sent = scenario
    b = sent[1]
    head = continuation(planner.robot, b.before, b.handover.stamp_ns, b.handover.takeover_ns)
    lead = (b.handover.takeover_ns - b.handover.stamp_ns) * 1e-9
    assert head.times[0] == 0.0 and head.times[-1] == pytest.approx(lead)
    assert b.handover.continuation_points == len(head.times) > 2
    end = b.before.sample(b.handover.takeover_ns)
    np.testing.assert_array_equal(head.positions[-1], end.positions)
    np.testing.assert_array_equal(b.handover.trajectory.positions[len(head.times) - 1], b.motion.positions[0])
    with pytest.raises(ValueError, match="does not begin"):
        hand_over(planner.robot, b.before, b.handover.stamp_ns, b.handover.takeover_ns + 37 * MS, b.motion)


def test_a_withdrawal_is_the_motion_before_to_its_end_and_the_jtc_runs_it_instead(planner, scenario):
    """Item 4: a trajectory given up on never runs after its withdrawal, whichever arrives in the same cycle."""
    _, sent = scenario
    b = sent[1]
    names = planner.robot.config.joint_names
    now = b.published + 50 * MS
    w = withdrawal(planner.robot, b.before, now - EARLY, now, now + LEAD)
    end_a = sent[0].handover.stamp_ns + round(sent[0].handover.trajectory.duration * 1e9)
    assert (now - EARLY) + round(w.times[-1] * 1e9) == end_a                # to the end of the running motion
    np.testing.assert_array_equal(w.velocities[-1], np.zeros(6))          # ends at rest: JTC accepts it
    withdrawn = Message(names, now - EARLY, [TrajectoryPoint(round(w.times[i] * 1e9), w.positions[i], w.velocities[i],
                                                             w.accelerations[i]) for i in range(len(w.times))])
    start = T0 - 300 * MS
    jtc = JointTrajectoryController(JtcParams(joints=names))
    loop = ControlLoop(jtc, Hardware(HardwareConfig("ideal"), names, RobotState.at_rest(planner.robot).joints, start),
                       start, PERIOD)
    end = end_a + 300 * MS
    rec = loop.run(end, [(sent[0].published + MS, message(names, sent[0].handover)),
                         (now + 2 * MS, message(names, b.handover)), (now + 2 * MS, withdrawn)])
    assert not [line for line in jtc.log if line.level == "ERROR"]
    assert np.abs(rec.positions - planned_at(b.before, rec.times_ns)).max() <= 1e-6    # path B never ran


def test_the_compiled_continuation_is_bitwise_the_numpy_one(planner, scenario):
    """Its waypoint poses by the compiled FK (stop_compiled.poses_by_fk): forward_kinematics_batch's, bit for bit."""
    _, sent = scenario
    robot, hold = planner.robot, RobotState.at_rest(planner.robot).pose
    pairs = []
    for b in sent:                      # from the held initial state (A), then mid-motion (B)
        pairs.append([hand_over(robot, b.before, b.handover.stamp_ns, b.handover.takeover_ns, b.motion, hold,
                                compiled=c).trajectory for c in (True, False)])
        now = b.published + 50 * MS
        pairs.append([withdrawal(robot, b.before, now - EARLY, now, now + LEAD, hold, compiled=c)
                      for c in (True, False)])
    for got, expected in pairs:
        assert got.poses is not None
        for name in ("times", "positions", "velocities", "accelerations", "poses"):
            assert getattr(got, name).tobytes() == getattr(expected, name).tobytes(), name
        assert got.reconfiguration_points == expected.reconfiguration_points
