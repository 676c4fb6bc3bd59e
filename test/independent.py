"""Kinematics written for the tests, independent of the package's: what a user's own check would do."""

from __future__ import annotations

import numpy as np


def newton(fun, x, iterations: int = 12, h: float = 1e-7):
    """Newton's method with a central-difference Jacobian (no analytic derivative shared with the package)."""
    x = np.array(x, dtype=float)
    for _ in range(iterations):
        J = np.column_stack([(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(3)])
        x = x - np.linalg.solve(J, fun(x))
    return x


def independent_fk(cfg, q: np.ndarray, start_pose) -> np.ndarray:
    """Platform poses (n, 3) for joints q (n, 6), continued from ``start_pose``: |P_i - M_i| = l_i2."""
    g = cfg.base_joints[None] + q[:, :3, None] * cfg.rail_directions[None]
    m = g + cfg.link1[None, :, None] * np.stack([np.cos(q[:, 3:]), np.sin(q[:, 3:])], axis=-1)
    out, x = np.empty((len(q), 3)), np.asarray(start_pose, float)
    for k in range(len(q)):
        def closure(pose, mk=m[k]):
            c, s = np.cos(pose[2]), np.sin(pose[2])
            p = pose[:2] + cfg.platform_joints @ np.array([[c, s], [-s, c]])
            return np.linalg.norm(p - mk, axis=1) - cfg.link2
        x = newton(closure, x)
        assert np.abs(closure(x)).max() < 1e-11, f"sample {k} does not assemble"
        out[k] = x
    return out


def independent_dexterity(cfg, pose, q) -> float:
    """1/κ(J_h) from A and B of the loop closure built here, J_h = diag(1, 1, L) A⁻¹ B."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rp = cfg.platform_joints @ np.array([[c, s], [-s, c]])
    g = cfg.base_joints + q[:3, None] * cfg.rail_directions
    m = g + cfg.link1[:, None] * np.column_stack([np.cos(q[3:]), np.sin(q[3:])])
    e = pose[:2] + rp - m
    A = np.column_stack([e, rp[:, 0] * e[:, 1] - rp[:, 1] * e[:, 0]])
    mg = m - g
    B = np.diag(mg[:, 0] * e[:, 1] - mg[:, 1] * e[:, 0])
    J = np.diag([1.0, 1.0, cfg.characteristic_length]) @ np.linalg.solve(A, B)
    return 1.0 / np.linalg.cond(J)
