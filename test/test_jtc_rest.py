"""The JTC model's update at rest (computed once, then only its clocks advance) against the full update.

The reference is the same controller with the shortcut off: both run the same cycles over the same
hardware, and after every update each attribute JTC exposes must be bit for bit the same. The
scenarios cover what ends a rest (a message, a reading that moves, the clock going back) and what must
keep a robot at rest on the full update (cmd_timeout and goal_time, noise).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from prrr_planner.core.execution.hardware import ControlLoop, Hardware, HardwareConfig
from prrr_planner.core.execution.jtc import (
    Constraints,
    JointConstraints,
    JointTrajectory,
    JointTrajectoryController,
    JtcParams,
)
from prrr_planner.core.execution.spline import TrajectoryPoint

MS = 1_000_000
S = 1_000 * MS
T0 = 70 * S
NAMES = ("a", "b", "c")
HOME = np.array([0.1, -0.2, 0.3])


class FullUpdate(JointTrajectoryController):
    """The reference: every update computed in full."""

    def _update_at_rest(self, period_ns, now_ns, state):
        return False


class Counted(JointTrajectoryController):
    """The model, counting the updates it took at rest."""

    rests = 0

    def _update_at_rest(self, period_ns, now_ns, state):
        taken = super()._update_at_rest(period_ns, now_ns, state)
        self.rests += taken
        return taken


def point_bits(p: TrajectoryPoint | None):
    if p is None:
        return None
    return (p.time_from_start_ns, *(getattr(p, f).tobytes() for f in ("positions", "velocities", "accelerations",
                                                                      "effort")))


def observed(c: JointTrajectoryController, command, messages) -> tuple:
    """Everything an update leaves visible, as bits."""
    return (tuple(None if v is None else v.tobytes() for v in (command.positions, command.velocities,
                                                               command.accelerations)), command.written,
            point_bits(c.state_current), point_bits(c.state_desired), point_bits(c.state_error),
            point_bits(c.last_commanded_state), c.last_commanded_time_ns, c.traj_time_ns, c.past_last_point,
            c.holding, next((i for i, m in enumerate(messages) if m is c.taken_over), None),
            [(line.time_ns, line.level, line.text) for line in c.log], c.trajectory.last_sample_index)


def ramp(to, seconds=0.3, stamp_ns=0, velocities=True):
    pts = [TrajectoryPoint(int(seconds * S / 2), (HOME + np.asarray(to)) / 2, [0.1, 0.1, 0.1] if velocities else None),
           TrajectoryPoint(int(seconds * S), to, [0.0, 0.0, 0.0] if velocities else None)]
    return JointTrajectory(NAMES, stamp_ns, pts)


def compare(params: JtcParams, hardware: HardwareConfig, times, messages=(), disturb=None, seed=3) -> int:
    """Run both controllers through ``times`` (ns); ``messages``: (receipt ns, message); returns the rests taken.

    ``disturb(k, hardware)`` may move a joint by hand before cycle ``k`` (on both hardwares alike).
    """
    runs = []
    for cls in (Counted, FullUpdate):
        c = cls(params)
        hw = Hardware(hardware, NAMES, HOME, T0, np.random.default_rng(seed))
        runs.append((c, hw, ControlLoop(c, hw, T0)))
    pending = sorted(messages, key=lambda m: m[0])
    sent = [m for _, m in pending]
    for k, t in enumerate(times):
        due = [m for m in pending if m[0] <= t]
        pending = [m for m in pending if m[0] > t]
        seen = []
        for c, hw, loop in runs:
            if disturb is not None:
                disturb(k, hw)
            cycle = loop.cycle(t, due)
            seen.append(observed(c, cycle.command, sent))
        assert seen[0] == seen[1], f"cycle {k} at {t - T0} ns"
    return runs[0][0].rests


def every(period_ns, seconds, start=T0):
    return [start + (k + 1) * period_ns for k in range(int(seconds * S / period_ns))]


@pytest.mark.parametrize("model", ["ideal", "lag", "mock"])
@pytest.mark.parametrize("interfaces", [(("position",), ("position", "velocity")),
                                        (("position", "velocity"), ("position", "velocity")),
                                        (("position", "velocity", "acceleration"), ("position", "velocity")),
                                        (("position",), ("position",))])
def test_a_trajectory_then_rest_is_the_full_update_and_rests(model, interfaces):
    command, state = interfaces
    p = JtcParams(joints=NAMES, command_interfaces=command, state_interfaces=state)
    hw = HardwareConfig(model, 0.01 if model == "lag" else 0.0, state)
    msgs = [(T0 + 200 * MS, ramp([0.2, -0.1, 0.35]))]
    rests = compare(p, hw, every(10 * MS, 2.0), msgs)
    assert rests > 100                       # the hold at start and the held end


def test_a_real_clock_jitter_and_one_going_back_are_the_full_update():
    rng = np.random.default_rng(11)
    times = np.cumsum(rng.integers(7 * MS, 13 * MS, 200)) + T0
    times[85:] -= 400 * MS                  # clock_offset_ms changed at runtime: the clock steps back to
    times[150:] -= 3 * MS                   # before the first point (held end by then), and once a little
    p = JtcParams(joints=NAMES)
    msgs = [(int(times[30]), ramp([0.2, -0.1, 0.35], stamp_ns=int(times[40])))]
    assert compare(p, HardwareConfig("ideal"), [int(t) for t in times], msgs) > 50


def test_a_joint_moved_by_hand_at_rest_is_the_full_update():
    def push(k, hw):
        if k in (40, 41, 90):                # another command before the cycle's read
            hw.write(SimpleNamespace(positions=hw.positions + [1e-3, 0.0, 0.0], velocities=None))
    for constraints in (Constraints(), Constraints(goal_time=0.05, joints={j: JointConstraints(goal=1e-4)
                                                                           for j in NAMES})):
        p = JtcParams(joints=NAMES, constraints=constraints)
        msgs = [(T0 + 5 * MS, ramp([0.2, -0.1, 0.35], seconds=0.2))]
        assert compare(p, HardwareConfig("ideal"), every(10 * MS, 1.5), msgs, disturb=push) > 20


def test_time_that_acts_keeps_the_full_update_until_it_acted():
    """cmd_timeout and a goal not met within goal_time fire on time alone: no rest until they did."""
    timeout = JtcParams(joints=NAMES, cmd_timeout=0.3)
    msgs = [(T0 + 5 * MS, ramp([0.2, -0.1, 0.35], seconds=0.2))]
    assert compare(timeout, HardwareConfig("ideal"), every(10 * MS, 1.5), msgs) > 50
    goal = JtcParams(joints=NAMES, constraints=Constraints(goal_time=0.2, joints={j: JointConstraints(goal=1e-6)
                                                                                 for j in NAMES}))
    lag = HardwareConfig("lag", 0.05)        # still off the goal when goal_time runs out; then it settles
    assert compare(goal, lag, every(10 * MS, 3.0), msgs) > 50
    stopped = JtcParams(joints=NAMES, command_interfaces=("position", "velocity"),
                        constraints=Constraints(stopped_velocity_tolerance=1e-9, goal_time=0.5))
    assert compare(stopped, lag, every(10 * MS, 3.0), msgs) > 50


def test_noisy_readings_never_rest():
    p = JtcParams(joints=NAMES)
    hw = HardwareConfig("ideal", position_noise=1e-6, velocity_noise=1e-6)
    assert compare(p, hw, every(10 * MS, 0.5), [(T0 + 5 * MS, ramp([0.2, -0.1, 0.35], seconds=0.2))]) == 0


def test_messages_at_rest_end_it_and_a_refused_one_does_not():
    p = JtcParams(joints=NAMES, interpolation_method="none")
    bad = JointTrajectory(NAMES[:2], 0, (TrajectoryPoint(S, [1.0, 2.0]),))
    partial = JointTrajectory(NAMES[:2], 0, (TrajectoryPoint(100 * MS, [0.15, -0.15]),))
    msgs = [(T0 + 300 * MS, bad), (T0 + 500 * MS, ramp([0.2, -0.1, 0.35], velocities=False)),
            (T0 + 1200 * MS, ramp([0.0, 0.0, 0.0], velocities=False))]
    assert compare(p, HardwareConfig("ideal"), every(10 * MS, 2.0), msgs) > 100
    partial_ok = JtcParams(joints=NAMES, allow_partial_joints_goal=True)
    assert compare(partial_ok, HardwareConfig("mock"), every(10 * MS, 1.0), [(T0 + 300 * MS, partial)]) > 50
