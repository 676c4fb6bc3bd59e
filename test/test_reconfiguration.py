"""The reconfiguration search (core/execution/reconfiguration.py), its results executed and checked (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_feasible

from prrr_planner.core import jit
from prrr_planner.core.execution.motion_check import check_motion
from prrr_planner.core.execution.reconfiguration import search
from prrr_planner.core.execution.settings import MotionSettings
from prrr_planner.core.execution.trajectory import build_trajectory
from prrr_planner.core.motion import RobotState

SPACING, MIN_DEX = 0.005, 0.05
# From home, the straight lines to this (pose, λ) all fall below the minimum dexterity (found by a
# random search over goal configurations); a motion around exists.
AROUND = (np.array([0.9616, 0.9295, 1.3052]), np.array([0.0898, 0.3023, -0.1624]))


def home(robot):
    pose = np.asarray(robot.config.home_pose, dtype=np.float64)
    return pose, np.zeros(3), robot.inverse_kinematics(pose[None], np.zeros(3)).theta[0]


def assert_safe(robot, r, start, goal, side, min_dexterity=MIN_DEX):
    """Steps ≤ spacing in (x, y, L·φ) and in λ, the ends exact, every sample safe by the numpy criterion."""
    L = robot.config.characteristic_length
    d = np.diff(np.hstack([r.poses, r.lambdas]), axis=0)
    assert np.linalg.norm(d[:, :3] * [1, 1, L], axis=1).max() <= SPACING * (1 + 1e-9)
    assert np.linalg.norm(d[:, 3:], axis=1).max() <= SPACING * (1 + 1e-9)
    np.testing.assert_array_equal(np.r_[r.poses[0], r.lambdas[0]], np.r_[start[0], start[1]])
    np.testing.assert_allclose(np.r_[r.poses[-1], r.lambdas[-1]], np.r_[goal[0], goal[1]], atol=1e-12)
    st = robot.state(r.poses, r.lambdas)
    f, det = robot.dexterity_and_det_from_state(st)
    assert st.feasible.all() and f.min() >= min_dexterity and np.all(np.sign(det) == side)


class ShortPath:
    """A plan's two fields build_trajectory reads: a 3 mm path at the goal with the goal's λ."""

    def __init__(self, goal_pose, goal_lambdas):
        self.trajectory_points = np.vstack([goal_pose, goal_pose + [0.003, 0.0, 0.0]])
        self.lambdas = goal_lambdas


def executed(robot, goal_pose, goal_lambdas, start, settings: MotionSettings):
    """build_trajectory from ``start`` to a short path at the goal, then check_motion of the result."""
    state = RobotState(start[0], np.r_[start[1], start[2]])
    res = build_trajectory(robot, ShortPath(goal_pose, goal_lambdas), state, settings,
                           limits=robot.config.motion_limits, min_dexterity=MIN_DEX, spacing=SPACING)
    assert res.success, res.message
    check = check_motion(robot, res.trajectory, start_pose=start[0], min_dexterity=MIN_DEX, substeps=4)
    return res, check


def test_search_finds_a_safe_motion_where_the_straight_lines_fail(robot):
    start = home(robot)
    side = robot.singularity_side(start[0][None], start[1])[0]
    straight = search(robot, start[0], start[1], *AROUND, spacing=SPACING, min_dexterity=MIN_DEX, max_iterations=0)
    assert not straight.success
    for order in ("together: dexterity 0.04", "actuators first: dexterity 0.04", "platform first: unreachable"):
        assert order in straight.message
    r = search(robot, start[0], start[1], *AROUND, spacing=SPACING, min_dexterity=MIN_DEX, time_budget=1.0, rng=0)
    assert r.success and r.method == "search" and r.search_s > 0 and r.nodes > 2, r.message
    assert_safe(robot, r, start, AROUND, side)
    res, check = executed(robot, *AROUND, start, MotionSettings(reconfiguration_budget=1.0, seed=0))
    assert "reconfiguration (search:" in res.message
    assert check.ok, check.reason
    assert check.min_dexterity >= MIN_DEX


def test_search_at_a_high_minimum_dexterity(robot):
    """A minimum dexterity of 0.3: every straight order dips below it, RRT-Connect goes around (tens of nodes)."""
    start = home(robot)
    goal = (np.array([1.0757, 0.8648, 0.9501]), np.array([0.015, 0.5164, 0.161]))
    kw = {"spacing": SPACING, "min_dexterity": 0.3}
    assert not search(robot, start[0], start[1], *goal, max_iterations=0, **kw).success
    r = search(robot, start[0], start[1], *goal, time_budget=1.0, rng=0, **kw)
    assert r.success and r.method == "search", r.message
    f = robot.dexterity(r.poses, r.lambdas)
    assert f.min() >= 0.3


def test_a_goal_across_a_singularity_is_refused_with_the_reason(robot, rng):
    start = home(robot)
    side = robot.singularity_side(start[0][None], start[1])[0]
    poses, lams = random_feasible(robot, rng, 400, min_dexterity=0.1)
    across = np.flatnonzero(robot.singularity_side(poses, lams) == -side)[0]
    r = search(robot, start[0], start[1], poses[across], lams[across], spacing=SPACING, min_dexterity=MIN_DEX)
    assert not r.success and len(r.poses) == 0 and r.nodes == 0
    assert "across a type-two singularity from the robot" in r.message
    assert r.elapsed_s < 0.05                            # told at once, not after the budget
    assert "not safe (min dexterity 0.05)" in r.message


def test_a_search_that_runs_out_says_what_it_tried(robot):
    start = home(robot)
    r = search(robot, start[0], start[1], *AROUND, spacing=SPACING, min_dexterity=MIN_DEX, max_iterations=0, rng=0)
    assert not r.success
    assert "together: dexterity" in r.message and "no safe motion found by the search" in r.message
    # A minimum above what the goal offers: refused before any search.
    f_goal = robot.dexterity(AROUND[0][None], AROUND[1])[0]
    r = search(robot, start[0], start[1], *AROUND, spacing=SPACING, min_dexterity=f_goal + 0.01)
    assert not r.success and "the path start with the planned actuators has dexterity" in r.message


def test_the_search_is_reproducible_with_a_seed(robot):
    start = home(robot)
    kw = {"spacing": SPACING, "min_dexterity": MIN_DEX, "time_budget": 10.0, "max_iterations": 20_000}
    a, b, c = (search(robot, start[0], start[1], *AROUND, rng=seed, **kw) for seed in (4, 4, 5))
    assert a.success and b.success and c.success
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.lambdas, b.lambdas)
    assert a.nodes == b.nodes
    assert a.nodes != c.nodes or not np.array_equal(a.poses, c.poses)   # the seed is used


@pytest.mark.skipif(not jit.available(), reason="numba is not installed")
def test_numpy_edge_checks_give_the_same_search(robot):
    start = home(robot)
    kw = {"spacing": SPACING, "min_dexterity": MIN_DEX, "time_budget": 10.0, "max_iterations": 20_000, "rng": 1}
    fast = search(robot, start[0], start[1], *AROUND, compiled=True, **kw)
    slow = search(robot, start[0], start[1], *AROUND, compiled=False, **kw)
    assert fast.success and slow.success and fast.nodes == slow.nodes
    np.testing.assert_array_equal(fast.poses, slow.poses)


def test_every_returned_reconfiguration_passes_check_motion(robot):
    """Random goals on the robot's side: what the search returns, built and executed, is safe."""
    start = home(robot)
    side = robot.singularity_side(start[0][None], start[1])[0]
    poses, lams = random_feasible(robot, np.random.default_rng(8), 600, min_dexterity=0.1, phi_range=1.2)
    ok = robot.singularity_side(poses, lams) == side
    goals = list(zip(poses[ok][:20], lams[ok][:20])) + [AROUND]
    methods = []
    for goal in goals:
        r = search(robot, start[0], start[1], *goal, spacing=SPACING, min_dexterity=MIN_DEX, time_budget=1.0, rng=0)
        if not r.success:
            continue
        methods.append(r.method)
        assert_safe(robot, r, start, goal, side)
        res, check = executed(robot, *goal, start, MotionSettings(reconfiguration_budget=1.0, seed=0))
        assert check.ok, (goal, r.method, check.reason)
    assert len(methods) >= 15 and "together" in methods and "search" in methods


def test_plan_motion_plans_on_the_robots_side(robot):
    """A circle whose free optimum is across a singularity from home: plan_motion plans on home's side."""
    from conftest import ROBOT_YAML, ROOT

    from prrr_planner.core.motion import RobotState, motion_for_plan
    from prrr_planner.core.planner import RedundancyPlanner
    from prrr_planner.tools.paths import circle
    planner = RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz",
                                           time_budget=None, seed=0, min_dexterity=MIN_DEX)
    pose, lam, theta = home(robot)
    start = RobotState(pose, np.r_[lam, theta])
    path = circle((0.764, 0.291), 0.062, 60, phi=1.198)
    free = planner.plan(path)
    assert free.success and planner.robot.singularity_side(free.trajectory_points[:1], free.lambdas)[0] \
        == -planner.start_side(start)
    refused = motion_for_plan(planner, free, start)
    assert not refused.success and "across a type-two singularity from the robot" in refused.message
    m = planner.plan_motion(path, start)
    assert m.success, m.message
    np.testing.assert_array_equal(m.plan.q_r, planner.plan(path, start).q_r)
    assert m.check.ok and m.check.min_dexterity >= MIN_DEX


def _turned_past_pi(planner):
    """The robot at rest after an ok path that turned it to φ = -3.2 (reported wrapped, +3.08), and a yaw-0 plan.

    Turning to φ = 0 the short way (-3.08 rad) continues past -π; the way back (+3.2 rad) is the way it came.
    """
    from prrr_planner.core.motion import RobotState
    pose, lam, theta = home(planner.robot)
    yaw = np.angle(np.exp(1j * np.linspace(-3.0, -3.2, 20)))
    first = planner.plan_motion(np.column_stack([np.linspace(0.7, 0.73, 20), np.full(20, 0.4), yaw]),
                                RobotState(pose, np.r_[lam, theta]))
    assert first.success, first.message
    end = first.trajectory.poses[-1].copy()
    assert end[2] == pytest.approx(-3.2, abs=1e-6)
    end[2] = np.angle(np.exp(1j * end[2]))
    start = RobotState(end, first.trajectory.positions[-1])
    path = np.array([[0.7, 0.4, 0.0], [0.72, 0.4, 0.0]])
    return start, path, planner.plan(path, start)


@pytest.fixture(scope="module")
def planner_002():
    from conftest import ROBOT_YAML, ROOT

    from prrr_planner.core.planner import RedundancyPlanner
    return RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz",
                                        time_budget=None, seed=3, min_dexterity=0.02,
                                        stroke_margin=0.0)   # the plans this case was found with


def test_a_robot_turned_past_pi_turns_back_the_long_way(planner_002):
    """Issue 17: no motion turns the short way within the search's limit; the long way round is safe."""
    robot = planner_002.robot
    start, path, plan = _turned_past_pi(planner_002)
    assert plan.success, plan.message
    kw = {"spacing": planner_002.map.delta, "min_dexterity": 0.02, "max_iterations": 0, "rng": 0}
    r = search(robot, start.pose, start.joints[:3], plan.trajectory_points[0], plan.lambdas, **kw)
    assert r.success and r.long_way and r.method == "together", r.message
    assert "turning the long way (+3.200 rad)" in r.message
    assert r.poses[-1, 2] - r.poses[0, 2] == pytest.approx(3.2, abs=1e-6)      # back the way it came
    side = robot.singularity_side(start.pose[None], start.joints[:3])[0]
    goal = (plan.trajectory_points[0] + [0.0, 0.0, 2 * np.pi], plan.lambdas)
    assert_safe(robot, r, (start.pose, start.joints[:3]), goal, side, min_dexterity=0.02)
    # Built and checked as the robot runs it (a budget too short for any search): the long way, safe.
    from prrr_planner.core.motion import motion_for_plan
    m = motion_for_plan(planner_002, plan, start, MotionSettings(reconfiguration_budget=1e-4))
    assert m.success, m.message
    assert "turning the long way" in m.message and m.reconfiguration.long_way
    assert np.abs(np.diff(m.trajectory.poses[:, 2])).max() < 0.1                # no 2π jump onto the path
    assert abs(np.angle(np.exp(1j * (m.check.end_pose[2] - path[-1, 2])))) < 1e-6


def test_a_refusal_says_both_turn_directions_were_tried(robot):
    start = home(robot)
    r = search(robot, start[0], start[1], *AROUND, spacing=SPACING, min_dexterity=MIN_DEX, max_iterations=0, rng=0)
    assert not r.success and not r.long_way
    short, long = r.message.split("; turning the long way")
    assert "turning the short way (+1.305 rad): together: dexterity" in short and "search" in short
    assert long.startswith(" (-4.978 rad): together:") and "no safe motion found by the search" in long
