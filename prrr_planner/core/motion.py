"""From a path and the robot's state to a motion the robot can execute: plan, trajectory, check.

:func:`plan_motion` is what :meth:`RedundancyPlanner.plan_motion` runs, the one place where "ok"
is decided: a motion is returned as successful only if the plan is safe on every trajectory point,
the trajectory from ``start`` exists, and the continuous motion (the controller's interpolation
between waypoints, checked by :func:`~prrr_planner.core.execution.motion_check.check_motion`) keeps the
dexterity at least ``min_dexterity``, every joint within its limits, and ends at the path's last
pose within ``END_TOLERANCE`` (m and rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .execution.limit_check import limits_exceeded
from .execution.motion_check import MotionCheck, check_motion
from .execution.reconfiguration import Reconfiguration
from .execution.settings import MotionSettings
from .execution.state import RobotState  # also offered here: `from prrr_planner.core.motion import RobotState`
from .execution.trajectory import JointTrajectory, build_trajectory
from .kinematics.angles import wrap_angle

END_TOLERANCE = 1e-6          # m and rad: the executed end pose against the path's last pose


@dataclass(frozen=True)
class Motion:
    """Result of :func:`plan_motion`.

    Attributes
    ----------
    plan : the :class:`~prrr_planner.core.planner.Plan` (q_r and its figures).
    trajectory : the joint trajectory from ``start`` (None unless success).
    check : the check of the continuous motion (None if no trajectory was built).
    success : safe to execute: the invariant above holds.
    message : a one-line summary, or why the motion is refused.
    reconfiguration : how the robot gets to the path start (method, search time), None if not searched.
    """

    plan: object
    trajectory: JointTrajectory | None
    check: MotionCheck | None
    success: bool
    message: str
    reconfiguration: Reconfiguration | None = None


def _end_error(end_pose: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """(position error [m], orientation error [rad]) of an end pose against the goal pose."""
    return (float(np.hypot(*(end_pose[:2] - goal[:2]))),
            float(abs(wrap_angle(end_pose[2] - goal[2]))))


def plan_motion(planner, poses, start: RobotState, motion: MotionSettings | None = None) -> Motion:
    """Plan q_r for ``poses`` (N, 3), then the trajectory from ``start``, then check it as executed.

    The plan is constrained to ``start``'s side of the type-two singularities (``planner.plan(poses,
    start)``): the best q_r this robot can get to.
    """
    return motion_for_plan(planner, planner.plan(poses, start), start, MotionSettings() if motion is None else motion)


def motion_for_plan(planner, plan, start: RobotState, motion: MotionSettings | None = None) -> Motion:
    """The checked motion that executes ``plan`` (from ``planner.plan``) from ``start``.

    Separate from the planning so that a caller with a moving robot can decide the take-over time,
    and with it ``start``, after the plan is known.
    """
    motion = MotionSettings() if motion is None else motion
    if not plan.success:
        return Motion(plan, None, None, False, plan.message)
    robot, min_dex, compiled = planner.robot, planner.settings.min_dexterity, planner.compiled
    limits = motion.joint_limits if motion.joint_limits is not None else robot.config.motion_limits
    if limits is None:
        return Motion(plan, None, None, False, "no joint limits: add joint_limits (max_velocity, max_acceleration "
                                               "per joint) to robot.yaml or the planner's parameters")
    result = build_trajectory(robot, plan, start, motion, limits=limits, min_dexterity=min_dex,
                              spacing=planner.map.delta, compiled=compiled,
                              stroke_margin=planner.settings.stroke_margin)
    reconf = result.reconfiguration
    if not result.success:
        return Motion(plan, None, None, False, result.message, reconf)
    traj = result.trajectory
    # The first waypoint must be exactly the state the motion begins from.
    if np.abs(traj.positions[0] - start.joints).max() > 1e-9:
        return Motion(plan, None, None, False, "internal: the trajectory does not begin at the start state", reconf)
    check = check_motion(robot, traj, start_pose=start.pose, min_dexterity=min_dex, substeps=motion.substeps,
                         compiled=compiled)
    if not check.ok:
        return Motion(plan, None, check, False, f"the motion between waypoints is not safe: {check.reason}", reconf)
    beyond = limits_exceeded(traj, limits, compiled)
    if beyond:
        return Motion(plan, None, check, False, f"the motion exceeds a joint limit: {beyond}", reconf)
    goal = plan.trajectory_points[-1]
    dxy, dphi = _end_error(check.end_pose, goal)
    if dxy > END_TOLERANCE or dphi > END_TOLERANCE:
        return Motion(plan, None, check, False, f"the motion would end {dxy:.2e} m / {dphi:.2e} rad from the "
                                                "path's last pose", reconf)
    return Motion(plan, traj, check, True,
                  f"{len(traj.times)} waypoints over {traj.duration:.3f} s ({result.message}); lowest "
                  f"dexterity along the motion {check.min_dexterity:.4f}", reconf)
