"""The compiled motion check (numba) against its numpy reference: the same verdicts, reasons and poses (no ROS)."""

from __future__ import annotations

import dataclasses
import re
import threading
import time

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT
from test_motion import at_home, elbow_flip

from prrr_planner.core import jit
from prrr_planner.core.execution import motion_check as mc
from prrr_planner.core.execution import motion_check_compiled as mcc
from prrr_planner.core.execution import motion_check_walk as walk
from prrr_planner.core.execution.trajectory import JointTrajectory
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.motion import MotionSettings, RobotState
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle, figure_eight

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
MAP3 = ROOT / "config" / "maps" / "radius_map_r3.npz"


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, MAP3, time_budget=None, stagnation=8, seed=5,
                                        min_dexterity=0.05)


@pytest.fixture(scope="module")
def trajectories(planner):
    """Planned motions on random circles and figure-eights, from home and from a moving start."""
    rng = np.random.default_rng(99)
    out = []
    home = at_home(planner.robot)
    while len(out) < 24:
        c = (rng.uniform(0.45, 0.75), rng.uniform(0.35, 0.55))
        if rng.integers(2):
            path = circle(c, rng.uniform(0.02, 0.15), int(rng.integers(10, 60)), phi=rng.uniform(-0.4, 0.4))
        else:
            path = figure_eight(c, rng.uniform(0.02, 0.1), 40, phi=rng.uniform(-0.4, 0.4))
        m = planner.plan_motion(path, home, MotionSettings(cartesian_speed=rng.uniform(0.05, 0.4)))
        if m.success:
            out.append(m.trajectory)
    return out


def assert_same(got, expected):
    assert (got.ok, got.reason, got.samples) == (expected.ok, expected.reason, expected.samples)
    np.testing.assert_array_equal(got.poses, expected.poses)
    if np.isnan(expected.min_dexterity):
        assert np.isnan(got.min_dexterity)
    else:
        # numpy's AVX-512 arccos may round the last bit differently from the C library's (see kinematics/compiled.py).
        assert got.min_dexterity == pytest.approx(expected.min_dexterity, rel=1e-14, abs=0)


def both(robot, trajectory, **kwargs):
    kwargs.setdefault("start_pose", robot.config.home_pose)
    return (mc.check_motion(robot, trajectory, compiled=True, **kwargs),
            mc.check_motion(robot, trajectory, compiled=False, **kwargs))


def variants(tr: JointTrajectory):
    """The planner's trajectory (quintic), as received (no poses: FK from the start), cubic, and linear."""
    yield tr
    yield JointTrajectory(tr.times, tr.positions, tr.velocities, accelerations=tr.accelerations)
    yield JointTrajectory(tr.times, tr.positions, tr.velocities)
    yield JointTrajectory(tr.times, tr.positions, None)


def test_sampling_is_the_splines(trajectories):
    """The kernel's quintic, Hermite and linear interpolation give JointTrajectory.sample's positions, bitwise."""
    rng = np.random.default_rng(1)
    q = np.empty(6)
    for tr in trajectories[:6]:
        assert tr.accelerations is not None
        for t_r in (tr, JointTrajectory(tr.times, tr.positions, tr.velocities),
                    JointTrajectory(tr.times, tr.positions, None)):
            ts = np.r_[rng.uniform(-0.1, tr.duration + 0.1, 500), tr.times, tr.times[:-1] + 0.25 * np.diff(tr.times)]
            expected = t_r.sample(ts).positions
            degree = 1 if t_r.velocities is None else (3 if t_r.accelerations is None else 5)
            vel = t_r.positions if degree == 1 else t_r.velocities
            acc = t_r.positions if degree < 5 else t_r.accelerations
            for t, row in zip(ts, expected):
                mcc._sample(t_r.times, t_r.positions, vel, acc, degree, t, q)
                np.testing.assert_array_equal(q, row)


def test_compiled_check_equals_numpy_on_planned_motions(planner, trajectories):
    robot = planner.robot
    for tr in trajectories:
        for t_r in variants(tr):
            for substeps in (1, 3, 4):
                got, expected = both(robot, t_r, min_dexterity=0.05, substeps=substeps)
                assert expected.ok
                assert_same(got, expected)


def test_compiled_check_refuses_like_numpy(planner, trajectories):
    """Refusals of every kind: the same reason, at the same sample, with the same figures."""
    robot = planner.robot
    seen = set()
    rng = np.random.default_rng(3)
    cases = []
    for tr in trajectories[:10]:
        cases.append((tr, 0.6))                                  # dexterity falls below a high minimum
        p = tr.positions.copy()
        k = int(rng.integers(len(p) // 2, len(p)))
        p[k:, 3 + int(rng.integers(3))] += rng.choice([2 * np.pi, 0.05, 0.3])    # a crank jumps
        cases.append((JointTrajectory(tr.times, p, tr.velocities, tr.poses), 0.05))
        p = tr.positions.copy()
        p[len(p) // 2:, int(rng.integers(3))] = 10.0             # an actuator far off its stroke
        cases.append((JointTrajectory(tr.times, p, tr.velocities, tr.poses), 0.05))
        v = tr.velocities.copy()
        v[len(v) // 3] *= 60.0                                   # a wild interpolation between waypoints
        cases.append((JointTrajectory(tr.times, tr.positions, v, tr.poses), 0.05))
        p = tr.positions.copy()
        p[:, 3 + int(rng.integers(3))] += 4 * np.pi              # the same mechanism, a crank past its limit
        cases.append((JointTrajectory(tr.times, p, tr.velocities, tr.poses), 0.05))
    pose, right, left = elbow_flip(robot)
    flip = JointTrajectory(np.array([0.0, 1.0]), np.vstack([right, left]), np.zeros((2, 6)))
    q0 = right
    swing = JointTrajectory(np.array([0.0, 1.0]), np.vstack([q0, q0 + [0, 0, 0, 0.9, -0.9, 0.9]]), np.zeros((2, 6)))
    for t_r, min_dex in cases:
        for v in variants(t_r):
            got, expected = both(robot, v, min_dexterity=min_dex)
            assert_same(got, expected)
            seen.add(re.sub(r"[-\d.]+", "#", expected.reason.split(" at t =")[0]))
    for tr in trajectories[:4]:                                  # a stroke that ends before the motion does
        lam = tr.positions[:, :3]
        i = int(np.argmax(lam.max(axis=0) - lam.min(axis=0)))
        top = robot.config.stroke_max.copy()
        top[i] = 0.5 * (lam[:, i].min() + lam[:, i].max())
        short = Robot(dataclasses.replace(robot.config, stroke_max=top))
        got, expected = both(short, tr, min_dexterity=0.05)
        assert_same(got, expected)
        seen.add(expected.reason.split(" at t =")[0])
    for t_r, min_dex in ((flip, 0.0), (swing, 0.05)):
        got, expected = both(robot, t_r, start_pose=pose, min_dexterity=min_dex)
        assert not expected.ok
        assert_same(got, expected)
        seen.add(expected.reason.split(" at t =")[0])
    kinds = ("cannot be assembled", "another forward-kinematics branch", "unreachable", "working mode",
             "type-two", "dexterity", "leaves its limits")
    found = {k for k in kinds if any(k in s for s in seen)}
    assert len(found) >= 5, seen                                 # the refusals are of several kinds


def test_compiled_check_across_chunks(planner):
    """More samples than one chunk (4,096): the det A reference and the lowest dexterity carry over."""
    path = circle((0.6, 0.45), 0.15, 400)
    m = planner.plan_motion(np.vstack([path, path[1:], path[1:]]), at_home(planner.robot))
    assert m.success, m.message
    tr = m.trajectory
    assert 4 * (len(tr.times) - 1) > mc._CHUNK_SAMPLES
    for t_r in variants(tr):
        for min_dex in (0.05, 0.55):
            assert_same(*both(planner.robot, t_r, min_dexterity=min_dex))


def test_compiled_assemble_waypoints_equals_python(planner, trajectories):
    robot = planner.robot
    start = robot.config.home_pose
    for tr in trajectories[:8]:
        got = mc.assemble_waypoints(robot, tr.positions, start, compiled=True)
        expected = mc.assemble_waypoints(robot, tr.positions, start, compiled=False)
        assert got[1] == expected[1] == len(tr.times)
        np.testing.assert_array_equal(got[0], expected[0])
        bad = tr.positions.copy()
        bad[len(bad) // 2, 4] = np.nan                           # this waypoint cannot assemble
        bad[len(bad) // 2 + 2, 3] += 3.0
        got = mc.assemble_waypoints(robot, bad, start, compiled=True)
        expected = mc.assemble_waypoints(robot, bad, start, compiled=False)
        assert got[1] == expected[1] == len(bad) // 2
        np.testing.assert_array_equal(got[0], expected[0])
    got = mc.assemble_waypoints(robot, np.zeros((0, 6)), start, compiled=True)
    assert got[1] == 0 and got[0].shape == (0, 3)


def test_short_and_moving_trajectories(planner):
    robot = planner.robot
    home = at_home(robot)
    one = JointTrajectory(np.array([0.0]), home.joints[None], np.zeros((1, 6)), robot.config.home_pose[None])
    assert_same(*both(robot, one, min_dexterity=0.05))
    two = JointTrajectory(np.array([0.0, 0.5]), np.vstack([home.joints, home.joints]), None)
    assert_same(*both(robot, two, min_dexterity=0.05))
    wild = RobotState(home.pose, home.joints, np.array([0.0, 0.0, 0.0, 40.0, -40.0, 40.0]))
    m = planner.plan_motion(circle((0.6, 0.45), 0.05, 20), wild)
    # 40 rad/s is 20 times the revolute joints' velocity limit: no stop within the limits exists.
    assert not m.success and "no stop within the joint limits" in m.message


def test_kernels_release_the_gil(planner, trajectories):
    """Another Python thread keeps running while check_motion checks a long motion (the kernel is nogil)."""
    assert walk._check_kernel.targetoptions.get("nogil") is True
    assert walk.chunk_samples.targetoptions.get("nogil") is True
    assert mcc._assemble_kernel.targetoptions.get("nogil") is True
    mc.warm_up()
    tr = max(trajectories, key=lambda t: len(t.times))
    span = {}

    def check():
        span["start"] = time.perf_counter()
        span["check"] = mc.check_motion(planner.robot, tr, start_pose=tr.poses[0], min_dexterity=0.05,
                                        substeps=8000, compiled=True)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=check)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    assert span["check"].ok and span["check"].samples > 100_000
    inside = [t for t in ticks if span["start"] <= t <= span["end"]]
    edges = [span["start"], *inside, span["end"]]
    longest = max(b - a for a, b in zip(edges[:-1], edges[1:]))
    # Holding the GIL, the kernel would stop this thread for (nearly) the whole check in one gap.
    assert len(inside) > 100 and longest < 0.5 * (span["end"] - span["start"]), (len(inside), longest)


def _refusal_args(robot, tr, min_dexterity):
    rules = mc._rules(robot, 4, min_dexterity)
    c = np.ascontiguousarray
    return (c(tr.times), c(tr.positions), c(tr.velocities), c(tr.accelerations), 5, c(tr.poses),
            mc.kernel_geometry(robot), rules)


def test_check_in_halves_is_the_kernel(planner, trajectories, monkeypatch):
    """Both halves at once give the sequential kernel's Refusal, field by field, also when both halves refuse."""
    monkeypatch.setattr(walk, "HALVES_FROM", 2)
    robot = planner.robot
    rng = np.random.default_rng(17)
    cases = []
    for tr in trajectories:
        cases += [(tr, 0.05), (tr, 0.6)]
        n = len(tr.times)
        for first, second in ((3, 1), (1, 3), (2, 2)):     # a kind of refusal in each half (1 FK, 2 limits, 3 none)
            p = tr.positions.copy()
            for kind, rows in ((first, slice(1, n // 3)), (second, slice(n // 2 + 1, n))):
                if kind == 1:
                    p[rows, 3 + int(rng.integers(3))] += 0.3          # a crank jumps: the chains do not close
                elif kind == 2:
                    p[rows, int(rng.integers(3))] = 10.0               # an actuator far off its stroke
            cases.append((dataclasses.replace(tr, positions=p), 0.05))
    codes = set()
    for tr, min_dex in cases:
        args = _refusal_args(robot, tr, min_dex)
        got, expected = walk.check_in_halves(*args), walk._check_kernel(*args)
        codes.add(expected.code)
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            assert a == b or (a != a and b != b), (got, expected)
    assert len(codes) >= 3, codes                          # safe, and refusals of several kinds
