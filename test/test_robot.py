"""Kinematics and criterion of the 3(P)RRR against independent references (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_feasible
from hypothesis import given, settings
from hypothesis import strategies as st

from prrr_planner.core.kinematics.angles import wrap_angle


def loop_closure(robot, poses, theta, lambdas):
    """Φ_i = ‖P_i(x) - M_i(θ, λ)‖² - l_i2², the residual the Jacobians differentiate."""
    cfg = robot.config
    joints = robot.platform_joints(poses)
    Px, Py = joints.px.T, joints.py.T
    gx = cfg.base_joints[:, 0] + lambdas * cfg.rail_directions[:, 0]
    gy = cfg.base_joints[:, 1] + lambdas * cfg.rail_directions[:, 1]
    mx, my = gx + cfg.link1 * np.cos(theta), gy + cfg.link1 * np.sin(theta)
    return (Px - mx) ** 2 + (Py - my) ** 2 - cfg.link2 ** 2


def infeasibility(robot, poses, lambdas):
    """Total reach and stroke violation, shape (N,), m, from the geometry alone (0 exactly where feasible)."""
    cfg = robot.config
    joints = robot.platform_joints(poses)
    gx = cfg.base_joints[:, 0] + lambdas * cfg.rail_directions[:, 0]
    gy = cfg.base_joints[:, 1] + lambdas * cfg.rail_directions[:, 1]
    d = np.hypot(joints.px.T - gx, joints.py.T - gy)
    reach = np.maximum(d - (cfg.link1 + cfg.link2), 0) + np.maximum(np.abs(cfg.link1 - cfg.link2) - d, 0)
    stroke = np.maximum(lambdas - cfg.stroke_max, 0) + np.maximum(cfg.stroke_min - lambdas, 0)
    return (reach + stroke).sum(axis=-1)


def test_ik_satisfies_loop_closure(robot, rng):
    poses, lam = random_feasible(robot, rng, 2000)
    theta, feasible = robot.inverse_kinematics(poses, lam)
    assert feasible.all()
    assert np.abs(loop_closure(robot, poses, theta, lam)).max() < 1e-12
    assert np.all((theta > -np.pi) & (theta <= np.pi))


def test_ik_fk_round_trip_1000_poses(robot, rng):
    poses, lam = random_feasible(robot, rng, 1000, min_dexterity=0.02)
    theta, feasible = robot.inverse_kinematics(poses, lam)
    assert feasible.all()
    errors = []
    for pose, th, la in zip(poses, theta, lam):
        start = pose + rng.normal(0.0, 1e-3, 3)
        sol = robot.forward_kinematics(th, la, start)
        assert sol.converged, (pose, la, sol)
        errors.append(np.abs(sol.pose - pose).max())
    assert max(errors) < 1e-9


def test_working_mode_changes_elbow(robot, rng):
    import dataclasses

    from prrr_planner.core.kinematics.robot import Robot
    poses, lam = random_feasible(robot, rng, 200)
    left = Robot(dataclasses.replace(robot.config, working_mode="elbow_left"))
    th_r, _ = robot.inverse_kinematics(poses, lam)
    th_l, ok = left.inverse_kinematics(poses, lam)
    assert ok.all()
    assert np.abs(loop_closure(left, poses, th_l, lam)).max() < 1e-12
    # The two elbows are mirror images about G-P, so they differ unless a chain is stretched.
    assert np.median(np.abs(wrap_angle(th_r - th_l))) > 0.1


def test_jacobians_match_finite_differences_of_loop_closure(robot, rng):
    poses, lam = random_feasible(robot, rng, 50, min_dexterity=0.01)
    theta, _ = robot.inverse_kinematics(poses, lam)
    A, B = robot.jacobians(poses, lam)
    h = 1e-6
    for k in range(3):
        dp = np.zeros(3)
        dp[k] = h
        dphi = (loop_closure(robot, poses + dp, theta, lam)
                - loop_closure(robot, poses - dp, theta, lam)) / (2 * h)
        np.testing.assert_allclose(A[:, :, k], 0.5 * dphi, atol=1e-8)
        dphi_t = (loop_closure(robot, poses, theta + dp, lam)
                  - loop_closure(robot, poses, theta - dp, lam)) / (2 * h)
        np.testing.assert_allclose(B[:, :, k], -0.5 * dphi_t, atol=1e-8)


def test_jacobian_maps_joint_rates_to_platform_twist(robot, rng):
    """J = A⁻¹B predicts the pose change that the FK gives for a small step in θ."""
    poses, lam = random_feasible(robot, rng, 20, min_dexterity=0.1)
    theta, _ = robot.inverse_kinematics(poses, lam)
    A, B = robot.jacobians(poses, lam)
    J = np.linalg.solve(A, B)
    for pose, th, la, j in zip(poses, theta, lam, J):
        dth = rng.normal(0, 1e-6, 3)
        plus = robot.forward_kinematics(th + dth, la, pose)
        minus = robot.forward_kinematics(th - dth, la, pose)
        assert plus.converged and minus.converged
        # Central difference: the second-order term cancels.
        np.testing.assert_allclose(0.5 * (plus.pose - minus.pose), j @ dth, rtol=1e-5, atol=1e-13)


def test_dexterity_equals_numpy_condition_number(robot, rng):
    poses, lam = random_feasible(robot, rng, 5000)
    f = robot.dexterity(poses, lam)
    A, B = robot.jacobians(poses, lam)
    J = np.linalg.solve(A, B)
    J[:, 2, :] *= robot.config.characteristic_length
    reference = 1.0 / np.linalg.cond(J)
    np.testing.assert_allclose(f, reference, rtol=1e-6, atol=1e-10)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-0.5, 1.7), y=st.floats(-0.5, 1.6), phi=st.floats(-3.2, 3.2),
       l1=st.floats(-0.6, 0.9), l2=st.floats(-0.3, 1.0), l3=st.floats(-0.3, 1.0))
def test_dexterity_bounded_and_zero_when_infeasible(robot, x, y, phi, l1, l2, l3):
    pose, lam = np.array([[x, y, phi]]), np.array([l1, l2, l3])
    f = robot.dexterity(pose, lam)
    _, feasible = robot.inverse_kinematics(pose, lam)
    assert 0.0 <= f[0] <= 1.0
    if not feasible[0]:
        assert f[0] == 0.0
        # The penalty is the violation (at least 1e-12, so that it is < 0 on the reach boundary too).
        violation = infeasibility(robot, pose, lam)[0]
        assert robot.objective(pose, lam)[0] == pytest.approx(-max(violation, 1e-12), rel=1e-9, abs=1e-15)
    else:
        assert robot.objective(pose, lam)[0] == f[0]


def test_dexterity_tends_to_zero_at_constructed_type_two_singularity(robot, rng):
    """Bisect det(A) = 0 on a feasible segment, then approach that pose."""
    found = 0
    for _ in range(2000):
        p0, lam = random_feasible(robot, rng, 1)
        p1 = p0 + np.r_[rng.normal(0, 0.05, 2), rng.normal(0, 0.2)]
        seg = p0 + np.linspace(0, 1, 200)[:, None] * (p1 - p0)
        _, feasible = robot.inverse_kinematics(seg, lam[0])
        if not feasible.all():
            continue
        det = np.linalg.det(robot.jacobians(seg, lam[0]).A)
        flips = np.nonzero(np.sign(det[:-1]) != np.sign(det[1:]))[0]
        if not len(flips):
            continue
        a, b = seg[flips[0]], seg[flips[0] + 1]
        da = np.linalg.det(robot.jacobians(a, lam[0]).A)[0]
        for _ in range(80):
            mid = 0.5 * (a + b)
            dm = np.linalg.det(robot.jacobians(mid, lam[0]).A)[0]
            if np.sign(dm) == np.sign(da):
                a, da = mid, dm
            else:
                b = mid
        distances = np.array([1e-2, 1e-3, 1e-4, 1e-6, 1e-8])
        direction = (p0 - a)[0] / np.linalg.norm(p0 - a)
        approach = a + distances[:, None] * direction
        f = robot.dexterity(approach, lam[0])
        assert np.all(np.diff(f) < 0), f           # falls monotonically as we close in
        assert f[-1] < 1e-6 and f[0] > 1e-4
        assert robot.dexterity(a, lam[0])[0] < 1e-6
        found += 1
        if found == 3:
            return
    pytest.fail("no type-two singularity found on random feasible segments")


def test_infeasible_poses_flagged(robot):
    far = np.array([[5.0, 5.0, 0.0], [0.6, 0.45, 0.0], [0.6, 0.45, 0.0], [np.nan, 0.4, 0.0]])
    lam = np.array([[0, 0, 0], [0, 0, 0], [0.0, 0.95, 0.0], [0, 0, 0]])  # 0.95 > stroke max 0.8
    theta, feasible = robot.inverse_kinematics(far, lam)
    assert feasible.tolist() == [False, True, False, False]
    assert np.isnan(theta[~feasible]).all()
    assert robot.dexterity(far, lam)[[0, 2, 3]].tolist() == [0.0, 0.0, 0.0]
    penalty = robot.objective(far, lam)
    assert penalty[0] < penalty[2] < 0.0 < penalty[1]   # graded: farther out is worse
    A, B = robot.jacobians(far, lam)
    assert np.isnan(A[0]).all() and np.isfinite(A[1]).all()


def test_lambdas_from_q_and_stroke_bounds(robot):
    r1 = robot.with_redundancy(1)
    assert r1.lambdas_from_q([0.3]).tolist() == [0.3, 0.0, 0.0]
    assert r1.stroke_bounds().tolist() == [[-0.5, 0.5]]
    r2 = robot.with_redundancy(2)
    assert r2.lambdas_from_q([[0.1, 0.2]]).tolist() == [[0.1, 0.2, 0.0]]
    assert robot.stroke_bounds().tolist() == [[-0.5, 0.5], [-0.2, 0.8], [-0.2, 0.8]]
    assert robot.with_redundancy(0).lambdas_from_q(np.zeros(0)).tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="last axis r = 3"):
        robot.lambdas_from_q([0.1, 0.2])
    with pytest.raises(ValueError, match="0..3"):
        robot.with_redundancy(4)


@pytest.mark.parametrize("poses, lambdas, match", [
    (np.zeros((5, 2)), np.zeros(3), r"poses must have shape \(N, 3\).*\(5, 2\)"),
    (np.zeros((2, 3, 3)), np.zeros(3), r"poses must have shape"),
    (np.array([["a", "b", "c"]]), np.zeros(3), "real numeric array"),
    (np.zeros((4, 3)), np.zeros(2), r"lambdas must have shape"),
    (np.zeros((4, 3)), np.zeros((3, 3)), "lambdas has 3 rows but poses has 4"),
    (np.zeros((1, 3)), np.array([1j, 0, 0]), "real numeric array"),
])
def test_shape_and_dtype_errors_are_clear(robot, poses, lambdas, match):
    with pytest.raises(ValueError, match=match):
        robot.dexterity(poses, lambdas)


def test_forward_kinematics_reports_non_convergence(robot):
    theta, _ = robot.inverse_kinematics([[0.6, 0.45, 0.0]], np.zeros(3))
    # Angles no assembly can reach: the chains cannot close.
    sol = robot.forward_kinematics(theta[0] + np.array([2.5, -2.5, 2.5]), np.zeros(3), [0.6, 0.45, 0.0])
    assert not sol.converged
    with pytest.raises(ValueError, match="theta"):
        robot.forward_kinematics([0.0, 0.0], np.zeros(3), [0.6, 0.45, 0.0])


def test_geometry_hash_tracks_geometry_not_redundancy(robot):
    import dataclasses

    from prrr_planner.core.kinematics.robot import Robot
    assert robot.geometry_hash() == robot.with_redundancy(1).geometry_hash()
    moved = Robot(dataclasses.replace(robot.config, characteristic_length=0.2))
    assert moved.geometry_hash() != robot.geometry_hash()
