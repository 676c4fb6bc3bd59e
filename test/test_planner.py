"""Path resampling and cover, the two fitness forms, and the planner facade (no ROS)."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.maps.path_cover import resample_path
from prrr_planner.core.optimize.fitness import PathObjective
from prrr_planner.core.optimize.spso import spso
from prrr_planner.core.planner import PlannerSettings, RedundancyPlanner
from prrr_planner.tools.paths import circle, figure_eight

MAP3 = ROOT / "config" / "maps" / "radius_map_r3.npz"
L = 0.11547005383792516           # characteristic length of the shipped robot, m


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, MAP3, time_budget=None, stagnation=20, seed=3)


def random_paths(planner, rng, n):
    """Random circles, figure-eights and polylines inside the map's domain."""
    paths = []
    while len(paths) < n:
        c = (rng.uniform(0.3, 0.9), rng.uniform(0.2, 0.7))
        kind = rng.integers(3)
        if kind == 0:
            p = circle(c, rng.uniform(0.03, 0.18), 40)
        elif kind == 1:
            p = figure_eight(c, rng.uniform(0.03, 0.15), 60)
        else:
            p = np.column_stack([c[0] + np.cumsum(rng.normal(0, 0.03, 8)), c[1] + np.cumsum(rng.normal(0, 0.03, 8)),
                                 np.zeros(8)])
        X = planner.resample(p)
        if planner.coverer.in_domain(X[:, :2]).all():
            paths.append(X)
    return paths


def test_resample_keeps_vertices_and_spacing():
    p = np.array([[0.1, 0.1, 0.0], [0.3, 0.1, 0.2], [0.3, 0.1, 0.2], [0.3, 0.4, -0.1]])
    X = resample_path(p, 0.005, L)
    d = np.diff(X, axis=0)
    steps = np.maximum(np.linalg.norm(d[:, :2], axis=1), L * np.abs(d[:, 2]))
    assert steps.max() <= 0.005 + 1e-12 and steps.min() > 0
    for v in p:
        assert np.min(np.abs(X - v).sum(axis=1)) < 1e-12
    np.testing.assert_allclose(X[0], p[0])
    np.testing.assert_allclose(X[-1], p[-1])
    assert len(X) == 40 + 60 + 1
    assert np.all(np.diff(X[:41, 2]) >= 0)      # φ interpolated along the first segment


def test_resample_splits_rotations_and_turns_the_short_way():
    # In place: 1 rad is L rad-metres, so it needs ceil(L / δ) steps of at most δ/L rad each.
    X = resample_path(np.array([[0.6, 0.45, 0.0], [0.6, 0.45, 1.0]]), 0.005, L)
    assert len(X) == int(np.ceil(L / 0.005)) + 1
    np.testing.assert_allclose(X[:, :2], [[0.6, 0.45]] * len(X))
    assert np.abs(np.diff(X[:, 2])).max() <= 0.005 / L + 1e-12
    np.testing.assert_allclose(X[[0, -1], 2], [0.0, 1.0])
    # Across ±π: 3.0 -> -3.0 is a turn of 2π - 6 = 0.283 rad, not 6 rad.
    X = resample_path(np.array([[0.6, 0.45, 3.0], [0.62, 0.45, -3.0]]), 0.005, L)
    assert np.all(np.diff(X[:, 2]) > 0)
    assert X[-1, 2] == pytest.approx(2 * np.pi - 3.0)
    # A path may turn several times in total: 12 steps of +0.6 rad are 7.2 rad, unwrapped.
    yaw = np.angle(np.exp(1j * 0.6 * np.arange(13)))
    X = resample_path(np.column_stack([np.linspace(0.5, 0.7, 13), np.full(13, 0.45), yaw]), 0.005, L)
    assert X[-1, 2] == pytest.approx(7.2) and np.all(np.diff(X[:, 2]) > 0)


def test_path_cover_covers_every_trajectory_point(planner, rng):
    m = planner.map
    for X in random_paths(planner, rng, 10):
        cov = planner.coverer.cover(X)
        O = cov.optimization_points
        assert cov.covered_by.shape == (len(X),) and cov.covered_by.min() >= 0
        assert len(O) < len(X) / 3
        for i, x in enumerate(X):
            o = O[cov.covered_by[i]]
            if cov.from_map[cov.covered_by[i]]:
                ix, iy = int(round((o[0] - m.x[0]) / m.delta)), int(round((o[1] - m.y[0]) / m.delta))
                assert m.domain[ix, iy] and o[2] == m.phi0
                assert np.hypot(*(x[:2] - o[:2])) <= m.radius[ix, iy] + 1e-9
            else:
                np.testing.assert_array_equal(o, x)


@pytest.mark.parametrize("r", [1, 3])
def test_path_cover_equals_a_brute_force_greedy_cover(planner, rng, r):
    """Every (domain grid point, trajectory point) pair checked, then the plain greedy: the same points.

    Ties between equal gains go to the disc whose last covered trajectory point comes first, then to
    the lowest grid index, in both. r = 1 has the largest discs, so its stencil prefixes are longest.
    """
    from greedy_reference import greedy_cover_plain
    if r != 3:
        planner = RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / f"radius_map_r{r}.npz")
    m = planner.map
    ix, iy = np.nonzero(m.domain)                          # row-major: ascending grid index
    grid = np.column_stack([m.x[ix], m.y[iy]])
    rho = m.radius[ix, iy]
    for X in random_paths(planner, rng, 6):
        d2 = ((grid[:, None, :] - X[None, :, :2]) ** 2).sum(axis=-1)
        incidence = d2 <= (rho[:, None] + 1e-12) ** 2
        used = incidence.any(axis=1)
        last = (incidence[used] * np.arange(1, len(X) + 1)).max(axis=1) - 1   # last trajectory point covered
        ref = greedy_cover_plain(incidence[used], priority=len(X) - last)
        expected = grid[used][ref.chosen]
        got = planner.coverer.cover(X)
        np.testing.assert_allclose(got.optimization_points[got.from_map][:, :2], expected, atol=1e-12)
        assert not (~got.from_map).any()


def test_long_paths_cover_the_same_compiled_and_numpy(planner, rng):
    for X in random_paths(planner, rng, 4):
        X = np.vstack([X, X[::-1], X])            # a long path that passes the same ground three times
        got, expected = planner.coverer.cover(X), planner.coverer.cover_numpy(X)
        np.testing.assert_array_equal(got.optimization_points, expected.optimization_points)
        np.testing.assert_array_equal(got.covered_by, expected.covered_by)


def test_off_domain_and_turned_points_become_optimization_points(planner):
    X = resample_path(np.array([[0.5, 0.4, 0.0], [0.6, 0.4, 0.0]]), 0.005, L)
    X = np.vstack([X, [[0.02, 1.05, 0.0]], [[0.55, 0.45, 0.3]]])    # off the domain; turned by 0.3 rad
    cov = planner.coverer.cover(X)
    own = cov.optimization_points[~cov.from_map]
    assert len(own) == 2
    np.testing.assert_array_equal(own, X[-2:])
    assert cov.from_map.sum() <= 3


def test_epsilon_guarantee_end_to_end(planner, rng):
    """For random paths and random q_r, F_O(q) - F_X(q) <= ε on >= 99 % of the pairs."""
    robot, eps = planner.robot, planner.map.epsilon
    box = robot.stroke_bounds()
    gaps = []
    for X in random_paths(planner, rng, 20):
        O = planner.coverer.cover(X).optimization_points
        q = rng.uniform(box[:, 0], box[:, 1], (200, len(box)))
        ok = PathObjective(robot, X).full(q) > 0          # q where the whole path is reachable
        gaps.append((PathObjective(robot, O).full(q) - PathObjective(robot, X).full(q))[ok])
    gaps = np.concatenate(gaps)
    assert gaps.size > 1000
    assert np.mean(gaps <= eps) >= 0.99, np.percentile(gaps, [50, 99, 100])


@pytest.mark.parametrize("growth", [1, 2, None])
def test_early_termination_accepts_the_same_positions_with_fewer_fes(planner, growth):
    robot = planner.robot
    X = planner.resample(circle((0.6, 0.45), 0.15, 60))
    traces = {}
    for early in (False, True):
        obj = PathObjective(robot, X, early=early, block_growth=growth)
        bests = []
        res = spso(obj, robot.stroke_bounds(), max_evaluations=10**9, bounded=obj.bounded, rng=5,
                   callback=lambda r, seen=bests: seen.append((r.x.copy(), r.value)) or r.iterations >= 40)
        traces[early] = (res, bests, obj.evaluations)
    (ru, bu, eu), (rc, bc, ec) = traces[False], traces[True]
    np.testing.assert_array_equal(ru.x, rc.x)
    assert ru.value == rc.value and ru.iterations == rc.iterations
    for (xu, vu), (xc, vc) in zip(bu, bc):
        np.testing.assert_array_equal(xu, xc)
        assert vu == vc
    assert ec < 0.8 * eu
    assert rc.evaluations == ec and ru.evaluations == eu


def test_fe_counts_are_exact(planner, monkeypatch):
    """Count every (point, q) pair the criterion is evaluated at, independently of the fitness."""
    robot = planner.robot
    X = planner.resample(circle((0.6, 0.45), 0.1, 30))
    pairs = []
    original = PathObjective.criterion

    def counting(self, q, index=slice(None)):
        f = original(self, q, index)
        pairs.append(f.size)
        return f

    monkeypatch.setattr(PathObjective, "criterion", counting)
    for early in (False, True):
        pairs.clear()
        obj = PathObjective(robot, X, early=early)
        res = spso(obj, robot.stroke_bounds(), max_evaluations=10**9, bounded=early, rng=0,
                   callback=lambda r: r.iterations >= 10)
        assert res.evaluations == obj.evaluations == sum(pairs)
        if not early:
            assert res.evaluations == 40 * len(X) * 11


def test_plan_is_correct_and_deterministic(planner):
    path = circle((0.6, 0.45), 0.175, 220)
    t0 = time.perf_counter()
    a = planner.plan(path)
    wall = time.perf_counter() - t0
    b = planner.plan(path)
    assert a.success, a.message
    np.testing.assert_array_equal(a.q_r, b.q_r)
    assert a.evaluations == b.evaluations
    c = planner.with_settings(seed=99).plan(path)
    assert not np.array_equal(a.q_r, c.q_r)
    robot = planner.robot
    # The reported objective is the dexterity minimum over every trajectory point.
    assert a.objective == pytest.approx(robot.dexterity(a.trajectory_points, a.lambdas).min(), abs=1e-15)
    assert a.reduced_objective == pytest.approx(robot.dexterity(a.optimization_points, a.lambdas).min(), abs=1e-15)
    assert a.reduced_objective - a.objective <= planner.map.epsilon
    np.testing.assert_allclose(robot.lambdas_from_q(a.q_r), a.lambdas)
    assert np.all((a.q_r >= robot.stroke_bounds()[:, 0]) & (a.q_r <= robot.stroke_bounds()[:, 1]))
    theta, ok = robot.inverse_kinematics(a.trajectory_points, a.lambdas)
    assert ok.all()
    np.testing.assert_allclose(a.theta, theta)
    assert a.variant == "c/m" and len(a.optimization_points) < 60 and 0 < a.elapsed_s <= wall


@pytest.mark.parametrize("variant", ["u/s", "c/s", "u/m", "c/m"])
def test_every_variant_finds_a_good_setting(planner, variant):
    p = planner.with_settings(variant=variant, max_evaluations=200_000, stagnation=30)
    plan = p.plan(circle((0.6, 0.45), 0.175, 220))
    assert plan.success and plan.variant == variant
    assert plan.objective > 0.44          # F*_X of this path is 0.469 (long runs)


@pytest.mark.parametrize("poses, match", [
    (np.zeros((0, 3)), "path is empty"),
    (np.array([[0.6, 0.45, 0.0]]), "at least two distinct poses"),
    (np.array([[0.6, 0.45, 0.0], [0.6, 0.45, 0.0]]), "at least two distinct poses"),
    (np.array([[0.6, 0.45, 0.0], [np.nan, 0.45, 0.0]]), r"non-finite values .* pose 1"),
    (np.array([[0.6, 0.45, 0.0], [0.6, np.inf, 0.0]]), "non-finite"),
    (np.array([[0.6, 0.45, 0.0], [1.5, 0.45, 0.0]]), r"pose 1 at \(1.500, 0.450\) m is outside the workspace"),
    (np.zeros((4, 2)), r"shape \(N, 3\)"),
    ([["a", "b", "c"]], "not numeric"),
    (circle((0.05, 1.05), 0.03, 20, phi=2.0), "no actuator setting found that reaches every pose"),
])
def test_bad_input_gives_a_clear_refusal(planner, poses, match):
    plan = planner.plan(poses)
    assert not plan.success
    assert re.search(match, plan.message), plan.message
    assert "\n" not in plan.message and plan.q_r.shape == (3,)


def test_minimum_dexterity_and_maximum_length(planner):
    plan = planner.with_settings(min_dexterity=0.99).plan(circle((0.6, 0.45), 0.1, 50))
    assert not plan.success and "below the minimum 0.9900" in plan.message
    plan = planner.with_settings(max_poses=10).plan(circle((0.6, 0.45), 0.1, 50))
    assert not plan.success and "more than the maximum of 10" in plan.message
    # Few poses but a long way (here 40 m back and forth): refused before any resampling or cover.
    zigzag = np.array([[0.4 + 0.4 * (i % 2), 0.45, 0.0] for i in range(101)])
    plan = planner.with_settings(max_path_length=30.0).plan(zigzag)
    assert not plan.success and "path is 40.0 m long, more than max_path_length = 30 m" in plan.message
    assert "about 8,000 trajectory points" in plan.message and plan.evaluations == 0
    assert planner.with_settings(max_path_length=50.0).plan(zigzag).success


def test_settings_are_validated():
    with pytest.raises(ValueError, match="variant must be one of"):
        PlannerSettings(variant="x/y")
    with pytest.raises(ValueError, match="time_budget must be > 0"):
        PlannerSettings(time_budget=-1.0)
    with pytest.raises(ValueError, match="min_dexterity must be in"):
        PlannerSettings(min_dexterity=2.0)
    with pytest.raises(ValueError, match="max_path_length must be a finite length > 0 m"):
        PlannerSettings(max_path_length=float("inf"))


def test_from_files_refuses_a_map_of_another_robot(tmp_path):
    import yaml
    data = yaml.safe_load(ROBOT_YAML.read_text())
    data["robot"]["chains"][0]["link_lengths"] = [0.61, 0.6]
    other = tmp_path / "robot.yaml"
    other.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="another robot geometry.*ros2 run prrr_planner build_map --robot"):
        RedundancyPlanner.from_files(other, MAP3)


def test_planner_uses_map_redundancy():
    p1 = RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r1.npz", time_budget=None)
    plan = p1.plan(circle((0.6, 0.45), 0.1, 50))
    assert plan.success and plan.q_r.shape == (1,) and plan.lambdas[1:].tolist() == [0.0, 0.0]
    assert load_map(ROOT / "config" / "maps" / "radius_map_r1.npz").redundancy == 1


def test_with_settings_shares_the_disc_queries(planner):
    same = planner.with_settings(variant="u/m", seed=7)
    assert same.coverer is planner.coverer and same.settings.variant == "u/m"
    turned = planner.with_settings(phi_tolerance=0.01)
    assert turned.coverer is not planner.coverer and turned.coverer.phi_tolerance == 0.01


def _home_state(robot):
    from prrr_planner.core.motion import RobotState
    pose = np.asarray(robot.config.home_pose, dtype=np.float64)
    return RobotState(pose, np.r_[np.zeros(3), robot.inverse_kinematics(pose[None], np.zeros(3)).theta[0]])


def test_plan_with_start_stays_on_the_robots_side_of_the_singularities(planner):
    """Rotated circles from home: with start, every path point has the robot's sign of det A (issue 11).

    Without start the optimizer picks the other side for some of them (|yaw| ≳ 0.5); with start a plan on
    the robot's side is found for each of those.
    """
    robot = planner.robot
    start = _home_state(robot)
    side = planner.start_side(start)
    assert side in (1.0, -1.0)
    rng = np.random.default_rng(5)
    (x0, x1), (y0, y1) = robot.config.workspace
    checked, flipped = 0, []
    while checked < 25:
        radius, yaw = rng.uniform(0.06, 0.1), rng.uniform(-1.2, 1.2)
        path = circle((rng.uniform(x0 + radius, x1 - radius), rng.uniform(y0 + radius, y1 - radius)), radius, 60,
                      phi=yaw)
        free = planner.plan(path)
        if not (free.success and free.objective >= 0.1):
            continue
        checked += 1
        signed = planner.plan(path, start)
        if robot.singularity_side(free.trajectory_points[:1], free.lambdas)[0] != side:
            flipped.append(yaw)
            assert signed.success, (yaw, signed.message)
        if signed.success:
            sides = robot.singularity_side(signed.trajectory_points, signed.lambdas)
            assert np.all(sides == side), yaw
            assert signed.objective > 0 and signed.objective <= free.objective + 0.05
    assert len(flipped) >= 3 and min(abs(y) for y in flipped) > 0.1


def test_plan_without_start_is_unchanged_and_a_singular_start_is_refused(planner):
    from prrr_planner.core.motion import RobotState
    path = circle((0.6, 0.45), 0.1, 40, phi=0.3)
    a, b = planner.plan(path), planner.plan(path, None)
    np.testing.assert_array_equal(a.q_r, b.q_r)
    assert a.objective == b.objective and a.evaluations == b.evaluations
    # The home pose with λ₁ beyond its stroke: no side to plan on.
    bad = RobotState(np.asarray(planner.robot.config.home_pose), np.r_[0.6, 0.0, 0.0, 0.0, 0.0, 0.0])
    plan = planner.plan(path, bad)
    assert not plan.success and "on no side of the type-two singularities" in plan.message


def test_signed_numpy_planner_equals_the_compiled_one(planner):
    """plan(poses, start) with the numpy reference (block_growth=1) and the compiled kernels: same q_r."""
    from prrr_planner.core import jit
    if not jit.available():
        pytest.skip("numba is not installed")
    start = _home_state(planner.robot)
    path = circle((0.764, 0.291), 0.062, 60, phi=1.198)      # the free optimum is on the other side
    ref = planner.with_settings(compiled=False, block_growth=1).plan(path, start)
    fast = planner.with_settings(compiled=True).plan(path, start)
    assert ref.success and fast.success
    np.testing.assert_array_equal(fast.q_r, ref.q_r)
    assert (fast.evaluations, fast.iterations) == (ref.evaluations, ref.iterations)


def compiled_and_numpy(planner):
    """(compiled planner, numpy planner) sharing robot and map; the test is skipped without numba."""
    from prrr_planner.core import jit
    if not jit.available():
        pytest.skip("numba is not installed")
    return planner.with_settings(compiled=True), planner.with_settings(compiled=False)


def test_the_plan_s_safety_check_compiled_is_the_numpy_one_bit_for_bit(planner):
    """Criterion, θ and reachability at every trajectory point: both sides, settings all over the strokes."""
    fast, ref = compiled_and_numpy(planner)
    assert fast.compiled and not ref.compiled
    rng = np.random.default_rng(12)
    box = fast.robot.stroke_bounds()
    seen = set()
    paths = random_paths(fast, rng, 12)
    far = paths[0].copy()
    far[-5:, :2] += [1.5, 1.0]                                # beyond the chains' reach
    for X in paths + [far]:
        for side in (0.0, 1.0, -1.0):
            q = rng.uniform(box[:, 0], box[:, 1])
            lam = fast.robot.lambdas_from_q(q)
            a, b = fast._check_points(X, q, lam, side), ref._check_points(X, q, lam, side)
            for x, y in zip(a, b):
                assert x.tobytes() == y.tobytes()
            seen.update({"unreachable" if not a[2].all() else "reachable",
                         "wrong side or infeasible" if (a[0] < 0).any() else "safe"})
    assert seen == {"unreachable", "reachable", "wrong side or infeasible", "safe"}


def test_the_start_side_compiled_is_the_numpy_one(planner):
    """Robot.singularity_side against its kernel (the plan's start side): both signs and no side at all."""
    from prrr_planner.core.motion import RobotState
    fast, ref = compiled_and_numpy(planner)
    assert fast.compiled and not ref.compiled
    rng = np.random.default_rng(13)
    box = fast.robot.stroke_bounds()
    seen = set()
    for _ in range(600):
        pose = np.r_[rng.uniform(-0.2, 1.4), rng.uniform(-0.2, 1.2), rng.uniform(-np.pi, np.pi)]
        lam = fast.robot.lambdas_from_q(rng.uniform(box[:, 0], box[:, 1]))
        start = RobotState(pose, np.r_[lam, 0.0, 0.0, 0.0])
        side = fast.start_side(start)
        assert side == ref.start_side(start)
        seen.add(side)
    assert seen == {1.0, -1.0, 0.0}
