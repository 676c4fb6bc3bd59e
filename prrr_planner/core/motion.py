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

from .execution.motion_check import MotionCheck, check_motion
from .execution.state import RobotState  # also offered here: `from prrr_planner.core.motion import RobotState`
from .execution.trajectory import JointTrajectory, build_trajectory

END_TOLERANCE = 1e-6          # m and rad: the executed end pose against the path's last pose


@dataclass(frozen=True)
class MotionSettings:
    """How a plan becomes a motion (units: m/s, and samples).

    Attributes
    ----------
    cartesian_speed : platform speed along the path, m/s (rotation counted as L·φ̇).
    reconfiguration_speed : largest prismatic speed while reconfiguring, m/s.
    substeps : samples of the continuous motion checked between consecutive waypoints.
    reconfiguration_budget : wall-clock budget of the reconfiguration search when no straight line
        to the path start is safe, s (see :func:`~prrr_planner.core.execution.reconfiguration.search`).
    seed : seed of the search's numpy Generator (the same seed and a search that ends within the
        budget give the same motion).
    """

    cartesian_speed: float = 0.1
    reconfiguration_speed: float = 0.05
    substeps: int = 4
    reconfiguration_budget: float = 0.05
    seed: int | None = 0

    def __post_init__(self):
        if not (self.cartesian_speed > 0 and self.reconfiguration_speed > 0):
            raise ValueError("MotionSettings: speeds must be > 0 m/s")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"MotionSettings: substeps must be an integer >= 1, got {self.substeps!r}")
        if not (self.reconfiguration_budget > 0 and np.isfinite(self.reconfiguration_budget)):
            raise ValueError("MotionSettings: reconfiguration_budget must be a finite time > 0 s, got "
                             f"{self.reconfiguration_budget!r}")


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
    """

    plan: object
    trajectory: JointTrajectory | None
    check: MotionCheck | None
    success: bool
    message: str


def _end_error(end_pose: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """(position error [m], orientation error [rad]) of an end pose against the goal pose."""
    return (float(np.hypot(*(end_pose[:2] - goal[:2]))),
            float(abs(np.angle(np.exp(1j * (end_pose[2] - goal[2]))))))


def plan_motion(planner, poses, start: RobotState, motion: MotionSettings = MotionSettings()) -> Motion:
    """Plan q_r for ``poses`` (N, 3), then the trajectory from ``start``, then check it as executed.

    The plan is constrained to ``start``'s side of the type-two singularities (``planner.plan(poses,
    start)``): the best q_r this robot can get to.
    """
    return motion_for_plan(planner, planner.plan(poses, start), start, motion)


def motion_for_plan(planner, plan, start: RobotState, motion: MotionSettings = MotionSettings()) -> Motion:
    """The checked motion that executes ``plan`` (from ``planner.plan``) from ``start``.

    Separate from the planning so that a caller with a moving robot can decide the take-over time,
    and with it ``start``, after the plan is known.
    """
    if not plan.success:
        return Motion(plan, None, None, False, plan.message)
    robot, min_dex = planner.robot, planner.settings.min_dexterity
    result = build_trajectory(robot, plan.trajectory_points, plan.lambdas, start_pose=start.pose,
                              start_lambdas=start.joints[:3], start_theta=start.joints[3:],
                              start_velocities=start.velocities, cartesian_speed=motion.cartesian_speed,
                              reconfiguration_speed=motion.reconfiguration_speed, min_dexterity=min_dex,
                              spacing=planner.map.delta, reconfiguration_budget=motion.reconfiguration_budget,
                              rng=motion.seed)
    if not result.success:
        return Motion(plan, None, None, False, result.message)
    traj = result.trajectory
    # The first waypoint must be exactly the state the motion begins from.
    if np.abs(traj.positions[0] - start.joints).max() > 1e-9:
        return Motion(plan, None, None, False, "internal: the trajectory does not begin at the start state")
    check = check_motion(robot, traj, start_pose=start.pose, min_dexterity=min_dex, substeps=motion.substeps)
    if not check.ok:
        return Motion(plan, None, check, False, f"the motion between waypoints is not safe: {check.reason}")
    goal = plan.trajectory_points[-1]
    dxy, dphi = _end_error(check.end_pose, goal)
    if dxy > END_TOLERANCE or dphi > END_TOLERANCE:
        return Motion(plan, None, check, False, f"the motion would end {dxy:.2e} m / {dphi:.2e} rad from the "
                                                "path's last pose")
    return Motion(plan, traj, check, True,
                  f"{len(traj.times)} waypoints over {traj.duration:.3f} s ({result.message}); lowest "
                  f"dexterity along the motion {check.min_dexterity:.4f}")
