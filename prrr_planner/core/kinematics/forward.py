"""Forward kinematics of the 3(P)RRR (numpy, the reference): the platform pose from the joints, by Newton.

Solves ‖P_i(x) - M_i‖² = l_i2² for x = (x, y, φ) from an initial pose nearby: Newton converges to the
assembly nearest the initial pose, so an initial pose on the intended branch (e.g. the neighbouring
waypoint's pose) keeps the branch. The Jacobian of the residual ½(‖P_i - M_i‖² - l_i2²) is A (rows e_i,
(R p_i) × e_i), so each step is one 3×3 solve by the adjugate. The compiled twin is
:func:`~prrr_planner.core.kinematics.compiled.forward_kinematics` (one configuration, the same rounding).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FK_MAX_ITERATIONS = 30      # Newton steps at most


@dataclass(frozen=True)
class FKSolution:
    """Result of :meth:`Robot.forward_kinematics` (one configuration).

    Attributes
    ----------
    pose : ndarray, shape (3,)
        (x [m], y [m], φ [rad]); the last Newton iterate if not converged.
    converged : bool
        The loop-closure residual fell below the tolerance.
    iterations : int
        Newton steps taken.
    residual : float
        Largest |‖P_i - M_i‖² - l_i2²| at ``pose``, m².
    """

    pose: np.ndarray
    converged: bool
    iterations: int
    residual: float


@dataclass(frozen=True)
class FKBatch:
    """Result of :func:`forward_kinematics_batch`.

    Attributes
    ----------
    poses : ndarray, shape (N, 3)
        (x [m], y [m], φ [rad]) per sample; the last Newton iterate where not converged.
    converged : ndarray of bool, shape (N,)
        The loop-closure residual fell below the tolerance.
    residual : ndarray, shape (N,)
        Largest |‖P_i - M_i‖² - l_i2²| per sample, m².
    iterations : ndarray of int, shape (N,)
        Newton steps taken per sample.
    """

    poses: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray


def fk_tolerance(config, tol: float = 1e-12) -> float:
    """The bound on |d² - l²| ≈ 2 l |d - l| that stands for a bound ``tol`` [m] on |d - l|, m²."""
    return tol * 2.0 * float(config.link2.max())


def elbows(config, theta: np.ndarray, lambdas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M_i = G_i(λ_i) + l_i1 (cos θ_i, sin θ_i) for θ, λ (N, 3): (mx, my), each (N, 3), chain last, m."""
    gx = config.base_joints[:, 0] + lambdas * config.rail_directions[:, 0]
    gy = config.base_joints[:, 1] + lambdas * config.rail_directions[:, 1]
    return gx + config.link1 * np.cos(theta), gy + config.link1 * np.sin(theta)


def _adjugate_step(a0: np.ndarray, a1: np.ndarray, a2: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A⁻¹ r (n, 3), ok (n,)) for A with columns a0, a1, a2 (n, 3; row i = chain i); ok False where det A ≈ 0."""
    # Columns of A⁻¹ are cross products of A's rows over det A.
    c0 = a1[:, 1] * a2[:, 2] - a2[:, 1] * a1[:, 2], a2[:, 1] * a0[:, 2] - a0[:, 1] * a2[:, 2], \
        a0[:, 1] * a1[:, 2] - a1[:, 1] * a0[:, 2]
    c1 = a1[:, 2] * a2[:, 0] - a2[:, 2] * a1[:, 0], a2[:, 2] * a0[:, 0] - a0[:, 2] * a2[:, 0], \
        a0[:, 2] * a1[:, 0] - a1[:, 2] * a0[:, 0]
    c2 = a1[:, 0] * a2[:, 1] - a2[:, 0] * a1[:, 1], a2[:, 0] * a0[:, 1] - a0[:, 0] * a2[:, 1], \
        a0[:, 0] * a1[:, 1] - a1[:, 0] * a0[:, 1]
    det = a0[:, 0] * c0[0] + a1[:, 0] * c0[1] + a2[:, 0] * c0[2]
    ok = np.abs(det) > 1e-300
    inv = 1.0 / np.where(ok, det, 1.0)
    step = np.column_stack([(c0[0] * r[:, 0] + c1[0] * r[:, 1] + c2[0] * r[:, 2]),
                            (c0[1] * r[:, 0] + c1[1] * r[:, 1] + c2[1] * r[:, 2]),
                            (c0[2] * r[:, 0] + c1[2] * r[:, 1] + c2[2] * r[:, 2])]) * inv[:, None]
    return step, ok


def forward_kinematics_batch(config, theta, lambdas, guess, *, tol: float = 1e-12,
                             max_iterations: int = FK_MAX_ITERATIONS) -> FKBatch:
    """Platform poses of N configurations, each by Newton from its own initial pose.

    Parameters
    ----------
    config : the robot's :class:`~prrr_planner.core.kinematics.config.RobotConfig`.
    theta, lambdas : (N, 3) active angles [rad] and prismatic positions [m].
    guess : (N, 3) initial poses (x [m], y [m], φ [rad]).
    tol : convergence bound on |‖P_i - M_i‖ - l_i2|, m (applied as :func:`fk_tolerance` on the squares).
    max_iterations : Newton steps at most.
    """
    th = np.asarray(theta, dtype=np.float64).reshape(-1, 3)
    lam = np.asarray(lambdas, dtype=np.float64).reshape(-1, 3)
    x = np.array(guess, dtype=np.float64).reshape(-1, 3)
    mx, my = elbows(config, th, lam)
    l2sq = config.link2 ** 2
    px, py = config.platform_joints[:, 0], config.platform_joints[:, 1]
    tol = fk_tolerance(config, tol)
    active = np.arange(len(x))
    residual = np.full(len(x), np.inf)
    converged = np.zeros(len(x), dtype=bool)
    steps = np.zeros(len(x), dtype=np.int64)
    for _ in range(max_iterations + 1):
        xa = x[active]
        c, s = np.cos(xa[:, 2:3]), np.sin(xa[:, 2:3])
        rpx, rpy = px * c - py * s, px * s + py * c
        ex, ey = xa[:, 0:1] + rpx - mx[active], xa[:, 1:2] + rpy - my[active]
        res = 0.5 * (ex * ex + ey * ey - l2sq)         # its Jacobian is A (rows e_i, (R p_i) × e_i)
        worst = 2.0 * np.abs(res).max(axis=1)
        residual[active] = worst
        done = worst < tol
        converged[active[done]] = True
        keep = ~done & np.isfinite(worst)
        if not keep.any():
            break
        active = active[keep]
        a0, a1 = ex[keep], ey[keep]
        step, ok = _adjugate_step(a0, a1, rpx[keep] * a1 - rpy[keep] * a0, res[keep])
        x[active[ok]] -= step[ok]
        active = active[ok]
        steps[active] += 1
    return FKBatch(x, converged, residual, steps)


def forward_kinematics(config, theta, lambdas, initial_pose, *, tol: float = 1e-12,
                       max_iterations: int = FK_MAX_ITERATIONS) -> FKSolution:
    """:func:`forward_kinematics_batch` of one configuration: θ (3,) rad, λ (3,) m, initial pose (3,)."""
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    lam = np.asarray(lambdas, dtype=np.float64).reshape(-1)
    x = np.asarray(initial_pose, dtype=np.float64).reshape(-1)
    if th.shape != (3,) or lam.shape != (3,) or x.shape != (3,):
        raise ValueError("forward_kinematics needs theta (3,), lambdas (3,) and initial_pose (3,)")
    fk = forward_kinematics_batch(config, th[None], lam[None], x[None], tol=tol, max_iterations=max_iterations)
    return FKSolution(fk.poses[0], bool(fk.converged[0]), int(fk.iterations[0]), float(fk.residual[0]))


def assemble_waypoints(config, positions, start_pose) -> tuple[np.ndarray, int]:
    """Platform poses of waypoints (T, 6) = (λ [m], θ [rad]), each by Newton from the previous pose.

    Returns (poses (T, 3), count): rows from the first waypoint that does not assemble on are NaN;
    ``count`` waypoints assembled before it (T when all did). The compiled twin is motion_check's kernel.
    """
    q = np.asarray(positions, dtype=np.float64).reshape(-1, 6)
    out = np.full((len(q), 3), np.nan)
    pose = np.asarray(start_pose, dtype=np.float64).reshape(1, 3)
    for k in range(len(q)):
        fk = forward_kinematics_batch(config, q[k:k + 1, 3:], q[k:k + 1, :3], pose)
        if not fk.converged[0]:
            return out, k
        pose = fk.poses
        out[k] = pose[0]
    return out, len(q)
