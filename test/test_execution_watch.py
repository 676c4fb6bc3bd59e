"""The planner's reading of joint states (raw inbox, clock offset) and its confirmation of take-overs, without ROS."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from conftest import ROBOT_YAML

from prrr_planner.core.execution.handover import HandOver
from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.execution.tracker import JointReading, Tracker, Verdict
from prrr_planner.core.execution.trajectory import JointTrajectory
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.nodes.cdr import encode_joint_state
from prrr_planner.nodes.execution_watch import LATE, ExecutionWatch, Watched
from prrr_planner.nodes.joint_state_inbox import KEPT, KNOWN_NAMES, JointStateInbox
from prrr_planner.nodes.protocol import Execution, ShutDown

ROBOT = Robot.from_yaml(ROBOT_YAML)
NAMES = ROBOT.config.joint_names
MS = 1_000_000
T0 = 1_000_000 * MS
HOME = RobotState.at_rest(ROBOT).joints


def state_bytes(stamp_ns, positions, velocities=None, names=NAMES):
    return encode_joint_state(names, positions, velocities, "", divmod(int(stamp_ns), 1_000_000_000))


class FakeClock:
    def __init__(self, ns):
        self.ns = ns

    def __call__(self):
        return self.ns


def test_the_inbox_decodes_only_what_it_is_asked_for_in_the_robot_s_joint_order():
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    shuffled = tuple(reversed(NAMES)) + ("gripper",)
    inbox.put(state_bytes(T0 - MS, np.r_[HOME[::-1], 7.0], names=shuffled))
    reading = inbox.newest()
    np.testing.assert_array_equal(reading.positions, HOME)
    assert reading.velocities is None and reading.stamp_ns == T0 - MS


def test_nan_velocities_count_as_absent_and_foreign_or_garbled_states_are_skipped():
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    inbox.put(state_bytes(T0 - 3 * MS, HOME, np.full(6, np.nan)))
    inbox.put(state_bytes(T0 - 2 * MS, [1.0, 2.0], names=("a", "b")))
    inbox.put(b"\x00\x01\x00\x00garbage")
    inbox.put(state_bytes(T0 - MS, np.r_[np.nan, HOME[1:]]))
    readings = inbox.readings(1.0)
    assert len(readings) == 1 and readings[0].velocities is None
    assert inbox.foreign == 3


def test_a_foreign_state_decoded_by_two_threads_at_once_is_counted_once():
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    inbox.put(state_bytes(T0 - MS, [1.0, 2.0], names=("a", "b")))
    both_decoding = threading.Barrier(2, timeout=5.0)
    decode = inbox._reading

    def meeting(data):                        # each thread has seen the entry undecoded before either finishes
        both_decoding.wait()
        return decode(data)

    inbox._reading = meeting
    threads = [threading.Thread(target=inbox.newest) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10.0)
    assert inbox.foreign == 1 and inbox.newest() is None


def test_refresh_takes_what_waits_and_decodes_the_newest_ahead_of_a_plan():
    waiting = [(state_bytes(T0 - (40 - k) * MS, HOME + k * 1e-4), T0 - (40 - k) * MS + MS) for k in range(40)]
    taken = []

    def take():
        if not waiting:
            return None
        taken.append(waiting[0])
        return waiting.pop(0)

    inbox = JointStateInbox(NAMES, FakeClock(T0), take)
    decoded = []
    decode = inbox._reading
    inbox._reading = lambda data: decoded.append(data) or decode(data)
    inbox.refresh(newest=8)
    assert not waiting and len(taken) == 40                 # the subscription is drained
    assert decoded == [data for data, _ in taken[-8:][::-1]]  # only the newest 8, newest first
    readings = inbox.readings(1.0, window=0.0075)           # what a plan then asks for: already decoded
    assert [r.stamp_ns for r in readings] == [T0 - (40 - k) * MS for k in range(32, 40)]
    assert len(decoded) == 8
    np.testing.assert_array_equal(readings[-1].positions, HOME + 39 * 1e-4)


def test_the_clock_offset_is_the_smallest_gap_of_stamp_and_arrival():
    clock = FakeClock(T0)
    inbox = JointStateInbox(NAMES, clock)
    for k, delivery in enumerate((4, 1, 9, 2)):
        clock.ns = T0 + k * 10 * MS
        inbox.put(state_bytes(clock.ns - delivery * MS - 30 * MS, HOME))    # the controller 30 ms behind
    assert inbox.clock_offset_ns() == 31 * MS
    ahead = JointStateInbox(NAMES, FakeClock(T0))
    ahead.put(state_bytes(T0 + 25 * MS, HOME))
    assert ahead.clock_offset_ns() == -25 * MS


def test_reading_at_or_after_waits_for_a_later_stamp():
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    inbox.put(state_bytes(T0, HOME))
    later = threading.Timer(0.05, lambda: inbox.put(state_bytes(T0 + 20 * MS, HOME)))
    later.start()
    reading = inbox.reading_at_or_after(T0 + 10 * MS, timeout=5.0)
    later.join()
    assert reading is not None and reading.stamp_ns == T0 + 20 * MS
    assert inbox.reading_at_or_after(T0 + 50 * MS, timeout=0.05) is None


def moving_away(duration=0.5):
    """From home, the first revolute joint turns 0.1 rad over ``duration`` s (no platform motion needed)."""
    end = HOME + np.r_[0, 0, 0, 0.1, 0, 0]
    t = np.linspace(0.0, duration, 11)
    s = 3 * (t / duration) ** 2 - 2 * (t / duration) ** 3
    return JointTrajectory(t, HOME + np.outer(s, end - HOME), np.gradient(HOME + np.outer(s, end - HOME), t, axis=0))


def setup(confirmations):
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    tracker = Tracker(ROBOT)
    tracker.follow([JointReading(T0 - k * 50 * MS, HOME, None) for k in (3, 2, 1, 0)])
    traj = moving_away()
    takeover = T0 + 100 * MS
    tracker.send(takeover, takeover, traj, T0 - 500 * MS)
    watch = ExecutionWatch(tracker, inbox, lambda *a: confirmations.append(a))
    sent = Watched(1, "k", takeover + round(traj.duration * 1e9))
    return inbox, tracker, watch, traj, HandOver(takeover, takeover, traj, 1), sent


def feed(inbox, traj, takeover, follows_new: bool, until_ms=400):
    for ms in range(0, until_ms, 10):
        t = takeover + ms * MS
        q = traj.sample(ms * 1e-3).positions[0] if follows_new else HOME
        inbox.put(state_bytes(t, q, np.zeros(6)))          # mock hardware: velocity reads 0


@pytest.mark.parametrize("follows_new, expected", [(True, Verdict.TAKEN_OVER), (False, Verdict.NOT_EXECUTED)])
def test_confirm_reads_the_verdict_from_the_joint_states(follows_new, expected):
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    feed(inbox, traj, handover.takeover_ns, follows_new, until_ms=700)    # past its end: it can no longer run
    assert watch.confirm(sent, handover, 1.0, lambda: False) is expected
    assert found[-1][1] is (Execution.TAKEN_OVER if follows_new else Execution.NOT_EXECUTED)
    assert tracker.sent is None


def test_a_refusal_heard_on_diagnostics_never_makes_ok_by_itself_and_an_accepting_one_never_either():
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    feed(inbox, traj, handover.takeover_ns, False, until_ms=300)   # the robot stays: whatever anyone says
    assert watch.confirm(sent, handover, 0.2, lambda: False) is None          # it may still arrive and run
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    feed(inbox, traj, handover.takeover_ns, False, until_ms=300)
    assert watch.confirm(sent, handover, 1.0, lambda: True) is Verdict.NOT_EXECUTED   # refused, and it stays
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    feed(inbox, traj, handover.takeover_ns, True)
    assert watch.confirm(sent, handover, 1.0, lambda: True) is Verdict.TAKEN_OVER   # a false "refused": still ok


def test_without_joint_states_it_is_unconfirmed_and_reported_if_it_runs_after_all():
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    started = time.monotonic()
    assert watch.confirm(sent, handover, 0.1, lambda: False) is None
    assert time.monotonic() - started < 2.0
    assert found[-1][1] is Execution.UNCONFIRMED and watch.active
    watch.look(JointReading(handover.takeover_ns + 300 * MS, traj.sample(0.3).positions[0], None))
    assert found[-1][1] is Execution.RUNS_AFTER_ALL and not watch.active


def test_a_path_taken_over_is_watched_until_done_or_deviated():
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    feed(inbox, traj, handover.takeover_ns, True, until_ms=200)
    watch.confirm(sent, handover, 1.0, lambda: False)
    end = traj.positions[-1]
    watch.look(JointReading(handover.takeover_ns + 700 * MS, end, None))
    assert found[-1][1] is Execution.DONE and not watch.active
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    feed(inbox, traj, handover.takeover_ns, True, until_ms=200)
    watch.confirm(sent, handover, 1.0, lambda: False)
    watch.look(JointReading(handover.takeover_ns + 300 * MS, traj.sample(0.3).positions[0] + 0.01, None))
    assert found[-1][1] is Execution.DEVIATED


def test_readings_within_a_window_before_the_newest_are_the_only_ones_decoded():
    clock = FakeClock(T0)
    inbox = JointStateInbox(NAMES, clock)
    for k in range(10):
        inbox.put(state_bytes(T0 + k * 50 * MS, HOME), received_ns=T0 + k * 50 * MS)
    clock.ns = T0 + 460 * MS
    got = inbox.readings(1.0, 0.1)
    assert [r.stamp_ns for r in got] == [T0 + k * 50 * MS for k in (7, 8, 9)]
    assert inbox.readings(0.3)[0].stamp_ns == T0 + 200 * MS                 # max_age alone
    assert inbox.foreign == 0 and sum(e.decoded for e in inbox._entries) == 6


@pytest.mark.parametrize("stall_from_ms, expected", [(-500, LATE), (30, Verdict.TAKEN_OVER)])
def test_joint_states_after_a_stalled_cycle_tell_nothing_until_the_lag_has_passed(stall_from_ms, expected):
    """After SIGCONT the first readings still hold the old command: they must not decide (issue 15, 10).

    A stall across the take-over makes the controller enter the trajectory mid-way: taken over late (an
    error that runs); one after the take-over does not.
    """
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    takeover = handover.takeover_ns
    if stall_from_ms > 0:
        for ms in range(0, stall_from_ms + 1, 10):
            inbox.put(state_bytes(takeover + ms * MS, traj.sample(ms * 1e-3).positions[0]))
    else:
        inbox.put(state_bytes(takeover + stall_from_ms * MS, HOME))      # the last reading before the stall
    for ms in (100, 110):                                              # stale positions, fresh stamps
        inbox.put(state_bytes(takeover + ms * MS, HOME + 0.05))
    for ms in range(140, 400, 10):                                     # then it runs the new motion
        inbox.put(state_bytes(takeover + ms * MS, traj.sample(ms * 1e-3).positions[0]))
    assert watch.confirm(sent, handover, 1.0, lambda: False) == expected
    late = expected == LATE
    assert (found[-1][1] is Execution.TAKEN_OVER_LATE) == late and tracker.sent is None


def test_a_late_cycle_across_the_take_over_before_the_motions_part_is_taken_over():
    """One late controller cycle (32 ms) across the take-over, before the motions part: ok, not taken over late.

    The new motion is still within state_tolerance of the old one when the controller resumes, so entering
    it mid-way is no jump.
    """
    found = []
    inbox, tracker, watch, traj, handover, sent = setup(found)
    takeover = handover.takeover_ns
    for ms in range(-102, -11, 10):
        inbox.put(state_bytes(takeover + ms * MS, HOME))
    for ms in range(20, 400, 10):                                      # the late cycle, then the new motion
        inbox.put(state_bytes(takeover + ms * MS, traj.sample(ms * 1e-3).positions[0]))
    assert not tracker.parted_between(takeover - 12 * MS, takeover + 20 * MS)       # the premise
    assert tracker.parted_between(takeover - 12 * MS, takeover + 300 * MS)
    assert watch.confirm(sent, handover, 1.0, lambda: False) is Verdict.TAKEN_OVER
    assert found[-1][1] is Execution.TAKEN_OVER and tracker.sent is None


@pytest.mark.parametrize("after_stall_s, expected", [(1.5, LATE), (0.0, None)])
def test_after_a_stall_across_the_take_over_the_wait_starts_again_when_the_controller_is_back(after_stall_s, expected):
    """A trajectory sent during a stall arrives only when DDS repairs it, after the resume: it is still seen run.

    The joint states come back on the old motion (the trajectory has not arrived); the new one shows only
    after the original wait has passed. With the wait counted again from the resume the verdict is taken over
    late (it runs); without, the path would be given up on while its trajectory is about to run.
    """
    found = []
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    tracker = Tracker(ROBOT)
    tracker.follow([JointReading(T0 - k * 50 * MS, HOME, None) for k in (3, 2, 1, 0)])
    traj = moving_away(3.0)
    takeover = T0 + 100 * MS
    tracker.send(takeover, takeover, traj, T0 - 500 * MS)
    watch = ExecutionWatch(tracker, inbox, lambda *a: found.append(a))
    sent = Watched(1, "k", takeover + round(traj.duration * 1e9))
    inbox.put(state_bytes(takeover - 500 * MS, HOME))                   # the last one before the stall
    for ms in range(1000, 1301, 10):                                   # back, still on the old motion
        inbox.put(state_bytes(takeover + ms * MS, HOME))

    def arrives():                                                     # then it enters the trajectory mid-way
        for ms in range(1400, 1800, 10):
            inbox.put(state_bytes(takeover + ms * MS, traj.sample(ms * 1e-3).positions[0]))
    later = threading.Timer(0.5, arrives)
    later.start()
    try:
        got = watch.confirm(sent, HandOver(takeover, takeover, traj, 1), 0.2, lambda: False,
                            after_stall_s=after_stall_s)
    finally:
        later.join()
    assert got == expected
    assert found[-1][1] is (Execution.TAKEN_OVER_LATE if expected == LATE else Execution.UNCONFIRMED)


def test_readings_are_the_window_whatever_the_order_of_the_arrival_times():
    """Arrival times that go back now and then (another path through the network): still exactly the window."""
    clock = FakeClock(T0)
    inbox = JointStateInbox(NAMES, clock)
    arrivals, early = [], {40: 25 * MS, 41: 5 * MS, 200: 45 * MS}
    for k in range(3 * KEPT):
        received = T0 + k * 10 * MS - early.get(k, 0)
        inbox.put(state_bytes(received - MS, HOME + k * 1e-6), received_ns=received)
        arrivals.append(received)
        clock.ns = T0 + k * 10 * MS + 2 * MS
        kept = arrivals[-KEPT:]
        for max_age, window in ((0.3, 0.15), (0.05, None), (1.0, 0.0601)):
            span = max_age if window is None else min(max_age, window)
            expected = [r - MS for r in kept if clock.ns - r <= max_age * 1e9 and kept[-1] - r <= span * 1e9]
            assert [r.stamp_ns for r in inbox.readings(max_age, window)] == expected
    assert inbox.foreign == 0


def test_joint_name_orders_are_remembered_boundedly():
    inbox = JointStateInbox(NAMES, FakeClock(T0))
    for k in range(3 * KNOWN_NAMES):                       # someone else's ever new names: never this robot's
        inbox.put(state_bytes(T0 - 2 * MS, [0.0], names=(f"joint_{k}",)))
    inbox.put(state_bytes(T0 - MS, np.r_[HOME[::-1], 7.0], names=(*NAMES[::-1], "gripper")))
    readings = inbox.readings(1.0)
    assert len(readings) == 1 and inbox.foreign == 3 * KNOWN_NAMES
    np.testing.assert_array_equal(readings[0].positions, HOME)
    assert len(inbox._orders) <= KNOWN_NAMES


def test_a_wait_for_joint_states_ends_at_once_when_the_node_stops():
    running = [True]
    inbox = JointStateInbox(NAMES, FakeClock(T0), lambda: None, running=lambda: running[0])
    threading.Timer(0.05, lambda: running.__setitem__(0, False)).start()
    t0 = time.monotonic()
    with pytest.raises(ShutDown):
        inbox.reading_at_or_after(T0, timeout=10.0)           # none come: it would wait the whole 10 s
    assert time.monotonic() - t0 < 2.0
