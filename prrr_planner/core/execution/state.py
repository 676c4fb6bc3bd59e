"""Where the robot is (or will be) when a motion begins: the state a motion starts from.

Execution produces it (the tracker's state at a take-over time, the simulated robot's state) and the
motion facade consumes it; it lives here so that both sides use one type. ``prrr_planner.core.motion``
re-exports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class RobotState:
    """Where the robot is (or will be) when a motion begins.

    Attributes
    ----------
    pose : (3,) platform pose x, y [m], φ [rad].
    joints : (6,) λ_1..3 [m], θ_1..3 [rad], in ``RobotConfig.joint_names`` order.
    velocities : (6,) joint velocities [m/s, rad/s]; zeros for a robot at rest.
    accelerations : (6,) joint accelerations [m/s², rad/s²]; zeros for a robot at rest.
    running : the trajectory the robot is moving on (None if unknown or at rest), and ``running_t`` the
        time on it, s, at which this state holds: a moving robot then stops along its own path (see
        :func:`~prrr_planner.core.execution.stop.smooth_stop`).
    """

    pose: np.ndarray
    joints: np.ndarray
    velocities: np.ndarray = field(default_factory=lambda: np.zeros(6))
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(6))
    running: object = field(default=None, compare=False, repr=False)
    running_t: float = 0.0

    def __post_init__(self):
        for name, shape in (("pose", (3,)), ("joints", (6,)), ("velocities", (6,)), ("accelerations", (6,))):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != shape or not np.isfinite(value).all():     # the method: np.all's dispatch costs more
                raise ValueError(f"RobotState.{name} must be {shape} finite values; got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def at_rest(cls, robot, pose=None) -> RobotState:
        """The robot at rest at ``pose`` (3,) (default: the config's ``home_pose``) with every λ = 0.

        θ is the inverse kinematics of the pose in the configured working mode; ValueError if the pose is
        unreachable with λ = 0.
        """
        pose = np.asarray(robot.config.home_pose if pose is None else pose, dtype=np.float64).reshape(3)
        ik = robot.inverse_kinematics(pose[None], np.zeros(3))
        if not ik.feasible[0]:
            raise ValueError(f"pose {pose.tolist()} is unreachable with every lambda = 0")
        return cls(pose, np.r_[np.zeros(3), ik.theta[0]])
