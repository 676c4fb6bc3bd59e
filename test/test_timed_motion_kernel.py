"""The compiled timing of both motion parts (execution/timed_motion_compiled.py) against the numpy form: bitwise."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

from prrr_planner.core import jit
from prrr_planner.core.execution import timed_motion_compiled as tmc
from prrr_planner.core.execution import trajectory as tr
from prrr_planner.core.execution.timing import path_parameter, path_speed_limit
from prrr_planner.core.motion import MotionSettings, RobotState
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle, figure_eight

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
FIELDS = ("times", "positions", "velocities", "accelerations", "poses")


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz",
                                        time_budget=None, stagnation=8, seed=5, min_dexterity=0.05)


def _both(monkeypatch, planner, path, start, settings=None):
    """The motion with the compiled call and with the numpy form (the call answering None); whether it was used."""
    used = []
    real = tmc.timed_motion

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        used.append(out is not None)
        return out

    monkeypatch.setattr(tmc, "timed_motion", spy)
    fast = planner.plan_motion(path, start, settings)
    monkeypatch.setattr(tmc, "timed_motion", lambda *args, **kwargs: None)
    slow = planner.plan_motion(path, start, settings)
    monkeypatch.setattr(tmc, "timed_motion", real)
    return fast, slow, any(used)


def _assert_same(fast, slow):
    assert fast.success == slow.success and fast.message == slow.message
    if fast.trajectory is None:
        return
    for name in FIELDS:
        a, b = getattr(fast.trajectory, name), getattr(slow.trajectory, name)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert fast.trajectory.reconfiguration_points == slow.trajectory.reconfiguration_points


def test_planned_motions_are_bitwise_the_numpy_forms(monkeypatch, planner):
    rng = np.random.default_rng(17)
    home = RobotState.at_rest(planner.robot)
    done = 0
    while done < 8:
        c = rng.uniform([0.45, 0.35], [0.75, 0.55])
        path = circle(c, rng.uniform(0.05, 0.15), 120) if done % 2 else figure_eight(c, 0.08, 120)
        fast, slow, used = _both(monkeypatch, planner, path, home)
        if not fast.success:
            continue
        assert used
        _assert_same(fast, slow)
        # and from the robot moving along that motion (the stop, then the same two parts)
        t = fast.trajectory.times[len(fast.trajectory.times) // 2]
        js = fast.trajectory.sample(t)
        seed = int(js.segment[0])
        fk = planner.robot.forward_kinematics(js.positions[0, 3:], js.positions[0, :3], fast.trajectory.poses[seed])
        moving = RobotState(fk.pose, js.positions[0], js.velocities[0])
        _assert_same(*_both(monkeypatch, planner, path + [0.01, 0.0, 0.0], moving)[:2])
        done += 1


class _TwoPoses:
    """A plan's two fields build_trajectory reads: a path of two poses 3 mm apart."""

    def __init__(self, pose, lambdas):
        self.trajectory_points = np.vstack([pose, pose + [0.003, 0.0, 0.0]])
        self.lambdas = lambdas


def test_the_numpy_form_takes_the_cases_the_kernel_leaves(monkeypatch, planner):
    """A path of two waypoints (one piece of two: the rest-to-rest quintic): None, then the numpy form."""
    robot = planner.robot
    plan = planner.plan(circle((0.6, 0.45), 0.1, 60))
    two = _TwoPoses(plan.trajectory_points[0], plan.lambdas)
    used = []
    real = tmc.timed_motion
    monkeypatch.setattr(tmc, "timed_motion", lambda *a, **k: used.append(real(*a, **k)))
    kw = {"limits": robot.config.motion_limits, "min_dexterity": 0.05}
    res = tr.build_trajectory(robot, two, RobotState.at_rest(robot), MotionSettings(), **kw)
    assert res.success and used == [None], res.message
    monkeypatch.setattr(tmc, "timed_motion", real)
    again = tr.build_trajectory(robot, two, RobotState.at_rest(robot), MotionSettings(), **kw)
    for name in FIELDS:
        assert getattr(res.trajectory, name).tobytes() == getattr(again.trajectory, name).tobytes(), name


def test_corners_and_path_parameters_are_the_numpy_ones():
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(3, 60))
        steps = rng.standard_normal((n, 6)) * 10.0 ** rng.integers(-6, 0, (n, 1))
        steps[rng.random(n) < 0.2] *= -1.0                       # some sharp turns
        c = np.cumsum(steps, axis=0)
        ends = tmc._corner_ends(c, tr.CORNER_COS)
        expected = [p.start for p in tr.pieces_at_corners(c)] + [len(c) - 1]
        np.testing.assert_array_equal(ends, expected)
        q = c[:, ::-1].copy()
        s, speed, ok = tmc._piece_inputs(q, c, 0.1)
        reference = path_parameter(q)
        cart = np.sqrt((np.diff(c[:, :3], axis=0) ** 2).sum(axis=1))
        assert ok and s.tobytes() == reference.tobytes()
        assert speed.tobytes() == path_speed_limit(reference, cart, 0.1).tobytes()


def test_moving_rows_are_the_numpy_ones():
    positions = np.repeat(np.arange(6.0)[:, None], 6, axis=1)
    positions = np.repeat(positions, [1, 2, 1, 3, 1, 1], axis=0)       # repeated waypoints
    keep = tmc._moving(positions, 1, len(positions) - 1)
    sel = np.arange(1, len(positions))
    moving = np.r_[True, np.any(np.diff(positions[sel], axis=0) != 0, axis=1)]
    np.testing.assert_array_equal(keep, sel[moving])


def test_a_long_reconfiguration_and_speed_settings(monkeypatch, planner):
    home = RobotState.at_rest(planner.robot)
    path = circle((0.7, 0.5), 0.1, 80)
    for settings in (MotionSettings(0.05, 0.02), MotionSettings(0.3, 0.2)):
        fast, slow, used = _both(monkeypatch, planner, path, home, settings)
        assert fast.success and used, fast.message
        _assert_same(fast, slow)


@pytest.mark.parametrize("mode", ["elbow_right", "elbow_left"])
def test_waypoint_ik_is_the_numpy_ones(robot, mode):
    """kinematics.compiled.inverse_kinematics_rows against Robot.ik_from_state(Robot.state(...)), bitwise."""
    import dataclasses

    from prrr_planner.core.kinematics.compiled import inverse_kinematics_rows
    from prrr_planner.core.kinematics.geometry import kernel_geometry
    from prrr_planner.core.kinematics.robot import Robot
    turned = Robot(dataclasses.replace(robot.config, working_mode=mode))
    rng = np.random.default_rng(4)
    poses = np.column_stack([rng.uniform(0.0, 1.2, 5000), rng.uniform(0.0, 1.1, 5000), rng.uniform(-7.0, 7.0, 5000)])
    lams = rng.uniform(-0.3, 0.6, (5000, 3))
    ik = turned.ik_from_state(turned.state(poses, lams))
    theta, ok = inverse_kinematics_rows(poses, lams, kernel_geometry(turned))
    assert 0.2 < ok.mean() < 0.9                                   # both reachable and unreachable poses
    np.testing.assert_array_equal(ok, ik.feasible)
    assert theta.tobytes() == ik.theta.tobytes()


def test_peak_maxima_are_the_largest_segment_peaks():
    """timing_quintic_compiled.peak_maxima against segment_peaks(...).max(axis=1), bitwise, NaN included."""
    from prrr_planner.core.execution import timing_quintic_compiled as tqc
    rng = np.random.default_rng(6)
    for n in (2, 3, 40):
        times = np.r_[0.0, np.cumsum(rng.uniform(0.01, 0.1, n - 1))]
        q, v, a = (rng.standard_normal((n, 6)) for _ in range(3))
        q[:, 0] = 0.2                                                   # a locked joint
        v[:, 0] = a[:, 0] = 0.0
        expected = tqc.segment_peaks(times, q, v, a).max(axis=1)
        assert tqc.peak_maxima(times, q, v, a).tobytes() == expected.tobytes()
        q[n // 2, 3] = np.nan
        expected = tqc.segment_peaks(times, q, v, a).max(axis=1)
        got = tqc.peak_maxima(times, q, v, a)
        assert np.isnan(expected).any() and got.tobytes() == expected.tobytes()


def test_a_joint_at_rest_has_peaks_of_plus_zero_in_both_forms():
    from prrr_planner.core.execution import timing_quintic_compiled as tqc
    from prrr_planner.core.execution.timing import segment_peaks
    rng = np.random.default_rng(8)
    times = np.r_[0.0, np.cumsum(rng.uniform(0.01, 0.1, 29))]
    q, v, a = (rng.standard_normal((30, 6)) for _ in range(3))
    q[:, 1], v[:, 1], a[:, 1] = 0.3, -0.0, -0.0                    # at rest, zeros of either sign
    q[10:, 2], v[10:, 2], a[10:, 2] = q[10, 2], 0.0, 0.0           # comes to rest at waypoint 10
    compiled, reference = tqc.segment_peaks(times, q, v, a), segment_peaks(times, q, v, a)
    assert compiled[:, :, 1].tobytes() == reference[:, :, 1].tobytes() == np.zeros((3, 29)).tobytes()
    assert compiled[:, 10:, 2].tobytes() == reference[:, 10:, 2].tobytes() == np.zeros((3, 19)).tobytes()
    np.testing.assert_allclose(compiled, reference, rtol=1e-9, atol=1e-12)
