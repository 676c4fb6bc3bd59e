"""How a plan becomes a motion: the settings of the trajectory build and of the motion check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.limits import JointLimits


@dataclass(frozen=True)
class MotionSettings:
    """How a plan becomes a motion (units: m/s, and samples).

    Attributes
    ----------
    cartesian_speed : largest platform speed, m/s (rotation counted as L·φ̇); the joints' limits may
        make the motion slower.
    reconfiguration_speed : largest prismatic speed while reconfiguring, m/s (below the rails' own limit).
    substeps : samples of the continuous motion checked between consecutive waypoints.
    reconfiguration_budget : wall-clock budget of the reconfiguration search when no straight line
        to the path start is safe, s, per turn direction (the long way round is searched only when the
        short way found nothing; see :func:`~prrr_planner.core.execution.reconfiguration.search`).
    seed : seed of the search's numpy Generator (the same seed and a search that ends within the
        budget give the same motion).
    joint_limits : velocity, acceleration and jerk limits of the joints; None for the robot's own
        (robot.yaml ``joint_limits``). Without limits no motion is timed.
    """

    cartesian_speed: float = 0.1
    reconfiguration_speed: float = 0.05
    substeps: int = 4
    reconfiguration_budget: float = 0.05
    seed: int | None = 0
    joint_limits: JointLimits | None = None

    def __post_init__(self):
        problems = []
        for name in ("cartesian_speed", "reconfiguration_speed"):
            if not (getattr(self, name) > 0 and np.isfinite(getattr(self, name))):
                problems.append(f"{name} must be a finite speed > 0 m/s, got {getattr(self, name)!r}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            problems.append(f"substeps must be an integer >= 1, got {self.substeps!r}")
        if not (self.reconfiguration_budget > 0 and np.isfinite(self.reconfiguration_budget)):
            problems.append(f"reconfiguration_budget must be a finite time > 0 s, got {self.reconfiguration_budget!r}")
        if problems:
            raise ValueError("; ".join(problems))
