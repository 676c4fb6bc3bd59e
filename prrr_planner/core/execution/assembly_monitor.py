"""The platform of a robot moving under a controller, followed by forward kinematics through one assembly.

A controller moves the joints; nothing on the joint side says where the platform is. Newton started
from the pose of the previous reading converges to the assembly the platform is in, as long as the
readings come close enough together (a controller cycle). What cannot be followed is reported, not
hidden: forward kinematics that does not converge (the joints describe no closed linkage), or a change
of sign of det A between two readings (the platform crossed a type-two singularity into another
assembly). The monitor also keeps the lowest dexterity met since :meth:`AssemblyMonitor.reset_figures`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.robot import Robot

FK_FAILED = "forward kinematics failed: the joints no longer close the linkage; pose held at the last one"
CROSSED = "the platform crossed a type-two singularity (det A changed sign): it left its assembly"


@dataclass(frozen=True)
class Followed:
    """One reading followed: the platform pose (3,), its dexterity, and what went wrong ('' if nothing).

    ``pose`` is the last followed pose when forward kinematics failed; ``dexterity`` is then NaN.
    """

    pose: np.ndarray
    dexterity: float
    problem: str = ""


class AssemblyMonitor:
    """Follows the platform of ``robot`` from ``pose`` (3,) at ``joints`` (6,) in robot.yaml's joint order."""

    def __init__(self, robot: Robot, joints, pose):
        self.robot = robot
        self.joints = np.array(joints, dtype=np.float64)
        self.pose = np.array(pose, dtype=np.float64)
        dexterity, self.side = self._dexterity_and_side(self.pose, self.joints)
        self.dexterity = self.min_dexterity = dexterity

    def _dexterity_and_side(self, pose: np.ndarray, joints: np.ndarray) -> tuple[float, float]:
        st = self.robot.state(pose[None], joints[:3])
        f, det = self.robot.dexterity_and_det_from_state(st)
        return float(f[0]), float(np.sign(det[0]))

    def follow(self, joints) -> Followed:
        """The platform at ``joints`` (6,): λ_1..3 [m], θ_1..3 [rad], by Newton from the last pose."""
        joints = np.asarray(joints, dtype=np.float64)
        fk = self.robot.forward_kinematics(joints[3:], joints[:3], self.pose)
        if not fk.converged:
            return Followed(self.pose.copy(), float("nan"), FK_FAILED)
        dexterity, side = self._dexterity_and_side(fk.pose, joints)
        crossed = side != self.side
        self.joints, self.pose, self.side, self.dexterity = joints.copy(), fk.pose, side, dexterity
        self.min_dexterity = min(self.min_dexterity, dexterity)
        return Followed(fk.pose.copy(), dexterity, CROSSED if crossed else "")

    def reset_figures(self) -> None:
        """Start a new execution's figures: the lowest dexterity met restarts at the current pose."""
        self.min_dexterity = self.dexterity
