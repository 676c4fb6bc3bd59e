"""Time-optimal timing (core/execution/timing.py): limits at 1 kHz on JTC's quintic, rest, continuity, optimality.

The quintic sampler here is independent of the module: it solves the 6 x 6 monomial system of every
segment (positions, velocities, accelerations at both ends) with numpy.linalg, as the
joint_trajectory_controller's quintic rule defines it, and samples it every millisecond.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prrr_planner.core import jit
from prrr_planner.core.execution import timing as tm
from prrr_planner.core.execution import timing_jerk as tj
from prrr_planner.core.kinematics.limits import JOINT_NAMES, parse_joint_limits
from prrr_planner.tools.paths import circle

PRISMATIC = {"has_velocity_limits": True, "max_velocity": 0.25, "has_acceleration_limits": True,
             "max_acceleration": 1.0}
REVOLUTE = {"has_velocity_limits": True, "max_velocity": 2.0, "has_acceleration_limits": True,
            "max_acceleration": 10.0}
JERKS = {"prismatic": 10.0, "revolute": 200.0}
TOL = 1e-9                     # relative rounding allowed over a limit


def limits(jerk: bool = False, **changes):
    data = {}
    for name in JOINT_NAMES:
        kind = name.split("_")[0]
        entry = dict(PRISMATIC if kind == "prismatic" else REVOLUTE)
        if jerk:
            entry.update(has_jerk_limits=True, max_jerk=JERKS[kind])
        entry.update(changes.get(name, {}))
        data[name] = entry
    return parse_joint_limits(data)


def sample_quintics(times, q, vel, acc, rate: float = 1000.0):
    """Positions, velocities, accelerations, jerks (n, 6) at t = 0, 1/rate, ..., and the end time."""
    T = np.diff(times)
    coef = np.empty((len(T), 6, q.shape[1]))
    for i, h in enumerate(T):
        M = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                      [1, h, h ** 2, h ** 3, h ** 4, h ** 5], [0, 1, 2 * h, 3 * h ** 2, 4 * h ** 3, 5 * h ** 4],
                      [0, 0, 2, 6 * h, 12 * h ** 2, 20 * h ** 3]], dtype=float)
        rhs = np.stack([q[i], vel[i], acc[i], q[i + 1], vel[i + 1], acc[i + 1]])
        coef[i] = np.linalg.solve(M, rhs)
    t = np.r_[np.arange(0.0, times[-1], 1.0 / rate), times[-1]]
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(T) - 1)
    tau = (t - times[seg])[:, None]
    c = coef[seg]
    pos = sum(c[:, k] * tau ** k for k in range(6))
    v = sum(k * c[:, k] * tau ** (k - 1) for k in range(1, 6))
    a = sum(k * (k - 1) * c[:, k] * tau ** (k - 2) for k in range(2, 6))
    j = sum(k * (k - 1) * (k - 2) * c[:, k] * tau ** (k - 3) for k in range(3, 6))
    return t, pos, v, a, j, coef


def given_times(timing, q):
    """Times of the given waypoints, checking that they are kept exactly among the inserted ones."""
    kept = timing.source >= 0
    np.testing.assert_array_equal(timing.source[kept], np.arange(len(q)))
    np.testing.assert_array_equal(timing.positions[kept], q)
    return timing.times[kept]


def assert_within(timing, q, lim):
    given_times(timing, q)
    _, _, v, a, j, _ = sample_quintics(timing.times, timing.positions, timing.velocities, timing.accelerations)
    assert np.all(np.abs(v) <= lim.max_velocity * (1 + TOL)), (np.abs(v) / lim.max_velocity).max()
    assert np.all(np.abs(a) <= lim.max_acceleration * (1 + TOL)), (np.abs(a) / lim.max_acceleration).max()
    assert np.all(np.abs(j) <= lim.max_jerk * (1 + TOL)), (np.abs(j) / lim.max_jerk).max()
    return v, a


def circle_joint_path(robot, center=(0.6, 0.45), radius=0.15, n=200, lambdas=(0.094, 0.138, 0.192)):
    poses = circle(center, radius, n)
    lam = np.broadcast_to(np.asarray(lambdas), (len(poses), 3))
    theta, ok = robot.ik_from_state(robot.state(poses, lam))
    assert ok.all()
    return np.hstack([lam, np.unwrap(theta, axis=0)]), poses


def reconfiguration_path(robot):
    """Actuators and platform moving together along a straight line in (pose, λ)."""
    t = np.linspace(0.0, 1.0, 60)[:, None]
    poses = np.array([0.6, 0.45, 0.0]) + t * np.array([0.08, -0.05, 0.2])
    lam = t * np.array([0.094, 0.138, 0.192])
    theta, ok = robot.ik_from_state(robot.state(poses, lam))
    assert ok.all()
    return np.hstack([lam, np.unwrap(theta, axis=0)])


MODES = [False, True] if jit.available() else [False]


@pytest.fixture(scope="module")
def paths(robot):
    q, _ = circle_joint_path(robot)
    return {"circle": q, "reconfiguration": reconfiguration_path(robot)}


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("name", ["circle", "reconfiguration"])
@pytest.mark.parametrize("jerk", [False, True])
def test_limits_hold_at_1khz_on_the_quintics(paths, name, compiled, jerk):
    q = paths[name]
    lim = limits(jerk)
    timing = tm.time_optimal(q, lim, compiled=compiled)
    assert_within(timing, q, lim)
    # time-optimal means some limit is reached somewhere (not a timing that is merely slow)
    _, _, v, a, j, _ = sample_quintics(timing.times, timing.positions, timing.velocities, timing.accelerations,
                                       rate=1e4)
    share = max((np.abs(v) / lim.max_velocity).max(), (np.abs(a) / lim.max_acceleration).max(),
                (np.abs(j) / lim.max_jerk).max())
    assert share > 0.97
    assert np.all(timing.ratios(lim) <= 1 + TOL)


@pytest.mark.parametrize("compiled", MODES)
def test_rest_at_both_ends_and_continuous_acceleration(paths, compiled):
    q = paths["circle"]
    timing = tm.time_optimal(q, limits(True), compiled=compiled)
    for arr in (timing.velocities, timing.accelerations):
        assert np.all(arr[[0, -1]] == 0.0)
    assert timing.times[0] == 0.0 and np.all(np.diff(timing.times) > 0)
    qm = timing.positions
    _, pos, v, a, _, coef = sample_quintics(timing.times, qm, timing.velocities, timing.accelerations)
    np.testing.assert_allclose(pos[[0, -1]], q[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)
    # each quintic ends where the next starts: position, velocity and acceleration
    h = np.diff(timing.times)[:-1, None]
    end_acc = sum(k * (k - 1) * coef[:-1, k] * h ** (k - 2) for k in range(2, 6))
    end_pos = sum(coef[:-1, k] * h ** k for k in range(6))
    np.testing.assert_allclose(end_pos, qm[1:-1], atol=1e-9)
    np.testing.assert_allclose(end_acc, timing.accelerations[1:-1], rtol=1e-6, atol=1e-6)
    # and the sampled acceleration has no jump between neighbouring milliseconds
    jmax = limits(True).max_jerk
    assert np.all(np.abs(np.diff(a, axis=0)) <= jmax * 1e-3 * (1 + 1e-6) + 1e-9)


@pytest.mark.parametrize("compiled", MODES)
def test_a_jerk_limit_met_at_the_rest_ends_in_few_rounds(paths, compiled):
    """Near rest the jerk bound barely reaches: the end pieces dip x by the jerk's own need, not SLOW_DOWN a round."""
    q = paths["reconfiguration"]
    lim = limits(True)
    timing = tm.time_optimal(q, lim, compiled=compiled)
    assert_within(timing, q, lim)
    assert timing.rounds <= 2 and timing.stretch == 1.0


def toppra_duration(q, s, lim, gridpoints):
    ta = pytest.importorskip("toppra")
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    path = ta.SplineInterpolator(s, q, bc_type="natural")
    vlim = np.stack([-lim.max_velocity, lim.max_velocity], axis=1)
    alim = np.stack([-lim.max_acceleration, lim.max_acceleration], axis=1)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
                       path, gridpoints=gridpoints, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0, 0).duration


@pytest.mark.parametrize("name", ["circle", "reconfiguration"])
def test_duration_within_three_percent_of_toppra(paths, name):
    q = paths[name]
    lim = limits()
    s = tm.path_parameter(q)
    reference = toppra_duration(q, s, lim, np.linspace(0.0, s[-1], 4 * len(s)))
    timing = tm.time_optimal(q, lim, s=s)
    assert reference <= timing.duration <= 1.03 * reference


@pytest.mark.skipif(not jit.available(), reason="numba not installed")
@pytest.mark.parametrize("name", ["circle", "reconfiguration"])
def test_compiled_twin_matches_the_numpy_reference(paths, name):
    q = paths[name]
    lim = limits(True)
    a = tm.time_optimal(q, lim, compiled=False)
    b = tm.time_optimal(q, lim, compiled=True)
    # the same steps; rounding differs (scipy's spline solves against the twin's Thomas sweeps) and the
    # slow-down rounds carry it on, so the match is close, not bitwise
    assert a.rounds == b.rounds
    np.testing.assert_allclose(b.positions, a.positions, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(b.times, a.times, rtol=1e-7)
    np.testing.assert_allclose(b.velocities, a.velocities, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(b.accelerations, a.accelerations, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(b.peaks, a.peaks, rtol=1e-5, atol=1e-8)


def test_path_speed_is_a_maximum(paths):
    q = paths["circle"]
    s = tm.path_parameter(q)
    lim = limits()
    free = tm.time_optimal(q, lim, s=s)
    cap = 0.5 * free.path_speed.max()
    capped = tm.time_optimal(q, lim, s=s, max_path_speed=cap)
    assert np.all(capped.path_speed <= cap * (1 + 1e-12))
    assert capped.duration >= s[-1] / cap
    assert capped.duration > free.duration
    assert_within(capped, q, lim)


def test_cartesian_speed_becomes_a_path_speed(robot):
    q, poses = circle_joint_path(robot)
    s = tm.path_parameter(q)
    L = robot.config.characteristic_length
    steps = np.linalg.norm(np.diff(poses, axis=0) * [1.0, 1.0, L], axis=1)
    speed = tm.path_speed_limit(s, steps, 0.1)
    timing = tm.time_optimal(q, limits(), s=s, max_path_speed=speed)
    platform = steps / np.diff(given_times(timing, q))
    assert platform.max() <= 0.1 * (1 + 1e-9)
    assert timing.duration >= steps.sum() / 0.1
    moving_only_actuators = tm.path_speed_limit(np.array([0.0, 1.0]), np.array([0.0]), 0.1)
    assert np.isinf(moving_only_actuators).all()


def test_locked_joints_stay_exactly_still(paths):
    q = paths["circle"]
    timing = tm.time_optimal(q, limits())
    assert np.all(timing.velocities[:, :3] == 0.0) and np.all(timing.accelerations[:, :3] == 0.0)


@pytest.mark.parametrize("compiled", MODES)
def test_two_and_three_waypoints(compiled):
    lim = limits(True)
    q = np.zeros((2, 6))
    q[1] = [0.1, 0.0, 0.0, 0.5, -0.2, 0.0]
    two = tm.time_optimal(q, lim, compiled=compiled)
    assert_within(two, q, lim)
    assert np.isclose(two.ratios(lim).max(), 1.0)           # one limit is reached exactly
    three = tm.time_optimal(np.vstack([q[0], q.mean(axis=0), q[1]]), lim, compiled=compiled)
    assert_within(three, np.vstack([q[0], q.mean(axis=0), q[1]]), lim)


def test_inserted_end_points_lie_on_the_path_spline(paths):
    from scipy.interpolate import CubicSpline
    q = paths["reconfiguration"]
    s = tm.path_parameter(q)
    timing = tm.time_optimal(q, limits(), s=s)
    frac = 3.0 ** -np.arange(tm.END_POINTS, 0, -1.0)
    inserted = np.r_[s[0] + frac * (s[1] - s[0]), s[-1] - frac[::-1] * (s[-1] - s[-2])]
    np.testing.assert_allclose(timing.positions[timing.source < 0],
                               CubicSpline(s, q, bc_type="natural", axis=0)(inserted), atol=1e-12)
    assert len(timing.positions) == len(q) + 2 * tm.END_POINTS


@st.composite
def joint_paths(draw):
    n = draw(st.integers(3, 80))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)[:, None]
    scale = np.r_[np.full(3, 0.3), np.full(3, 2.0)]
    q = (rng.normal(size=(1, 6)) * scale * t + rng.normal(size=(1, 6)) * 0.3 * scale
         * np.sin(rng.uniform(1, 12, (1, 6)) * t + rng.uniform(0, 6, (1, 6))))
    locked = rng.random(6) < 0.2
    q[:, locked] = q[0, locked]
    return q


@pytest.mark.skipif(not jit.available(), reason="numba not installed (numpy reference too slow here)")
@settings(max_examples=40, deadline=None)
@given(q=joint_paths(), jerk=st.booleans())
def test_random_paths_within_limits_at_rest_and_not_faster_than_possible(q, jerk):
    if np.any(np.diff(tm.path_parameter(q)) <= 0):
        return
    lim = limits(jerk)
    timing = tm.time_optimal(q, lim)
    assert_within(timing, q, lim)
    assert np.all(np.diff(timing.times) > 0)
    assert np.all(timing.velocities[[0, -1]] == 0) and np.all(timing.accelerations[[0, -1]] == 0)
    # |v| <= v_max: no joint covers its path faster than at full speed throughout
    travel = np.abs(np.diff(q, axis=0)).sum(axis=0)
    assert timing.duration >= (travel / lim.max_velocity).max() * (1 - 1e-9)


def test_unlimited_joints_allowed_but_an_unbounded_timing_refused(paths):
    q = paths["circle"]
    free = {n: {"has_velocity_limits": False, "has_acceleration_limits": False} for n in JOINT_NAMES}
    with pytest.raises(ValueError, match="unbounded"):
        tm.time_optimal(q, parse_joint_limits(free))
    # the revolute joints limited, the (locked) rails unlimited: fine
    lim = parse_joint_limits({**free, **dict.fromkeys(JOINT_NAMES[3:], REVOLUTE)})
    assert_within(tm.time_optimal(q, lim), q, lim)


@pytest.mark.parametrize("q, s, speed, match", [
    (np.zeros((1, 6)), None, None, "N >= 2"),
    (np.zeros((5, 3)), None, None, "N >= 2"),
    (np.zeros((3, 6)), None, None, "increase strictly"),
    (np.arange(18.0).reshape(3, 6), [0.0, 1.0, 1.0], None, "increase strictly"),
    (np.arange(18.0).reshape(3, 6), [0.0, 1.0], None, "path parameter"),
    (np.arange(18.0).reshape(3, 6), None, 0.0, "path speed"),
    (np.full((3, 6), np.nan), [0.0, 1.0, 2.0], None, "finite"),
])
def test_malformed_paths_are_refused(q, s, speed, match):
    with pytest.raises(ValueError, match=match):
        tm.time_optimal(q, limits(), s=s, max_path_speed=speed)


def test_semiconvex_minorant_is_the_largest_below_with_bounded_fall_of_the_slope():
    rng = np.random.default_rng(3)
    ds = rng.uniform(0.5, 1.5, 40)
    x = np.r_[0.0, rng.uniform(1.0, 4.0, 39), 0.0]
    c = np.r_[np.inf, np.full(39, 0.05), np.inf]
    out = tj.semiconvex_minorant(ds, x, c)
    assert np.all(out <= x) and np.all(out >= 0.0)
    slope = np.diff(out) / ds
    mid = 0.5 * (ds[:-1] + ds[1:])
    assert np.all(np.diff(slope) >= -0.05 * mid * (1 + 1e-9) - 1e-12)
    # a profile that already obeys the bound (a wide parabola) is kept as it is
    s = np.r_[0.0, np.cumsum(ds)]
    smooth = 0.01 * s * (s[-1] - s)
    np.testing.assert_allclose(tj.semiconvex_minorant(ds, smooth, c), smooth, rtol=1e-9, atol=1e-12)


def test_ramp_limited_bounds_the_rise_of_the_slope_both_ways():
    ds = np.full(30, 0.1)
    x = np.r_[0.0, np.full(29, 4.0), 0.0]                   # jumps up at the start, down at the end
    c = np.r_[np.inf, np.full(29, 20.0), np.inf]
    w = np.full((30, 12), np.inf)
    out = tj.ramp_limited(ds, x.copy(), c, w, np.zeros((30, 12)))
    slope = np.diff(out) / ds
    assert np.all(out <= x)
    assert np.all(np.diff(slope)[1:] <= 20.0 * 0.1 * (1 + 1e-9))  # after the first segment, rising gradually
    assert out[15] == 4.0                                   # and only as much lower as the ramps need


@pytest.mark.parametrize("compiled", MODES)
@pytest.mark.parametrize("jerks, factor", [((1000.0, 50.0), 1.08), ((200.0, 10.0), 1.5)])
def test_jerk_limits_cost_little_time(paths, compiled, jerks, factor):
    # the jerk bound is part of the sweep, not met by slowing down afterwards: the duration stays near
    # the velocity/acceleration optimum (toppra's) and within the limits, in a few rounds
    q = paths["circle"]
    revolute, prismatic = jerks
    lim = limits(True, **{n: {"max_jerk": prismatic if n.startswith("prismatic") else revolute}
                          for n in JOINT_NAMES})
    s = tm.path_parameter(q)
    reference = toppra_duration(q, s, limits(), np.linspace(0.0, s[-1], 4 * len(s)))
    timing = tm.time_optimal(q, lim, s=s, compiled=compiled)
    assert_within(timing, q, lim)
    assert timing.duration <= factor * reference
    assert timing.rounds <= 20 and timing.stretch == 1.0
