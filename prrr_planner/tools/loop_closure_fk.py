"""Platform poses from joint positions by Newton's method on the loop closures, written apart from the core.

A check of what the robot did must not share the kinematics it checks: this solves |P_i(pose) - M_i(q)| =
l_i2 for the pose (x, y, φ) with a central-difference Jacobian, from a start pose the caller knows to be
near (the pose the robot should be at). Only the robot's geometry is read from its
:class:`~prrr_planner.core.kinematics.config.RobotConfig` (data, not code). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ITERATIONS = 30
STEP = 1e-7                  # central-difference step for the Jacobian (m, rad)
ASSEMBLED = 1e-10            # m: largest loop-closure residual of a pose that assembles


@dataclass(frozen=True)
class Geometry:
    """The 3(P)RRR's geometry, joints in the order rails 1-3, then revolute joints 1-3.

    Attributes
    ----------
    base_joints : (3, 2) rail origins G_i⁰, m.
    rail_directions : (3, 2) unit rail directions u_i.
    link1, link2 : (3,) link lengths l_i1, l_i2, m.
    platform_joints : (3, 2) platform joints p_i in the platform frame, m.
    joint_names : the six joint names in that order (RobotConfig.joint_names).
    """

    base_joints: np.ndarray
    rail_directions: np.ndarray
    link1: np.ndarray
    link2: np.ndarray
    platform_joints: np.ndarray
    joint_names: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, cfg) -> Geometry:
        """The geometry of a :class:`~prrr_planner.core.kinematics.config.RobotConfig`."""
        angles = np.asarray(cfg.rail_angles, dtype=float)
        return cls(np.asarray(cfg.base_joints, float), np.column_stack([np.cos(angles), np.sin(angles)]),
                   np.asarray(cfg.link1, float), np.asarray(cfg.link2, float),
                   np.asarray(cfg.platform_joints, float), tuple(cfg.joint_names))


def closure(geometry: Geometry, q: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Loop-closure residuals (3,) |P_i - M_i| - l_i2, m, of ``pose`` (3,) for joints ``q`` (6,)."""
    g = geometry.base_joints + q[:3, None] * geometry.rail_directions
    m = g + geometry.link1[:, None] * np.column_stack([np.cos(q[3:]), np.sin(q[3:])])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    p = pose[:2] + geometry.platform_joints @ np.array([[c, s], [-s, c]])
    return np.linalg.norm(p - m, axis=1) - geometry.link2


def platform_pose(geometry: Geometry, q, start_pose) -> np.ndarray | None:
    """The platform pose (3,) (m, m, rad) for joints ``q`` (6,), by Newton from ``start_pose``; None if it fails.

    Fails (None) when the iteration does not reach a pose that assembles within :data:`ASSEMBLED`, or
    meets a singular Jacobian.
    """
    q = np.asarray(q, dtype=float)
    x = np.array(start_pose, dtype=float)
    for _ in range(ITERATIONS):
        r = closure(geometry, q, x)
        if np.abs(r).max() < ASSEMBLED:
            return x
        J = np.column_stack([(closure(geometry, q, x + STEP * e) - closure(geometry, q, x - STEP * e)) / (2 * STEP)
                             for e in np.eye(3)])
        try:
            x = x - np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(x)):
            return None
    return x if np.abs(closure(geometry, q, x)).max() < ASSEMBLED else None
