"""Hardware models under the JTC model: ideal, lag, mock; position [+ velocity] state; noise; the loop."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from prrr_planner.core.execution.hardware import ControlLoop, Hardware, HardwareConfig
from prrr_planner.core.execution.jtc import JointTrajectory, JointTrajectoryController, JtcParams
from prrr_planner.core.execution.spline import Trajectory, TrajectoryPoint

MS = 1_000_000
S = 1_000 * MS
T0 = 50 * S
NAMES = ("a", "b")


def cmd(positions, velocities=None):
    return SimpleNamespace(positions=np.array(positions, float),
                           velocities=None if velocities is None else np.array(velocities, float))


def test_ideal_is_at_the_command_and_reads_the_difference_quotient_or_the_velocity_command():
    hw = Hardware(HardwareConfig("ideal"), NAMES, [0.0, 1.0], T0)
    hw.write(cmd([0.1, 1.0]))
    r = hw.read(T0 + 10 * MS)
    np.testing.assert_array_equal(r.positions, [0.1, 1.0])
    np.testing.assert_allclose(r.velocities, [10.0, 0.0], rtol=1e-12)
    hw.write(cmd([0.2, 1.0], [3.0, 0.0]))
    np.testing.assert_array_equal(hw.read(T0 + 20 * MS).velocities, [3.0, 0.0])


def test_lag_is_a_first_order_servo_integrated_exactly():
    tau = 0.01
    hw = Hardware(HardwareConfig("lag", time_constant=tau), NAMES, [0.0, 0.0], T0)
    hw.write(cmd([1.0, -2.0]))
    r = hw.read(T0 + 10 * MS)                                            # one time constant
    np.testing.assert_allclose(r.positions, np.array([1.0, -2.0]) * (1.0 - math.exp(-1.0)), rtol=1e-12)
    np.testing.assert_allclose(r.velocities, (np.array([1.0, -2.0]) - r.positions) / tau, rtol=1e-12)
    a = Hardware(HardwareConfig("lag", time_constant=tau), NAMES, [0.0, 0.0], T0)
    a.write(cmd([1.0, -2.0]))
    a.read(T0 + 4 * MS)
    np.testing.assert_allclose(a.read(T0 + 10 * MS).positions, r.positions, rtol=1e-12)   # steps compose


def test_mock_velocity_reads_zero_while_the_joint_moves():
    hw = Hardware(HardwareConfig("mock"), NAMES, [0.0, 0.0], T0)
    hw.write(cmd([0.1, 0.2]))
    r = hw.read(T0 + 10 * MS)
    np.testing.assert_array_equal(r.positions, [0.1, 0.2])
    np.testing.assert_array_equal(r.velocities, [0.0, 0.0])
    assert hw.velocities[0] == pytest.approx(10.0)                       # the true velocity


def test_without_a_velocity_interface_joint_states_carry_nan_velocities():
    hw = Hardware(HardwareConfig("ideal", state_interfaces=("position",)), NAMES, [0.0, 0.0], T0)
    r = hw.read(T0)
    assert r.velocities is None
    js = hw.joint_states()
    assert js.name == NAMES and js.stamp_ns == T0
    assert np.isnan(js.velocity).all() and np.isnan(js.effort).all()
    with_vel = Hardware(HardwareConfig("ideal"), NAMES, [0.0, 0.0], T0)
    with_vel.read(T0)
    assert np.isfinite(with_vel.joint_states().velocity).all()


def test_noise_is_on_the_reading_only_and_seeded():
    cfg = HardwareConfig("ideal", position_noise=1e-5, velocity_noise=1e-6)
    a = Hardware(cfg, NAMES, [0.0, 0.0], T0, rng=np.random.default_rng(7))
    b = Hardware(cfg, NAMES, [0.0, 0.0], T0, rng=np.random.default_rng(7))
    ra, rb = a.read(T0 + MS), b.read(T0 + MS)
    np.testing.assert_array_equal(ra.positions, rb.positions)
    expected = np.random.default_rng(7).normal(0.0, 1e-5, 2)
    np.testing.assert_array_equal(ra.positions, expected)
    np.testing.assert_array_equal(a.positions, [0.0, 0.0])
    with pytest.raises(ValueError):
        Hardware(cfg, NAMES, [0.0, 0.0], T0)


def test_invalid_configurations_are_refused():
    for bad in ({"model": "servo"}, {"model": "lag"}, {"state_interfaces": ("velocity",)}):
        with pytest.raises(ValueError):
            HardwareConfig(**bad)


def loop_with(config, state_interfaces=("position", "velocity")):
    p = JtcParams(joints=NAMES, state_interfaces=state_interfaces)
    c = JointTrajectoryController(p)
    hw = Hardware(config, NAMES, [0.0, 0.0], T0)
    return ControlLoop(c, hw, T0), c


def ramp(stamp_ns):
    pts = [TrajectoryPoint(0, [0.0, 0.0], [0.0, 0.0]), TrajectoryPoint(S, [0.5, -0.5], [0.0, 0.0])]
    return JointTrajectory(NAMES, stamp_ns, pts)


def test_an_ideal_servo_in_the_loop_is_where_the_trajectory_is_at_every_cycle():
    loop, _ = loop_with(HardwareConfig("ideal"))
    m = ramp(T0 + 20 * MS)
    rec = loop.run(T0 + 1200 * MS, [(T0 + 5 * MS, m)])
    ref = Trajectory(m.points, m.stamp_ns)
    ref.set_point_before(T0 + 10 * MS, TrajectoryPoint(0, [0.0, 0.0], [0.0, 0.0]))
    for k in range(1, len(rec.times_ns)):                               # read at t = command written at t - period
        expected = ref.sample(int(rec.times_ns[k])).point.positions
        np.testing.assert_allclose(rec.positions[k], expected, rtol=0, atol=1e-15)


def test_a_lagging_servo_trails_by_about_its_time_constant():
    loop, _ = loop_with(HardwareConfig("lag", time_constant=0.01))
    m = ramp(T0 + 20 * MS)
    rec = loop.run(T0 + 1500 * MS, [(T0 + 5 * MS, m)])
    mid = np.searchsorted(rec.times_ns, T0 + 520 * MS)                  # top speed 0.75 rad/s mid-ramp
    lag = rec.commands[mid - 1, 0] - rec.positions[mid, 0]              # command held since the last cycle
    assert 0.5 * 0.75 * 0.01 < lag < 2.0 * 0.75 * 0.01
    np.testing.assert_allclose(rec.positions[-1], [0.5, -0.5], atol=1e-6)


def test_a_mock_robot_replaced_mid_motion_is_bridged_from_rest():
    """Issue 15, 3: velocity reads 0 while moving, so the bridge starts at velocity 0."""
    loop, c = loop_with(HardwareConfig("mock"))
    loop.run(T0 + 500 * MS, [(T0 + 5 * MS, ramp(T0 + 20 * MS))])
    moving = loop.hardware.velocities.copy()
    assert abs(moving[0]) > 0.5
    later = JointTrajectory(NAMES, T0 + 600 * MS, [TrajectoryPoint(0, [0.4, -0.4], [0.2, -0.2]),
                                                    TrajectoryPoint(S, [0.5, -0.5], [0.0, 0.0])])
    loop.run(T0 + 520 * MS, [(T0 + 505 * MS, later)])
    np.testing.assert_array_equal(c.trajectory.state_before.velocities, [0.0, 0.0])


def test_one_cycle_receives_in_order_then_reads_updates_and_writes():
    """ControlLoop.cycle at any time (a node on a real clock): the messages' validations, the reading, the command."""
    c = JointTrajectoryController(JtcParams(joints=NAMES))
    hw = Hardware(HardwareConfig("ideal"), NAMES, [0.0, 0.0], T0)
    loop = ControlLoop(c, hw, T0)
    bad = JointTrajectory(NAMES[:1], 0, (TrajectoryPoint(S, [1.0]),))
    good = JointTrajectory(NAMES, 0, (TrajectoryPoint(100 * MS, [0.5, -0.5]),))
    out = loop.cycle(T0 + 7 * MS, [(T0 + 3 * MS, bad), (T0 + 5 * MS, good)])
    assert [v.ok for v in out.validations] == [False, True] and c.taken_over is good
    assert out.reading.time_ns == T0 + 7 * MS and loop.time_ns == T0 + 7 * MS
    np.testing.assert_array_equal(out.reading.positions, [0.0, 0.0])    # read before this update's command
    np.testing.assert_array_equal(hw.positions, [0.0, 0.0])
    np.testing.assert_array_equal(out.command.positions, c.command.positions)
    assert 0.0 < out.command.positions[0] < 0.5                         # the bridge, one period ahead
    assert loop.cycle(T0 + 13 * MS).reading.positions[0] == out.command.positions[0]    # written, then read


def test_activated_on_noisy_readings_the_jtc_holds_the_command_interfaces_not_the_noise():
    """mock_components start their command interfaces at the initial state; JTC holds those on activation."""
    cfg = HardwareConfig("ideal", position_noise=1e-3)
    hw = Hardware(cfg, NAMES, [0.2, -0.1], T0, np.random.default_rng(5))
    loop = ControlLoop(JointTrajectoryController(JtcParams(joints=NAMES)), hw, T0)
    rec = loop.run(T0 + 500 * MS)
    np.testing.assert_array_equal(rec.positions, np.tile([0.2, -0.1], (len(rec.positions), 1)))
    assert 0.0 < np.abs(hw.last_reading.positions - [0.2, -0.1]).max() < 5e-3      # only the reading is noisy
