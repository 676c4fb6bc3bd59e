"""The motion check bounds the dexterity between its samples (motion_bound): dips below the minimum are refused.

Issue 15, observation 8: with 4 samples per segment a motion whose sampled minimum was just above
``min_dexterity`` was reported ok while the executed motion went below it. Here such motions are
found on seeded zigzag paths, their dense-sampled minimum computed, and the check must refuse them.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT
from independent import independent_dexterity, independent_fk
from test_motion import at_home

from prrr_planner.core import jit
from prrr_planner.core.execution import motion_bound
from prrr_planner.core.execution import motion_check as mc
from prrr_planner.core.motion import MotionSettings
from prrr_planner.core.planner import RedundancyPlanner

MAP3 = ROOT / "config" / "maps" / "radius_map_r3.npz"
DENSE = 64                      # samples per segment of the "executed" motion


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, MAP3, time_budget=None, max_evaluations=3000, seed=0)


def dense_dexterity(robot, tr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, dexterity, joints) of the motion at DENSE samples per segment (the package's batch FK)."""
    frac = np.arange(DENSE) / DENSE
    t = np.r_[(tr.times[:-1, None] + frac * np.diff(tr.times)[:, None]).ravel(), tr.times[-1]]
    js = tr.sample(t)
    seg = np.minimum(js.segment, len(tr.times) - 2)
    s = np.clip((t - tr.times[seg]) / (tr.times[seg + 1] - tr.times[seg]), 0.0, 1.0)[:, None]
    guess = tr.poses[seg] + s * (tr.poses[seg + 1] - tr.poses[seg])
    fk = robot.forward_kinematics_batch(js.positions[:, 3:], js.positions[:, :3], guess)
    assert fk.converged.all()
    return t, robot.dexterity_from_state(robot.state(fk.poses, js.positions[:, :3])), js.positions


@pytest.fixture(scope="module")
def dips(planner):
    """Planned motions whose dense minimum lies below their 4-sample minimum: (trajectory, 4-sample, dense)."""
    robot, home = planner.robot, at_home(planner.robot)
    rng = np.random.default_rng(2)
    found = []
    for i in range(80):
        c = np.array([0.6, 0.45]) + rng.uniform(-0.1, 0.1, 2)
        k = int(rng.integers(3, 15))
        path = np.column_stack([c + np.cumsum(rng.uniform(-0.06, 0.06, (k, 2)), axis=0),
                                rng.uniform(-0.5, 0.5, k) * (i % 2)])
        speed = float(rng.choice([0.05, 0.1, 0.3]))
        m = planner.plan_motion(path, home, MotionSettings(cartesian_speed=speed))
        if not m.success:
            continue
        tr = m.trajectory
        t, f, q = dense_dexterity(robot, tr)
        if m.check.min_dexterity - f.min() > 2e-6:
            found.append((tr, m.check.min_dexterity, float(f.min()), q[np.argmin(f)]))
        if len(found) == 3:
            break
    assert found, "no zigzag motion dips between its 4 samples per segment"
    return found


@pytest.mark.parametrize("compiled", [False, True])
def test_a_dip_between_samples_is_refused(planner, dips, compiled):
    if compiled and not jit.available():
        pytest.skip("numba is not installed")
    robot = planner.robot
    home = robot.config.home_pose
    for tr, sampled, dense, q_low in dips:
        # The executed motion really goes below a minimum between dense and sampled (independent kinematics).
        minimum = 0.5 * (sampled + dense)
        pose = independent_fk(robot.config, tr.positions[:1], home)[0]
        poses = independent_fk(robot.config, np.vstack([tr.positions[:1], q_low]), pose)
        assert independent_dexterity(robot.config, poses[-1], q_low) < minimum
        check = mc.check_motion(robot, tr, start_pose=home, min_dexterity=minimum, compiled=compiled)
        assert not check.ok and "dexterity" in check.reason, check.reason
        # Just below the true minimum the motion is safe, and the reported minimum is the true one.
        check = mc.check_motion(robot, tr, start_pose=home, min_dexterity=dense - 1e-6, compiled=compiled)
        assert check.ok, check.reason
        assert abs(check.min_dexterity - dense) < 1e-7                 # DENSE and the bisection agree
        assert check.samples > 4 * (len(tr.times) - 1) + 1           # the bisection sampled the dip


def test_motions_far_from_the_minimum_cost_no_extra_samples(planner, dips):
    robot = planner.robot
    for tr, sampled, _, _ in dips:
        for substeps in (1, 4):
            for compiled in (False, True) if jit.available() else (False,):
                check = mc.check_motion(robot, tr, start_pose=robot.config.home_pose, min_dexterity=sampled - 0.02,
                                        substeps=substeps, compiled=compiled)
                assert check.ok and check.samples == substeps * (len(tr.times) - 1) + 1


@pytest.mark.skipif(not jit.available(), reason="numba is not installed")
def test_compiled_bisection_equals_numpy(planner, dips, monkeypatch):
    """Around the bound (ok, a sample refused, the bound refused), and with small chunks: the same result."""
    robot = planner.robot
    kinds = set()
    for chunk in (4096, 8):
        monkeypatch.setattr(mc, "_CHUNK_SAMPLES", chunk)
        for tr, sampled, dense, _ in dips:
            for minimum in np.r_[np.linspace(dense - 2e-4, sampled + 1e-6, 13), dense - 2e-8, dense + 1e-8]:
                for substeps in (2, 4):
                    got = mc.check_motion(robot, tr, start_pose=robot.config.home_pose, min_dexterity=minimum,
                                          substeps=substeps, compiled=True)
                    expected = mc.check_motion(robot, tr, start_pose=robot.config.home_pose,
                                               min_dexterity=minimum, substeps=substeps, compiled=False)
                    assert (got.ok, got.reason, got.samples) == (expected.ok, expected.reason, expected.samples)
                    if expected.ok:
                        assert got.min_dexterity == pytest.approx(expected.min_dexterity, rel=1e-14, abs=0)
                    kinds.add("ok" if expected.ok else "bound" if "may fall below" in expected.reason
                              else "sample" if "is below the minimum" in expected.reason else expected.reason)
    assert kinds == {"ok", "bound", "sample"}, kinds


def test_the_bound_of_an_interval():
    """(f_a + f_b - K h)/2 with K twice the steepest neighbouring slope; halves keep their parent's K."""
    times = np.array([0.0, 1.0, 3.0])
    dex = np.array([0.5, 0.4, 0.45, 0.5, 0.5])               # 2 substeps: samples at t = 0, 0.5, 1, 2, 3
    iv = motion_bound.first_intervals(times, dex, 2)
    np.testing.assert_allclose(iv.slope, 2.0 * np.array([0.2, 0.2, 0.1, 0.05]))
    np.testing.assert_allclose(motion_bound.lower_bound(times, iv), [0.35, 0.325, 0.375, 0.45])
    mid = motion_bound.midpoints(iv)
    np.testing.assert_allclose(mid, [0.25, 0.75, 0.25, 0.75])
    h = motion_bound.halves(times, iv, mid, np.array([0.3, 0.5, 0.45, 0.5]))
    assert h.seg.tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    np.testing.assert_allclose(h.slope[:2], [2.0 * 0.2 / 0.25, 2.0 * 0.1 / 0.25])   # steeper than the parent's
    np.testing.assert_allclose(h.slope[4:], [0.2, 0.2, 0.1, 0.1])                    # the parent's
