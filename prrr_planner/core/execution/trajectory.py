"""Joint trajectories for a plan: a reconfiguration segment, then the path at a Cartesian speed.

The redundant actuators move to q_r while the platform goes from where it is to the path's first
pose (the paper's selective discrete strategy: λ is locked during the path). The reconfiguration is
checked for reachability, the side of the type-two singularities and minimum dexterity at every
sample; three straight orders of motion are tried (together, actuators first, platform first), then
a search (core/execution/reconfiguration.py) within a time budget. Joint order is
(λ_1, λ_2, λ_3, θ_1, θ_2, θ_3), the order of ``RobotConfig.joint_names``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicHermiteSpline, make_interp_spline

from ..kinematics.robot import Robot
from .reconfiguration import Reconfiguration, search
from .settings import MotionSettings

_MIN_SEGMENT_S = 0.1          # shortest reconfiguration, s


@dataclass(frozen=True)
class JointSample:
    """Joint state of a trajectory at some times.

    Attributes
    ----------
    positions, velocities : (n, 6) λ in m and m/s, θ in rad and rad/s.
    segment : (n,) int, index i of the waypoints i, i + 1 being interpolated (clipped to the ends).
    """

    positions: np.ndarray
    velocities: np.ndarray
    segment: np.ndarray


@dataclass(frozen=True)
class JointTrajectory:
    """Waypoints of all six actuators and how they are interpolated in time.

    Attributes
    ----------
    times : (T,) time from start, s, strictly increasing, times[0] = 0.
    positions : (T, 6) λ_1..3 in m, θ_1..3 in rad (θ continuous, not wrapped).
    velocities : (T, 6) m/s and rad/s, or None: then the waypoints are joined by straight lines
        (joint_trajectory_controller's rule for trajectories without velocities).
    poses : (T, 3) platform pose at each waypoint (x, y, φ), or None where unknown (a received one).
    reconfiguration_points : number of leading waypoints that belong to the reconfiguration.
    min_dexterity : lowest dexterity over all waypoints (NaN where unknown).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    poses: np.ndarray | None = None
    reconfiguration_points: int = 0
    min_dexterity: float = float("nan")

    @cached_property
    def _spline(self):
        if len(self.times) < 2:
            return None
        if self.velocities is None:
            return make_interp_spline(self.times, self.positions, k=1, axis=0)
        return CubicHermiteSpline(self.times, self.positions, self.velocities, axis=0)

    @property
    def duration(self) -> float:
        """Time of the last waypoint, s."""
        return float(self.times[-1])

    def sample(self, t) -> JointSample:
        """Positions and velocities at times ``t`` (scalar or (n,)), s from the start.

        Cubic Hermite through positions and velocities (scipy's CubicHermiteSpline), or straight
        lines without velocities. Before the start it holds the first waypoint, after the end the
        last one, at rest.
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        segment = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, max(len(self.times) - 2, 0))
        if self._spline is None:
            n = len(t)
            return JointSample(np.repeat(self.positions[:1], n, axis=0), np.zeros((n, 6)), segment)
        tc = np.clip(t, self.times[0], self.times[-1])
        pos = self._spline(tc)
        vel = self._spline(tc, 1)
        # A joint at rest at both ends of a segment stays exactly put (the spline would add rounding,
        # e.g. a locked actuator at its stroke end would drift past it by 1e-17 m).
        p0, p1 = self.positions[segment], self.positions[segment + 1]
        still = p0 == p1
        if self.velocities is not None:
            still &= (self.velocities[segment] == 0) & (self.velocities[segment + 1] == 0)
        pos = np.where(still, p0, pos)
        vel = np.where(still, 0.0, vel)
        outside = (t < self.times[0]) | (t >= self.times[-1])
        pos[t >= self.times[-1]] = self.positions[-1]
        vel[outside] = 0.0
        return JointSample(pos, vel, segment)


@dataclass(frozen=True)
class TrajectoryResult:
    """A trajectory, or why there is none, and the reconfiguration it begins with (None if not searched)."""

    trajectory: JointTrajectory | None
    message: str
    reconfiguration: Reconfiguration | None = None

    @property
    def success(self) -> bool:
        return self.trajectory is not None


def _unwrap_from(theta: np.ndarray, start: np.ndarray) -> np.ndarray:
    """θ (T, 3) made continuous along the rows, with its first row the closest to ``start``."""
    first = start + np.angle(np.exp(1j * (theta[0] - start)))
    return np.unwrap(np.vstack([first, theta]), axis=0)[1:]


def _timing(poses: np.ndarray, lambdas: np.ndarray, cartesian_speed: float, reconfiguration_speed: float,
            length: float) -> np.ndarray:
    """Waypoint times from platform motion (at the Cartesian speed, rotation scaled by L) and actuator motion."""
    dpose = np.diff(poses, axis=0)
    cart = np.sqrt(dpose[:, 0] ** 2 + dpose[:, 1] ** 2 + (length * dpose[:, 2]) ** 2) / cartesian_speed
    act = np.abs(np.diff(lambdas, axis=0)).max(axis=1) / reconfiguration_speed
    return np.r_[0.0, np.cumsum(np.maximum(cart, act))]


def _velocities(times: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Finite-difference velocities of one segment, at rest at both of its ends."""
    v = np.gradient(positions, times, axis=0) if len(times) > 2 else np.zeros_like(positions)
    if len(times) > 2:
        # A joint that does not move on either side of a waypoint has velocity exactly 0 there
        # (the non-uniform gradient leaves rounding, which would drift a locked actuator).
        still = np.diff(positions, axis=0) == 0
        v[1:-1][still[:-1] & still[1:]] = 0.0
    if len(v):
        v[0] = v[-1] = 0.0
    return v


def build_trajectory(robot: Robot, plan, start, settings: MotionSettings, *, min_dexterity: float,
                     spacing: float = 0.005, compiled: bool | None = None) -> TrajectoryResult:
    """Reconfiguration + path, all six joints, for a plan from the robot's state at the start.

    Parameters
    ----------
    robot : the robot.
    plan : the plan (:class:`~prrr_planner.core.planner.Plan`): ``trajectory_points`` (M, 3) and the
        planned ``lambdas`` (3,), m.
    start : where the robot is when the trajectory begins (:class:`~prrr_planner.core.motion.RobotState`:
        ``pose`` (3,), ``joints`` (6,), ``velocities`` (6,)). The trajectory starts with its velocities,
        so the take-over of a moving robot is smooth; the interpolation is checked afterwards
        (see :mod:`~prrr_planner.core.execution.motion_check`).
    settings : speeds, and the budget and seed of the reconfiguration search.
    min_dexterity : lowest dexterity the reconfiguration may pass.
    spacing : largest step between reconfiguration samples, m.
    compiled : check the reconfiguration's edges with the compiled kernel (None: when numba is available).
    """
    path_poses = np.asarray(plan.trajectory_points, float)
    lam = np.asarray(plan.lambdas, float)
    start_lambdas, start_theta = start.joints[:3], start.joints[3:]
    reconf = search(robot, start.pose, start_lambdas, path_poses[0], lam, spacing=spacing,
                    min_dexterity=min_dexterity, time_budget=settings.reconfiguration_budget, rng=settings.seed,
                    **({} if compiled is None else {"compiled": compiled}))
    r_poses, r_lams, how = reconf.poses, reconf.lambdas, reconf.message
    if len(r_poses) == 0:
        return TrajectoryResult(None, how, reconf)
    poses = np.vstack([r_poses, path_poses[1:]])
    lams = np.vstack([r_lams, np.broadcast_to(lam, (len(path_poses) - 1, 3))])
    state = robot.state(poses, lams)
    theta, ok = robot.ik_from_state(state)
    if not ok.all():
        i = int(np.argmax(~ok))
        return TrajectoryResult(None, f"waypoint {i} at ({poses[i, 0]:.3f}, {poses[i, 1]:.3f}) m is unreachable",
                                reconf)
    theta = _unwrap_from(theta, np.asarray(start_theta, float))
    L = robot.config.characteristic_length
    times = _timing(poses, lams, settings.cartesian_speed, settings.reconfiguration_speed, L)
    # The reconfiguration takes at least _MIN_SEGMENT_S, so a tiny correction is not a jerk.
    k = len(r_poses) - 1
    reconfigure_s = times[k]
    if 0 < reconfigure_s < _MIN_SEGMENT_S:
        times[: k + 1] *= _MIN_SEGMENT_S / reconfigure_s
        times[k + 1:] += _MIN_SEGMENT_S - reconfigure_s
    keep = np.r_[True, np.diff(times) > 0]            # drop samples that do not move at all
    times, poses, lams, theta = times[keep], poses[keep], lams[keep], theta[keep]
    positions = np.hstack([lams, theta])
    # The first waypoint is the robot's own state, exactly (the controller compares them).
    start_joints = np.asarray(start.joints, float)
    off = np.abs(positions[0] - start_joints).max()
    if off > 1e-6:
        return TrajectoryResult(None, f"the start pose does not match the start joints (off by {off:.3g}); "
                                      "the robot state is inconsistent", reconf)
    positions[0] = start_joints
    lower, upper = robot.config.joint_limits()
    outside = (positions < lower) | (positions > upper)
    if outside.any():
        i, j = np.argwhere(outside)[0]
        return TrajectoryResult(None, f"waypoint {i}: {robot.config.joint_names[j]} = {positions[i, j]:.4f} would "
                                      f"leave its limits [{lower[j]:.4f}, {upper[j]:.4f}]", reconf)
    n_reconf = int(keep[: k + 1].sum())
    velocities = np.vstack([_velocities(times[:n_reconf], positions[:n_reconf]),
                            _velocities(times[n_reconf - 1:], positions[n_reconf - 1:])[1:]])
    velocities[0] = np.asarray(start.velocities, dtype=np.float64)
    dex = robot.dexterity_from_state(state)[keep]
    # The actuators lock at q_r before the path starts: the robot is at rest at the junction.
    return TrajectoryResult(JointTrajectory(times, positions, velocities, poses, n_reconf, float(dex.min())),
                            f"reconfiguration ({how}) then the path", reconf)
