"""The joints of a motion's waypoints: λ and θ by IK, θ continuous from the robot's state, within the limits.

What ``trajectory.build_trajectory`` times: the numpy reference here, its compiled twin (one call) in
:mod:`.waypoints_compiled`.
"""

from __future__ import annotations

import numpy as np

from .. import jit
from ..kinematics.angles import wrap_angle
from ..kinematics.geometry import kernel_geometry
from ..kinematics.robot import Robot
from . import waypoints_compiled as wc


def waypoint_positions(robot: Robot, poses: np.ndarray, lams: np.ndarray, rest_joints: np.ndarray,
                       compiled) -> tuple[np.ndarray | None, str]:
    """The waypoints' joints (N, 6): λ, then θ by IK made continuous from ``rest_joints``; or why there are none.

    ``poses`` (N, 3) x, y [m], φ [rad] and ``lams`` (N, 3) m of the waypoints; the first row of the
    result is ``rest_joints`` (6,) itself (the robot's own state, exactly). Compiled: one call of
    :func:`.waypoints_compiled.waypoint_positions` (bitwise the numpy steps below).
    """
    if jit.use_compiled(compiled):
        c = np.ascontiguousarray
        lower, upper = robot.config.joint_limits()
        positions, code, i, off = wc.waypoint_positions(c(poses, dtype=np.float64), c(lams, dtype=np.float64),
                                                        kernel_geometry(robot), c(rest_joints, dtype=np.float64),
                                                        lower, upper)
        if code == wc.OK:
            return positions, ""
        if code == wc.UNREACHABLE:
            return None, _unreachable(poses, i)
        if code == wc.OFF_START:
            return None, _off_start(off)
        return None, _outside_limits(robot, positions)         # wc.OUTSIDE
    theta, ok = _waypoint_joints(robot, poses, lams)
    if not ok.all():
        return None, _unreachable(poses, int(np.argmax(~ok)))
    positions = np.hstack([lams, _unwrap_from(theta, rest_joints[3:])])
    off = np.abs(positions[0] - rest_joints).max()
    if off > wc.START_TOLERANCE:
        return None, _off_start(off)
    positions[0] = rest_joints
    problem = _outside_limits(robot, positions)
    return (None, problem) if problem else (positions, "")


def _unreachable(poses: np.ndarray, i: int) -> str:
    return f"waypoint {i} at ({poses[i, 0]:.3f}, {poses[i, 1]:.3f}) m is unreachable"


def _off_start(off: float) -> str:
    return f"the start pose does not match the start joints (off by {off:.3g}); the robot state is inconsistent"


def _unwrap_from(theta: np.ndarray, start: np.ndarray) -> np.ndarray:
    """θ (T, 3) made continuous along the rows, with its first row the closest to ``start``."""
    first = start + wrap_angle(theta[0] - start)
    p = np.vstack([first, theta])
    if np.all(np.abs(np.diff(p, axis=0)) < np.pi):     # np.unwrap's result where no step needs a correction
        return p[1:] + 0.0
    return np.unwrap(p, axis=0)[1:]


def _waypoint_joints(robot: Robot, poses: np.ndarray, lams: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """θ (N, 3) of the waypoints (NaN where unreachable) and whether each is reachable (N,), by IK (numpy)."""
    ik = robot.ik_from_state(robot.state(poses, lams))
    return ik.theta, ik.feasible


def _outside_limits(robot: Robot, positions: np.ndarray) -> str:
    lower, upper = robot.config.joint_limits()
    outside = (positions < lower) | (positions > upper)
    if not outside.any():
        return ""
    i, j = np.argwhere(outside)[0]
    return (f"waypoint {i}: {robot.config.joint_names[j]} = {positions[i, j]:.4f} would leave its limits "
            f"[{lower[j]:.4f}, {upper[j]:.4f}]")
