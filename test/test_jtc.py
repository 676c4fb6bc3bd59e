"""The JTC model against ros2_controllers' own tests (jazzy) and against what issue 15 observed.

Tests named after a JTC test restate the expectations of
``joint_trajectory_controller/test/test_trajectory_controller.cpp`` (fixture:
``test_trajectory_controller_utils.hpp``: joints joint1..3 at 1.1, 2.1, 3.1, 100 Hz,
``allow_nonzero_velocity_at_trajectory_end`` true unless the test sets it, COMMON_THRESHOLD 1e-3).
"""

from __future__ import annotations

import gc
import weakref
from dataclasses import dataclass, replace

import numpy as np
import pytest

from prrr_planner.core.execution.jtc import (
    Constraints,
    JointConstraints,
    JointTrajectory,
    JointTrajectoryController,
    JtcParams,
    validate,
)
from prrr_planner.core.execution.spline import TrajectoryPoint, interpolate_between_points

S = 1_000_000_000
MS = 1_000_000
T0 = 1_000 * S
NAMES = ("joint1", "joint2", "joint3")
INITIAL = np.array([1.1, 2.1, 3.1])
COMMON_THRESHOLD = 1e-3


@dataclass
class State:
    """State interfaces set by the test (the fixture's separate command and state values)."""

    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: None = None


def params(**kw) -> JtcParams:
    kw.setdefault("allow_nonzero_velocity_at_trajectory_end", True)
    return JtcParams(joints=NAMES, **kw)


def msg(points, stamp_ns=0, names=NAMES) -> JointTrajectory:
    return JointTrajectory(names, stamp_ns, points)


def published(step_ns, positions, velocities=None, stamp_ns=0) -> JointTrajectory:
    """The fixture's ``publish``: point k at (k + 1) * step."""
    vel = velocities or [None] * len(positions)
    return msg([TrajectoryPoint((k + 1) * step_ns, p, v) for k, (p, v) in enumerate(zip(positions, vel))], stamp_ns)


def run(c, state, t_ns, duration_ns, mirror=False):
    """The fixture's ``updateControllerAsync``: update every 10 ms from t to t + duration inclusive."""
    end = t_ns + duration_ns
    cmd = None
    while t_ns <= end:
        cmd = c.update(t_ns, state)
        if mirror:             # ideal hardware: state = command
            state.positions = cmd.positions.copy()
            if state.velocities is not None:
                state.velocities = np.zeros(3) if cmd.velocities is None else cmd.velocities.copy()
        t_ns += 10 * MS
    return cmd, end


def activated(p, state=None):
    c = JointTrajectoryController(p)
    state = state or State(INITIAL.copy(), np.zeros(3) if "velocity" in p.state_interfaces else None)
    c.activate(T0, state)
    return c, state


GOOD = msg([TrajectoryPoint(250 * MS, [1.0, 2.0, 3.0], [-1.0, -2.0, -3.0])])


def test_invalid_message():
    """invalid_message: each refusal, with the line JTC logs."""
    p = params()
    assert validate(GOOD, p, T0).ok
    cases = {
        "Incoming joint bad_name doesn't match": replace(GOOD, joint_names=("bad_name", "joint2", "joint3")),
        "Empty trajectory received.": replace(GOOD, points=()),
        "positions (0) at point #0": msg([TrajectoryPoint(250 * MS, [], [-1.0, -2.0, -3.0])]),
        "positions (2) at point #0": msg([TrajectoryPoint(250 * MS, [1.0, 2.0], [-1.0, -2.0, -3.0])]),
        "positions (4) at point #0": msg([TrajectoryPoint(250 * MS, [1, 2, 3, 4.0], [-1.0, -2.0, -3.0])]),
        "velocities (2) at point #0": msg([TrajectoryPoint(250 * MS, [1.0, 2.0, 3.0], [1.0, 2.0])]),
        "accelerations (2) at point #0": msg([TrajectoryPoint(250 * MS, [1.0, 2.0, 3.0], [], [1.0, 2.0])]),
        "only supported for controllers using the 'effort'": msg([GOOD.points[0].replace(effort=[1.0, 2.0, 3.0])]),
        "not strictly increasing, it is 0.250000 and 0.250000": replace(GOOD, points=GOOD.points * 2),
        "that ends in the past": replace(GOOD, stamp_ns=1),
    }
    for reason, m in cases.items():
        result = validate(m, p, T0)
        assert not result.ok and reason in result.reason, (reason, result.reason)
    one_name = replace(GOOD, joint_names=("bad_name",))
    assert validate(one_name, p, T0).reason == "Joints on incoming trajectory don't match the controller joints."
    future = msg([TrajectoryPoint(10 * S, [1.0, 2.0, 3.0], [-1.0, -2.0, -3.0])], stamp_ns=T0)
    assert validate(future, p, T0).ok                                      # end time in the future


def test_expect_invalid_when_message_with_nonzero_end_velocity_and_when_param_false():
    p = params(allow_nonzero_velocity_at_trajectory_end=False)
    assert validate(msg([]), p, T0).reason == "Empty trajectory received."
    r = validate(GOOD, p, T0)
    assert not r.ok
    assert r.reason == "Velocity of last trajectory point of joint joint1 is not zero: -1.000000000000000"
    ok_end = msg([GOOD.points[0], TrajectoryPoint(S, [1.0, 2.0, 3.0], [1e-8, 0.0, 0.0])])
    assert validate(ok_end, p, T0).ok                                     # |v| <= float epsilon is zero


def test_what_jtc_accepts_that_our_simulated_controller_refused():
    """Issue 15, 7: what JTC accepts that our simulated controller refused.

    NaN positions, duplicate names, velocities on some points only, a stamp in the past whose end has
    not passed, a NaN last velocity.
    """
    p = params(allow_nonzero_velocity_at_trajectory_end=False)
    nan = msg([TrajectoryPoint(S, [np.nan, 2.0, 3.0])])
    dup = msg([TrajectoryPoint(S, [1.0, 2.0, 3.0])], names=("joint1", "joint1", "joint3"))
    some = msg([TrajectoryPoint(S, [1.0, 2.0, 3.0], [0.1, 0.1, 0.1]), TrajectoryPoint(2 * S, [1.5, 2.0, 3.0])])
    past = msg([TrajectoryPoint(0, [1.0, 2.0, 3.0]), TrajectoryPoint(S, [1.5, 2.0, 3.0])], stamp_ns=T0 - S // 2)
    nan_end = msg([TrajectoryPoint(S, [1.0, 2.0, 3.0], [np.nan, 0.0, 0.0])])
    for m in (nan, dup, some, past, nan_end):
        assert validate(m, p, T0).ok
    assert not validate(past, p, T0 + S + 1).ok                         # once its end has passed


def test_duplicate_names_leave_a_joint_to_jtc_s_static_remap_buffer():
    c, state = activated(params())
    c.receive(msg([TrajectoryPoint(S, [5.0, 6.0, 7.0])], names=("joint1", "joint1", "joint3")), T0)
    c.update(T0 + 10 * MS, state)
    local = c.trajectory.points[0].positions
    assert local[0] == 6.0 and local[2] == 7.0 and local[1] == 0.0      # joint2: the buffer's (never written)


def test_hold_on_startup():
    c, state = activated(params())
    cmd, _ = run(c, state, T0 + 10 * MS, 250 * MS, mirror=True)
    np.testing.assert_allclose(cmd.positions, INITIAL, atol=COMMON_THRESHOLD)
    assert len(c.trajectory.points) == 1 and c.holding


def test_no_timeout_and_timeout():
    """no_timeout, timeout: a trajectory runs on at its last point; with cmd_timeout it ends in a hold."""
    points = [[3.3, 4.4, 6.6], [7.7, 8.8, 9.9], [10.10, 11.11, 12.12]]
    vels = [[0.01] * 3, [0.05] * 3, [0.06] * 3]
    c, state = activated(params())
    c.receive(published(250 * MS, points, vels), T0)
    run(c, state, T0 + 10 * MS, 1000 * MS, mirror=True)
    assert len(c.trajectory.points) == 3
    np.testing.assert_allclose(c.state_desired.positions, points[2], atol=1e-2)
    c, state = activated(params(cmd_timeout=0.1))
    c.receive(published(250 * MS, points, vels), T0)
    _, t = run(c, state, T0 + 10 * MS, 750 * MS, mirror=True)
    assert len(c.trajectory.points) == 3
    cmd, _ = run(c, state, t + 10 * MS, 250 * MS, mirror=True)
    assert len(c.trajectory.points) == 1 and c.holding
    np.testing.assert_allclose(cmd.positions, points[2], atol=COMMON_THRESHOLD)
    assert any(line.text == "Aborted due to command timeout" for line in c.log)


def test_state_tolerances_fail():
    """test_state_tolerances_fail: a path violation holds the position read (the state never moved)."""
    tol = Constraints(joints={j: JointConstraints(trajectory=0.0001) for j in NAMES})
    c, state = activated(params(constraints=tol))
    c.receive(published(100 * MS, [[3.3, 4.4, 5.5], [7.7, 8.8, 9.9], [10.10, 11.11, 12.12]]), T0)
    cmd, _ = run(c, state, T0 + 10 * MS, 100 * MS)
    np.testing.assert_allclose(cmd.positions, INITIAL, atol=COMMON_THRESHOLD)
    assert c.holding and c.log[0].text == "Holding position due to state tolerance violation"


def test_goal_tolerances_fail():
    """test_goal_tolerances_fail: goal missed goal_time after the end: hold; then it holds whatever happens."""
    tol = Constraints(goal_time=0.000001, joints={j: JointConstraints(goal=0.1) for j in NAMES})
    c, state = activated(params(constraints=tol))
    c.receive(published(100 * MS, [[3.3, 4.4, 5.5], [7.7, 8.8, 9.9], [10.10, 11.11, 12.12]]), T0)
    cmd, t = run(c, state, T0 + 10 * MS, 400 * MS)
    np.testing.assert_allclose(cmd.positions, INITIAL, atol=COMMON_THRESHOLD)
    assert any(line.text == "Exceeded goal_time_tolerance: holding position..." for line in c.log)
    state.positions = np.array([-3.3, 2.1, 3.1])
    cmd, _ = run(c, state, t + 10 * MS, 100 * MS)
    np.testing.assert_allclose(cmd.positions, INITIAL, atol=COMMON_THRESHOLD)


@pytest.mark.parametrize("from_desired", [False, True])
def test_jump_when_state_tracking_error_updated_and_not(from_desired):
    """test_(no_)jump_when_state_tracking_error_(not_)updated: where the bridge starts.

    At the read state (a jump back towards it), or at the last command with interpolate_from_desired_state.
    """
    first, second = np.array([3.3, 4.4, 5.5]), np.array([6.6, 8.8, 11.0])
    c, state = activated(params(interpolate_from_desired_state=from_desired))
    c.receive(msg([TrajectoryPoint(S, first)]), T0)
    cmd, t = run(c, state, T0 + 10 * MS, 1100 * MS)
    assert state.positions[0] == pytest.approx(1.1) and cmd.positions[0] == pytest.approx(first[0], abs=1e-3)
    state.positions = np.array([first[0] - 0.3, 2.1, 3.1])
    c.receive(msg([TrajectoryPoint(S, second)]), t)
    start = first[0] if from_desired else state.positions[0]
    for k in range(3):
        cmd = c.update(t + (k + 1) * 10 * MS, state)
        if k == 0:
            assert cmd.positions[0] == pytest.approx(start + (second[0] - start) * 0.01, abs=0.1)
        assert (first[0] if from_desired else state.positions[0]) < cmd.positions[0]
        assert cmd.positions[0] < (second[0] if from_desired else first[0])
    cmd, _ = run(c, state, t + 40 * MS, 1100 * MS)
    assert cmd.positions[0] == pytest.approx(second[0], abs=COMMON_THRESHOLD)


def test_the_command_is_the_trajectory_one_period_ahead():
    c, state = activated(params(update_rate=50))
    m = msg([TrajectoryPoint(0, INITIAL), TrajectoryPoint(S, INITIAL + 1.0)], stamp_ns=T0 + 100 * MS)
    c.receive(m, T0)
    t = T0 + 200 * MS
    cmd = c.update(t, state)      # first sample: the stamp is in the past -> entered mid-way, 20 ms ahead
    np.testing.assert_allclose(cmd.positions, INITIAL + 0.12, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.state_desired.positions, INITIAL + 0.1, rtol=0, atol=1e-12)


def test_a_replaced_trajectory_runs_the_hermite_bridge_from_the_read_state_until_its_stamp():
    """Issue 15, 1: replacement at the update after receipt, then the bridge until point 0.

    Until point 0 the controller runs the cubic Hermite from the state read at that update (position +
    measured velocity), not the old trajectory.
    """
    c, state = activated(params())
    old = msg([TrajectoryPoint(0, INITIAL), TrajectoryPoint(2 * S, INITIAL + 1.0, [0.5] * 3)])
    c.receive(old, T0)
    run(c, state, T0 + 10 * MS, 500 * MS, mirror=True)
    t = T0 + 520 * MS
    read = State(state.positions + 1e-3, np.full(3, 0.42))               # what the hardware reports
    new = msg([TrajectoryPoint(0, INITIAL + 0.3, [0.5] * 3), TrajectoryPoint(S, INITIAL + 0.8, [0.5] * 3)],
              stamp_ns=t + 200 * MS)
    c.receive(new, t - 5 * MS)
    before = TrajectoryPoint(0, read.positions, read.velocities)
    for k in range(3):
        now = t + k * 10 * MS
        cmd = c.update(now, read if k == 0 else state)
        bridge = interpolate_between_points(t, before, t + 200 * MS, new.points[0], now + 10 * MS)
        np.testing.assert_array_equal(cmd.positions, bridge.positions)
    assert c.state_desired.velocities[0] != pytest.approx(0.5)            # not the old trajectory's


def test_without_velocity_state_the_bridge_starts_at_rest():
    """Issue 15, 1: position-only state (or velocity 0 read): the bridge starts with velocity 0."""
    c, state = activated(params(state_interfaces=("position",)))
    new = msg([TrajectoryPoint(100 * MS, INITIAL + 0.05, [0.5] * 3)], stamp_ns=T0 + 10 * MS)
    c.receive(new, T0)
    c.update(T0 + 10 * MS, State(INITIAL, np.full(3, 0.5)))              # a velocity read is ignored
    assert c.trajectory.state_before.velocities.tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_array_equal(c.state_desired.velocities, np.zeros(3))


def test_a_first_point_after_time_zero_is_bridged_from_the_update_after_receipt_not_from_the_stamp():
    """Issue 15, 7: stamp 0 starts "now" (the first update), point 0 at time_from_start after it."""
    c, state = activated(params())
    c.receive(msg([TrajectoryPoint(500 * MS, INITIAL + 1.0)]), T0 + 3 * MS)
    c.update(T0 + 10 * MS, state)
    assert c.trajectory.start_ns == T0 + 10 * MS and c.trajectory.time_before_ns == T0 + 10 * MS


def test_a_violation_holds_and_a_new_message_moves_again():
    tol = Constraints(joints={j: JointConstraints(trajectory=0.01) for j in NAMES})
    c, state = activated(params(constraints=tol))
    c.receive(msg([TrajectoryPoint(S, INITIAL + 1.0)]), T0)
    c.update(T0 + 10 * MS, state)
    off = State(INITIAL - 0.02, np.zeros(3))
    not_written = c.update(T0 + 20 * MS, off)
    assert not not_written.written and c.holding
    hold = c.update(T0 + 30 * MS, state)
    np.testing.assert_array_equal(hold.positions, off.positions)        # the position read in the violation
    assert c.receive(msg([TrajectoryPoint(S, INITIAL + 1.0)]), T0 + 35 * MS).ok and not c.holding
    assert c.update(T0 + 40 * MS, state).positions[0] > INITIAL[0]


def test_stopped_velocity_tolerance_needs_a_velocity_command_interface():
    """compute_error_for_joint: with a position-only command the velocity error stays 0."""
    tol = Constraints(goal_time=0.05, stopped_velocity_tolerance=0.01)
    for interfaces, holds in ((("position",), False), (("position", "velocity"), True)):
        c, state = activated(params(command_interfaces=interfaces, constraints=tol))
        c.receive(msg([TrajectoryPoint(20 * MS, INITIAL)]), T0)
        moving = State(INITIAL, np.full(3, 0.5))
        for k in range(1, 12):
            c.update(T0 + k * 10 * MS, moving)
        assert c.holding is holds


def test_positions_and_accelerations_without_velocities_command_zero():
    """trajectory.cpp: accelerations on both ends but no velocities runs no spline branch: positions 0.

    JTC accepts such a message; the bridge to it (and every segment of it) commands position 0.
    """
    c, state = activated(params())
    m = msg([TrajectoryPoint(500 * MS, INITIAL + 0.1, [], [0.0] * 3), TrajectoryPoint(S, INITIAL + 0.2, [], [0.0] * 3)])
    assert c.receive(m, T0).ok
    cmd = c.update(T0 + 10 * MS, state)
    np.testing.assert_array_equal(cmd.positions, np.zeros(3))


def test_each_update_says_what_it_took_over_and_whether_it_passed_the_last_point():
    """The node's diagnostics read these: the message taken over in this update, and "done"."""
    c, state = activated(params())
    assert c.taken_over is None and c.past_last_point                   # holding since the activation
    c.update(T0 + 10 * MS, state)
    hold = c.taken_over                                                 # the activation's hold, at the first update
    assert hold is not None and hold.stamp_ns == 0 and len(hold.points) == 1
    c.update(T0 + 15 * MS, state)
    assert c.taken_over is None
    good = published(100 * MS, [[1.2, 2.2, 3.2], [1.3, 2.3, 3.3]])
    c.receive(good, T0 + 15 * MS)
    c.update(T0 + 20 * MS, state)
    assert c.taken_over is good and not c.past_last_point
    c.update(T0 + 30 * MS, state)
    assert c.taken_over is None and not c.past_last_point               # the same trajectory runs on
    t = T0 + 30 * MS
    while not c.past_last_point:
        t += 10 * MS
        c.update(t, state)
    # Taken over at T0 + 20 ms: the last point at + 200 ms; the command one period ahead reaches it 10 ms early.
    assert t == T0 + 210 * MS
    first, second = published(100 * MS, [[1.0, 2.0, 3.0]]), published(100 * MS, [[1.1, 2.0, 3.0]])
    c.receive(first, t + 1 * MS)
    c.receive(second, t + 2 * MS)
    c.update(t + 10 * MS, state)
    assert c.taken_over is second                                       # replaced before any update took it


def test_a_message_prepared_beforehand_runs_as_if_reordered_in_the_update():
    """The node reorders off the control cycle (prepare); the trajectory and JTC's remap buffer are the same."""
    reordered = msg([TrajectoryPoint(S, [3.0, 2.0, 1.0], [0.3, 0.2, 0.1]), TrajectoryPoint(2 * S, [6.0, 5.0, 4.0])],
                    names=tuple(reversed(NAMES)))
    duplicates = msg([TrajectoryPoint(3 * S, [9.0, 8.0, 7.0])], names=("joint1", "joint1", "joint3"))
    runs = []
    for prepare in (False, True):
        c, state = activated(params())
        c.receive(reordered, T0, c.prepare(reordered) if prepare else None)
        c.update(T0 + 10 * MS, state)
        first = [p.positions.copy() for p in c.trajectory.points] + [c.trajectory.points[0].velocities.copy()]
        c.receive(duplicates, T0 + 20 * MS)
        c.update(T0 + 30 * MS, state)
        runs.append(first + [c.trajectory.points[0].positions.copy()])
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(runs[1][0], [1.0, 2.0, 3.0])
    assert activated(params())[0].prepare(duplicates) is None          # left to the update, as JTC does
    assert activated(params())[0].prepare(msg([])) is None             # JTC refuses it in receive


def test_a_message_validated_beforehand_is_taken_or_refused_as_if_validated_in_the_cycle():
    """The node validates on its decoder thread at the receipt time; the cycle then takes that result as JTC's."""
    good = published(100 * MS, [[1.2, 2.2, 3.2], [1.3, 2.3, 3.3]])
    late = published(100 * MS, [[1.2, 2.2, 3.2]], stamp_ns=T0 - S)          # ends before its receipt
    moving_end = published(100 * MS, [[1.2, 2.2, 3.2]], velocities=[[0.0, 0.1, 0.0]])
    runs = []
    for beforehand in (False, True):
        c, state = activated(params(allow_nonzero_velocity_at_trajectory_end=False))
        out = []
        for i, m in enumerate((good, late, moving_end)):
            t = T0 + (20 * i + 5) * MS
            out.append(c.receive(m, t, None, validate(m, c.params, t) if beforehand else None))
            out.append([line.text for line in c.log])
            c.update(t + 5 * MS, state)
            out.append((c.taken_over is m, c.trajectory.points[-1].positions.copy()))
        runs.append(out)
    assert runs[0][0].ok and not runs[0][3].ok and not runs[0][6].ok
    assert "ends in the past" in runs[0][3].reason and "is not zero" in runs[0][6].reason
    for a, b in zip(*runs):
        if isinstance(a, tuple):
            assert a[0] == b[0]
            np.testing.assert_array_equal(a[1], b[1])
        else:
            assert a == b


def test_a_message_prepared_beforehand_is_not_kept_once_a_hold_replaced_it():
    """The node frees a replaced message off the control cycle; the controller must then hold no reference."""
    points = [[3.3, 4.4, 6.6], [7.7, 8.8, 9.9], [10.10, 11.11, 12.12]]
    c, state = activated(params(cmd_timeout=0.1))
    m = published(250 * MS, points, [[0.01] * 3, [0.05] * 3, [0.06] * 3])
    prepared = c.prepare(m)
    gone = [weakref.ref(m), weakref.ref(prepared[1])]
    c.receive(m, T0, prepared)
    del m, prepared
    run(c, state, T0 + 10 * MS, 1000 * MS, mirror=True)
    assert c.holding and len(c.trajectory.points) == 1                   # the command timeout's hold
    gc.collect()
    assert [ref() for ref in gone] == [None, None]
