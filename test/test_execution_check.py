"""The independent execution check (tools/execution_check.py) on synthetic joint states: ideal, lagging, wrong."""

from __future__ import annotations

import numpy as np
import pytest

from prrr_planner.tools.execution_check import (
    Commanded,
    JointStates,
    Tolerances,
    check_error_path,
    check_ok_path,
    commanded_from_arrays,
    deviations,
    evaluate,
    parting_ns,
)
from prrr_planner.tools.loop_closure_fk import Geometry, closure, platform_pose

NAMES = ("prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3")
STAMP = 5_000_000_000
P0, P1 = np.array([0.60, 0.45, 0.0]), np.array([0.63, 0.47, 0.04])
DURATION = 1.0                       # s
PERIOD_NS = 10_000_000               # joint states at 100 Hz


def _commanded(times, positions, velocities=None, accelerations=None, stamp=STAMP, names=NAMES):
    nan = np.full_like(positions, np.nan)
    return Commanded(stamp, tuple(names), np.asarray(times, float), np.asarray(positions, float),
                     nan if velocities is None else velocities, nan if accelerations is None else accelerations)


def _polynomial(rng, degree, k=2):
    """Random polynomials of ``degree`` per joint: value, first and second derivative at times t."""
    c = rng.normal(size=(degree + 1, k))
    p = [np.polynomial.polynomial.Polynomial(c[:, j]) for j in range(k)]

    def at(t, d=0):
        return np.column_stack([q.deriv(d)(t) if d else q(t) for q in p])
    return at


@pytest.mark.parametrize("degree, fields", [(5, "pva"), (3, "pv"), (1, "p")])
def test_each_segment_is_the_polynomial_of_the_fields_both_ends_carry(rng, degree, fields):
    f = _polynomial(rng, degree)
    times = np.array([0.0, 0.4, 1.1])
    traj = _commanded(times, f(times), f(times, 1) if "v" in fields else None,
                      f(times, 2) if "a" in fields else None, names=("a", "b"))
    t = np.linspace(0.0, 1.1, 57)
    got = evaluate(traj, STAMP + np.round(t * 1e9).astype(np.int64))
    if degree == 1:                  # positions only: linear between the points
        expected = np.vstack([np.interp(t, times, f(times)[:, j]) for j in range(2)]).T
    else:                            # a quintic (cubic) through its own end values is that quintic (cubic)
        expected = f(t)
    assert np.abs(got - expected).max() < 1e-6
    assert np.abs(evaluate(traj, [STAMP - 10**9, STAMP + 5 * 10**9]) - f(times)[[0, -1]]).max() < 1e-12


def test_a_segment_with_velocities_on_one_end_only_is_linear(rng):
    f = _polynomial(rng, 3)
    times = np.array([0.0, 1.0])
    vel = f(times, 1)
    vel[1] = np.nan                  # JTC: the fields *both* points have
    traj = _commanded(times, f(times), vel, names=("a", "b"))
    mid = evaluate(traj, [STAMP + 500_000_000])[0]
    assert np.allclose(mid, f(times).mean(axis=0))
    cubic = evaluate(_commanded(times, f(times), f(times, 1), names=("a", "b")), [STAMP + 500_000_000])[0]
    assert not np.allclose(cubic, mid)


def test_commanded_from_decoded_arrays_keeps_missing_fields_apart():
    class Arrays:                    # the shape of nodes.trajectory_messages.TrajectoryArrays
        stamp = (5, 250)
        joint_names = ("a", "b")
        times = np.array([0.0, 1.0])
        counts = np.array([[2, 2, 0, 0], [2, 2, 0, 0]])
        positions = np.array([0.0, 1.0, 2.0, 3.0])
        velocities = np.array([0.1, 0.2, 0.3, 0.4])
        accelerations = np.empty(0)
    traj = commanded_from_arrays(Arrays)
    assert traj.stamp_ns == 5_000_000_250 and traj.end_ns == 6_000_000_250
    assert np.array_equal(traj.positions, [[0.0, 1.0], [2.0, 3.0]])
    assert np.isnan(traj.accelerations).all() and np.array_equal(traj.velocities[1], [0.3, 0.4])
    Arrays.counts = np.array([[2, 1, 0, 0], [2, 2, 0, 0]])
    with pytest.raises(ValueError):
        commanded_from_arrays(Arrays)


# -- a motion of the robot: a platform line P0 -> P1 with a minimum-jerk time law ---------------
@pytest.fixture(scope="module")
def geometry(robot):
    return Geometry.from_config(robot.config)


def _joints(robot, poses):
    lam = (robot.config.stroke_min + robot.config.stroke_max) / 2
    theta, ok = robot.inverse_kinematics(poses, lam)
    assert ok.all()
    return np.column_stack([np.broadcast_to(lam, (len(poses), 3)), theta])


def _pose_at(t, p0=P0, p1=P1):
    s = np.clip(np.asarray(t, float) / DURATION, 0.0, 1.0)[:, None]
    return p0 + (p1 - p0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _true_motion(robot, t, p1=P1):
    return _joints(robot, _pose_at(t, P0, p1))


def _message(robot, n_points=21, h=1e-4):
    """The trajectory the planner would send: waypoints with exact velocities and accelerations."""
    t = np.linspace(0.0, DURATION, n_points)
    q = _true_motion(robot, t)
    qp, qm = _true_motion(robot, t + h), _true_motion(robot, t - h)
    at_ends = (t == 0.0) | (t == DURATION)          # at rest there (the time law's derivatives vanish)
    vel = np.where(at_ends[:, None], 0.0, (qp - qm) / (2 * h))
    acc = np.where(at_ends[:, None], 0.0, (qp - 2 * q + qm) / h**2)
    return _commanded(t, q, vel, acc)


def _stamps(until_s=DURATION + 0.5):
    return STAMP + np.arange(0, round(until_s * 1e9), PERIOD_NS, dtype=np.int64)


def _lagged(robot, stamps, tau, p1=P1):
    """A first-order servo tracking the true motion (exact on a 0.1 ms grid), read at ``stamps``."""
    fine = np.arange(stamps[0] - 50_000_000, stamps[-1] + 1, 100_000, dtype=np.int64)
    u = _true_motion(robot, (fine - STAMP) * 1e-9, p1)
    x = np.empty_like(u)
    x[0] = u[0]
    decay = np.exp(-1e-4 / tau)
    for i in range(1, len(fine)):
        x[i] = u[i - 1] + (x[i - 1] - u[i - 1]) * decay
    return x[np.searchsorted(fine, stamps)]


def test_fk_by_newton_finds_the_pose_of_the_joints(robot, geometry):
    q = _joints(robot, P1[None])[0]
    pose = platform_pose(geometry, q, P1 + [0.003, -0.002, 0.01])
    assert pose is not None and np.abs(pose - P1).max() < 1e-9
    assert np.abs(closure(geometry, q, pose)).max() < 1e-10
    far = q + [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]           # link 1 turned by 1 rad: not near P1 any more
    other = platform_pose(geometry, far, P1)
    assert other is None or np.abs(other - P1).max() > 1e-3


def test_ideal_execution_is_executed_as_planned(robot, geometry):
    traj = _message(robot)
    stamps = _stamps()
    states = JointStates(NAMES, stamps, _true_motion(robot, (stamps - STAMP) * 1e-9))
    result = check_ok_path(traj, states, geometry, P1)
    assert result.executed and result.on_time and result.late_states == 0, result.reason
    settled = STAMP + round((DURATION + 0.3) * 1e9)     # checked until its end + settle
    lag = Tolerances().lag_ns                           # ... from its stamp + the lag on
    assert result.checked == int(((stamps >= STAMP + lag) & (stamps <= settled)).sum()) and result.ran_to_end
    assert result.max_deviation < 1e-6 and result.final_pose_error < 1e-9 and result.planned_pose_error < 1e-9


def test_a_10ms_lag_stays_within_the_lag_window(robot, geometry):
    traj = _message(robot)
    stamps = _stamps()
    lagged = _lagged(robot, stamps, 0.010)
    plain = np.abs(lagged - _true_motion(robot, (stamps - STAMP) * 1e-9)).max()
    assert plain > 1e-3                                 # the lag is far beyond the tolerance pointwise ...
    result = check_ok_path(traj, JointStates(NAMES, stamps, lagged), geometry, P1)
    assert result.executed, result.reason               # ... and within the range swept over the lag window
    assert result.final_pose_error < 1e-6
    no_lag = Tolerances(lag_ns=0, lead_ns=0)
    assert not check_ok_path(traj, JointStates(NAMES, stamps, lagged), geometry, P1, tol=no_lag).executed


def test_a_wrong_motion_is_flagged(robot, geometry):
    traj = _message(robot)
    stamps = _stamps()
    elsewhere = P1 + [0.002, 0.0, 0.0]                  # 2 mm further: off the motion and off the last pose
    states = JointStates(NAMES, stamps, _true_motion(robot, (stamps - STAMP) * 1e-9, elsewhere))
    result = check_ok_path(traj, states, geometry, P1)
    assert not result.executed and "off its motion" in result.reason and not result.on_time
    assert result.final_pose_error == pytest.approx(0.002, rel=1e-3)
    assert "ended" in result.reason
    # A message that does not end at the path's last pose is flagged even if executed exactly.
    exact = JointStates(NAMES, stamps, _true_motion(robot, (stamps - STAMP) * 1e-9))
    assert "last point" in check_ok_path(traj, exact, geometry, elsewhere).reason


def test_joint_states_in_another_order_and_window_limits(robot, geometry):
    traj = _message(robot)
    stamps = _stamps()
    q = _true_motion(robot, (stamps - STAMP) * 1e-9)
    order = [3, 0, 4, 1, 5, 2]
    states = JointStates(tuple(NAMES[i] for i in order), stamps, q[:, order])
    assert check_ok_path(traj, states, geometry, P1).executed
    taken = STAMP + 400_000_000                         # a later trajectory takes over at 0.4 s
    wrong_after = q.copy()
    wrong_after[stamps >= taken] += 0.01
    result = check_ok_path(traj, JointStates(NAMES, stamps, wrong_after), geometry, P1, until_ns=taken)
    assert result.executed and not result.ran_to_end and result.final_pose_error is None
    assert result.checked == int(((stamps >= STAMP + Tolerances().lag_ns) & (stamps < taken)).sum())
    assert not check_ok_path(traj, JointStates(NAMES, stamps[:0], q[:0]), geometry, P1).executed


def test_an_error_path_that_moved_the_robot_is_flagged(robot, geometry):
    stamps = _stamps()
    moving = JointStates(NAMES, stamps, _true_motion(robot, (stamps - STAMP) * 1e-9))
    rest = Commanded.hold(NAMES, _true_motion(robot, [0.0])[0])
    traj = _message(robot)
    moved = check_error_path(traj, moving, rest)
    assert moved.moved and moved.moved_ns > STAMP and moved.deviation_from_expected > Tolerances().tolerance
    held = JointStates(NAMES, stamps, np.broadcast_to(rest.positions, moving.positions.shape))
    still = check_error_path(traj, held, rest)
    tol = Tolerances()
    takeover = parting_ns(traj, rest, tol.tolerance)
    assert STAMP < takeover < STAMP + 200_000_000         # where the motion leaves the rest
    window = (stamps >= takeover + tol.lag_ns) & (stamps <= traj.end_ns + tol.settle_ns)
    assert not still.moved and still.checked == int(window.sum())
    # Joint states that follow neither do not count as the error path's motion.
    assert not check_error_path(traj, JointStates(NAMES, stamps, moving.positions + 0.01), rest).moved


def test_deviation_is_the_distance_outside_the_swept_range(robot):
    traj = _commanded([0.0, 1.0], np.array([[0.0], [1.0]]), names=("a",))
    at = np.array([STAMP + 500_000_000] * 3)
    states = JointStates(("a",), at, np.array([[0.5], [0.485], [0.45]]))
    dev = deviations(traj, states, 20_000_000)        # the command swept [0.48, 0.5] over the last 20 ms
    assert dev == pytest.approx([0.0, 0.0, 0.03])
    ahead = deviations(traj, JointStates(("a",), at[:1], np.array([[0.515]])), 20_000_000, 10_000_000)
    assert ahead == pytest.approx([0.005])              # ... and up to 0.51 over the next 10 ms


def test_the_continuation_of_an_error_path_does_not_count_as_moving_the_robot(robot):
    """Before its take-over an error path's trajectory is the running motion's continuation: followed, not moved."""
    running = _message(robot)
    stamp = STAMP + 300_000_000
    cut = running.times >= 0.3
    head_t = running.times[cut][:5] - 0.3                  # the continuation: the running motion's own points
    new_q = running.positions[cut][4] + np.linspace(0.0, 0.05, 6)[1:, None]   # then something else
    times = np.r_[head_t, head_t[-1] + 0.05 * np.arange(1, 6)]
    positions = np.vstack([running.positions[cut][:5], new_q])
    nan = np.full_like(positions, np.nan)
    error = Commanded(stamp, NAMES, times, positions, nan, nan)
    assert parting_ns(error, running, 1e-4) == stamp + round(head_t[-1] * 1e9)
    stamps = _stamps()
    followed_running = JointStates(NAMES, stamps, _true_motion(robot, (stamps - STAMP) * 1e-9))
    assert not check_error_path(error, followed_running, running).moved


def test_a_state_one_period_ahead_agrees_within_the_lead_only(robot, geometry):
    """JTC writes the command one update period ahead: a mirrored state read early leads by up to a period."""
    traj = _message(robot)
    stamps = _stamps()
    ahead = _true_motion(robot, (stamps - STAMP + 7_000_000) * 1e-9)      # 7 ms ahead everywhere
    states = JointStates(NAMES, stamps, ahead)
    assert check_ok_path(traj, states, geometry, P1).executed
    strict = check_ok_path(traj, states, geometry, P1, tol=Tolerances(lead_ns=0))
    assert not strict.executed and "off its motion" in strict.reason
    too_far = _true_motion(robot, (stamps - STAMP + 15_000_000) * 1e-9)   # beyond one period (10 ms)
    assert not check_ok_path(traj, JointStates(NAMES, stamps, too_far), geometry, P1).executed


def test_a_late_controller_cycle_is_named_by_the_gap_before_the_worst_state(robot, geometry):
    traj = _message(robot)
    stamps = _stamps()
    q = _true_motion(robot, (stamps - STAMP) * 1e-9)
    late = stamps == STAMP + 500_000_000
    q[late] = _true_motion(robot, [0.5 - 0.040])             # it stood still 40 ms: trails by 40 ms
    keep = ~((stamps > STAMP + 460_000_000) & (stamps < STAMP + 500_000_000))   # no joint states meanwhile
    result = check_ok_path(traj, JointStates(NAMES, stamps[keep], q[keep]), geometry, P1)
    assert not result.executed and result.worst_ns == STAMP + 500_000_000
    assert result.gap_before_ns == 40_000_000 and "40.0 ms after the one before" in result.reason
    assert result.late_states == 4 and result.on_time and result.max_deviation_on_time < 1e-6   # + 30 ms after
    q[stamps == STAMP + 600_000_000] += 0.001                 # and one on time, off its motion
    worse = check_ok_path(traj, JointStates(NAMES, stamps[keep], q[keep]), geometry, P1)
    assert not worse.on_time and worse.max_deviation_on_time == pytest.approx(0.001, rel=1e-3)
