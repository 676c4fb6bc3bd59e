"""Joint trajectories for a plan: a reconfiguration segment, then the path at a Cartesian speed.

The redundant actuators move to q_r while the platform goes from where it is to the path's first
pose (the paper's selective discrete strategy: λ is locked during the path). The reconfiguration is
checked for reachability, the side of the type-two singularities and minimum dexterity at every
sample; three straight orders of motion are tried (together, actuators first, platform first), then
a search (core/execution/reconfiguration.py) within a time budget, turning the short way, then the same
turning the long way round. With numba the timing of both parts is one compiled call
(:mod:`.timed_motion_compiled`), the numpy form below its reference. Joint order is
(λ_1, λ_2, λ_3, θ_1, θ_2, θ_3), the order of ``RobotConfig.joint_names``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicHermiteSpline, make_interp_spline

from .. import jit
from ..kinematics.limits import JointLimits
from ..kinematics.robot import Robot
from .reconfiguration import Reconfiguration, search
from .settings import MotionSettings
from .stop import smooth_stop
from .timing import path_parameter, path_speed_limit, quintic_coefficients, time_optimal
from .waypoints import waypoint_positions

CORNER_COS = np.cos(np.deg2rad(20.0))   # a turn sharper than this between two steps is a corner


@dataclass(frozen=True)
class JointSample:
    """Joint state of a trajectory at some times.

    Attributes
    ----------
    positions, velocities : (n, 6) λ in m and m/s, θ in rad and rad/s.
    segment : (n,) int, index i of the waypoints i, i + 1 being interpolated (clipped to the ends).
    accelerations : (n, 6) m/s² and rad/s² (the spline's second derivative; 0 for straight lines).
    """

    positions: np.ndarray
    velocities: np.ndarray
    segment: np.ndarray
    accelerations: np.ndarray | None = None


class QuinticSpline:
    """The piecewise quintic through positions, velocities and accelerations at the knots (C2).

    Evaluated like scipy's splines: ``spline(t, nu)`` is the ``nu``-th derivative (0, 1, 2) at times
    ``t`` (n,), shape (n, joints); times outside the knots take the nearest segment's polynomial.
    """

    def __init__(self, times, positions, velocities, accelerations):
        self.times = np.asarray(times, dtype=np.float64)
        T = np.diff(self.times)[:, None]
        p, v, a = (np.asarray(x, dtype=np.float64) for x in (positions, velocities, accelerations))
        V0, A0, b3, b4, b5 = quintic_coefficients(T, p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:])
        self._p0, self._T = p[:-1], T
        self._c = (V0, 0.5 * A0, b3, b4, b5)             # P(τ) = p0 + Σ c_k τ^(k+1), τ = (t - t_i) / T

    def __call__(self, t, nu: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        T = self._T[i]
        tau = (t - self.times[i])[:, None] / T
        c1, c2, c3, c4, c5 = (c[i] for c in self._c)
        if nu == 0:
            return self._p0[i] + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
        if nu == 1:
            return (c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))) / T
        return (2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))) / (T * T)


@dataclass(frozen=True)
class JointTrajectory:
    """Waypoints of all six actuators and how they are interpolated in time.

    Attributes
    ----------
    times : (T,) time from start, s, strictly increasing, times[0] = 0.
    positions : (T, 6) λ_1..3 in m, θ_1..3 in rad (θ continuous, not wrapped).
    velocities : (T, 6) m/s and rad/s, or None: then the waypoints are joined by straight lines
        (joint_trajectory_controller's rule for trajectories without velocities).
    accelerations : (T, 6) m/s² and rad/s², or None. With velocities and accelerations each segment is
        the quintic through both ends (the controller's rule then); with velocities only, the cubic.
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
    accelerations: np.ndarray | None = None

    @cached_property
    def _spline(self):
        if len(self.times) < 2:
            return None
        if self.velocities is not None and self.accelerations is not None:
            return QuinticSpline(self.times, self.positions, self.velocities, self.accelerations)
        if self.velocities is None:
            return make_interp_spline(self.times, self.positions, k=1, axis=0)
        return CubicHermiteSpline(self.times, self.positions, self.velocities, axis=0)

    @property
    def duration(self) -> float:
        """Time of the last waypoint, s."""
        return float(self.times[-1])

    def sample(self, t) -> JointSample:
        """Positions and velocities at times ``t`` (scalar or (n,)), s from the start.

        The quintic through positions, velocities and accelerations (:class:`QuinticSpline`), the cubic
        Hermite through positions and velocities (scipy's CubicHermiteSpline), or straight lines
        without velocities: the controller's rules. Before the start it holds the first waypoint,
        after the end the last one, at rest.
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        segment = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, max(len(self.times) - 2, 0))
        if self._spline is None:
            n = len(t)
            return JointSample(np.repeat(self.positions[:1], n, axis=0), np.zeros((n, 6)), segment, np.zeros((n, 6)))
        tc = np.clip(t, self.times[0], self.times[-1])
        pos = self._spline(tc)
        vel = self._spline(tc, 1)
        acc = self._spline(tc, 2)
        # A joint at rest at both ends of a segment stays exactly put (the spline would add rounding,
        # e.g. a locked actuator at its stroke end would drift past it by 1e-17 m).
        p0, p1 = self.positions[segment], self.positions[segment + 1]
        still = p0 == p1
        if self.velocities is not None:
            still &= (self.velocities[segment] == 0) & (self.velocities[segment + 1] == 0)
        if self.accelerations is not None:
            still &= (self.accelerations[segment] == 0) & (self.accelerations[segment + 1] == 0)
        pos = np.where(still, p0, pos)
        vel = np.where(still, 0.0, vel)
        acc = np.where(still, 0.0, acc)
        outside = (t < self.times[0]) | (t >= self.times[-1])
        pos[t >= self.times[-1]] = self.positions[-1]
        vel[outside] = 0.0
        acc[outside] = 0.0
        return JointSample(pos, vel, segment, acc)


@dataclass(frozen=True)
class TrajectoryResult:
    """A trajectory, or why there is none, and the reconfiguration it begins with (None if not searched)."""

    trajectory: JointTrajectory | None
    message: str
    reconfiguration: Reconfiguration | None = None

    @property
    def success(self) -> bool:
        return self.trajectory is not None


def pieces_at_corners(c: np.ndarray, corner: float = CORNER_COS) -> list[slice]:
    """Index ranges of ``c`` (N, d) between corners, each piece sharing its end with the next.

    A corner is a sample where consecutive steps turn by more than ``arccos(corner)``: a spline through
    it would overshoot (a locked actuator past its stroke end, the platform off the path), so the
    robot comes to rest there instead. Samples that do not move are dropped first by the caller.
    """
    steps = np.diff(c, axis=0)
    norm = np.linalg.norm(steps, axis=1)
    cos = (steps[:-1] * steps[1:]).sum(axis=1) / np.maximum(norm[:-1] * norm[1:], 1e-300)
    cuts = np.flatnonzero(cos < corner) + 1
    ends = np.r_[0, cuts, len(c) - 1]
    return [slice(int(i), int(j) + 1) for i, j in zip(ends[:-1], ends[1:]) if j > i]


def _capped(limits: JointLimits, prismatic_speed: float) -> JointLimits:
    """``limits`` with the rails' velocity limit at most ``prismatic_speed`` m/s."""
    vmax = limits.max_velocity.copy()
    vmax[:3] = np.minimum(vmax[:3], prismatic_speed)
    vmax.setflags(write=False)
    has = limits.has_velocity_limits | np.r_[True, True, True, False, False, False]
    has.setflags(write=False)
    return dataclasses.replace(limits, max_velocity=vmax, has_velocity_limits=has)


def timed_pieces(q: np.ndarray, c: np.ndarray, limits: JointLimits, cartesian_speed: float, length: float,
                 compiled: bool | None) -> tuple[np.ndarray, ...]:
    """Time the joint path ``q`` (N, 6) piece by piece (rest at every corner of ``c``), fastest within limits.

    ``c`` (N, d) is the motion in (x, y, L·φ[, λ]) used to find corners; the platform's speed stays
    within ``cartesian_speed`` m/s at the waypoints. Returns (times (M,), positions, velocities,
    accelerations (M, 6), source (M,): the index in ``q`` of each waypoint, -1 for one the timing inserted).
    """
    out = []
    offset = 0.0
    for piece in pieces_at_corners(c):
        qp = q[piece]
        s = path_parameter(qp)
        cart = np.sqrt((np.diff(c[piece][:, :3], axis=0) ** 2).sum(axis=1))
        timing = time_optimal(qp, limits, s=s, max_path_speed=path_speed_limit(s, cart, cartesian_speed),
                              compiled=compiled)
        source = np.where(timing.source >= 0, timing.source + piece.start, -1)
        first = 0 if not out else 1                     # the piece's first waypoint is the last one's end
        out.append((timing.times[first:] + offset, timing.positions[first:], timing.velocities[first:],
                    timing.accelerations[first:], source[first:]))
        offset += timing.duration
    return tuple(np.concatenate(parts) for parts in zip(*out))


def waypoint_poses(robot: Robot, positions: np.ndarray, source: np.ndarray, poses: np.ndarray,
                   compiled: bool | None = None) -> np.ndarray:
    """Platform poses (M, 3) of timed waypoints: the known pose where ``source`` >= 0, else by FK.

    An inserted waypoint lies on the joint spline between two known ones; Newton from the pose of the
    waypoint before it finds its pose on the same assembly (compiled: each run of inserted waypoints from
    the known one before it; numpy: one batch from the known one before each). NaN where that does not
    converge.
    """
    out = np.full((len(positions), 3), np.nan)
    known = source >= 0
    out[known] = poses[source[known]]
    missing = np.flatnonzero(~known)
    if not len(missing):
        return out
    if jit.use_compiled(compiled):
        from ..kinematics.geometry import kernel_geometry
        from .timed_motion_compiled import inserted_poses
        inserted_poses(np.ascontiguousarray(positions, dtype=np.float64), out, missing,
                       np.ascontiguousarray(poses[0], dtype=np.float64), kernel_geometry(robot))
        return out
    before = np.maximum.accumulate(np.where(known, np.arange(len(known)), 0))[missing]
    guess = np.where(known[before][:, None], out[before], poses[0])
    fk = robot.forward_kinematics_batch(positions[missing, 3:], positions[missing, :3], guess)
    out[missing] = np.where(fk.converged[:, None], fk.poses, np.nan)
    return out


def build_trajectory(robot: Robot, plan, start, settings: MotionSettings, *, limits: JointLimits,
                     min_dexterity: float, spacing: float = 0.005, compiled: bool | None = None,
                     stroke_margin: float = 0.0) -> TrajectoryResult:
    """Stop (if moving), reconfiguration, path: all six joints, timed as fast as ``limits`` allow.

    Parameters
    ----------
    robot : the robot.
    plan : the plan (:class:`~prrr_planner.core.planner.Plan`): ``trajectory_points`` (M, 3) and the
        planned ``lambdas`` (3,), m.
    start : where the robot is when the trajectory begins (:class:`~prrr_planner.core.motion.RobotState`:
        ``pose`` (3,), ``joints``, ``velocities``, ``accelerations`` (6,)). A moving robot first comes to
        rest smoothly (:func:`~prrr_planner.core.execution.stop.smooth_stop`), continuing its state.
    settings : the platform's and the rails' speed maxima, the budget and seed of the reconfiguration search.
    limits : velocity, acceleration and jerk limits of the joints.
    min_dexterity : lowest dexterity the reconfiguration may pass.
    spacing : largest step between reconfiguration samples, m.
    compiled : the compiled kernels (reconfiguration edges, timing) or the numpy reference (None: when
        numba is available).
    stroke_margin : the reconfiguration's search keeps the free λ this far inside their strokes, m.

    Each part (the reconfiguration, the path) is timed from rest to rest and split at corners
    (:func:`pieces_at_corners`); the waypoints carry positions, velocities and accelerations, so the
    controller runs quintics: continuous acceleration, within the limits over continuous time.
    """
    path_poses = np.asarray(plan.trajectory_points, float)
    lam = np.asarray(plan.lambdas, float)
    stop = None
    rest_pose, rest_joints = np.asarray(start.pose, float), np.asarray(start.joints, float)
    if np.any(start.velocities != 0) or np.any(getattr(start, "accelerations", 0) != 0):
        stop = smooth_stop(robot, start, limits, compiled)
        if not stop.success:
            return TrajectoryResult(None, stop.message)
        rest_pose, rest_joints = stop.poses[-1], stop.positions[-1]
    reconf = search(robot, rest_pose, rest_joints[:3], path_poses[0], lam, spacing=spacing,
                    min_dexterity=min_dexterity, time_budget=settings.reconfiguration_budget, rng=settings.seed,
                    stroke_margin=stroke_margin, **({} if compiled is None else {"compiled": compiled}))
    if not reconf.success:
        return TrajectoryResult(None, reconf.message, reconf)
    poses = np.concatenate((reconf.poses, _whole_turns_on(path_poses[1:], reconf.poses[-1, 2] - path_poses[0, 2])))
    lams = np.concatenate((reconf.lambdas, np.broadcast_to(lam, (len(path_poses) - 1, 3))))
    positions, problem = waypoint_positions(robot, poses, lams, rest_joints, compiled)
    if problem:
        return TrajectoryResult(None, problem, reconf)
    try:
        timed = _timed_motion(robot, poses, positions, len(reconf.poses) - 1, limits, settings, compiled)
    except ValueError as exc:
        return TrajectoryResult(None, f"no timing within the joint limits: {exc}", reconf)
    if stop is not None:
        timed = _after_stop(stop, *timed)
    times, pos, vel, acc, wp_poses, n_reconf = timed
    # Times as the message carries them (whole nanoseconds), so what is checked is what the controller runs.
    times = np.round(times * 1e9) / 1e9
    how = f"{stop.message}, " if stop is not None else ""
    # min_dexterity stays NaN: the motion check gives the lowest dexterity of the continuous motion.
    return TrajectoryResult(JointTrajectory(times, pos, vel, wp_poses, n_reconf, accelerations=acc),
                            f"{how}reconfiguration ({reconf.message}) then the path", reconf)


def _whole_turns_on(poses: np.ndarray, offset: float) -> np.ndarray:
    """``poses`` (n, 3) with φ shifted by the whole turns (2π) in ``offset`` [rad].

    A reconfiguration that turned the long way ends at the path start's φ ± 2π; the path goes on from there.
    """
    turns = round(offset / (2.0 * np.pi))
    if turns == 0:
        return poses
    return poses + [0.0, 0.0, 2.0 * np.pi * turns]


def _timed_motion(robot: Robot, poses, positions, k: int, limits: JointLimits, settings: MotionSettings,
                  compiled) -> tuple:
    """(times, positions, velocities, accelerations, poses, reconfiguration waypoints) of both parts.

    Waypoints 0..k are the reconfiguration (the rails at most ``reconfiguration_speed``), k.. the path.
    """
    L = robot.config.characteristic_length
    reconf_limits = _capped(limits, settings.reconfiguration_speed)
    if jit.use_compiled(compiled):         # the usual case in one compiled call; None where numpy goes another way
        from .timed_motion_compiled import timed_motion
        fast = timed_motion(poses, positions, k, L, _limit_triple(reconf_limits), _limit_triple(limits),
                            settings.cartesian_speed, CORNER_COS)
        if fast is not None:
            times, q, v, a, src, n_reconf = fast
            return times, q, v, a, waypoint_poses(robot, q, src, poses, compiled), n_reconf
    c = np.hstack([poses[:, :2], L * poses[:, 2:3], positions[:, :3]])
    parts = []
    for sel, lim in ((np.arange(0, k + 1), reconf_limits), (np.arange(k, len(poses)), limits)):
        moving = np.r_[True, np.any(np.diff(positions[sel], axis=0) != 0, axis=1)]
        sel = sel[moving]
        if len(sel) < 2:
            continue
        t, q, v, a, src = timed_pieces(positions[sel], c[sel], lim, settings.cartesian_speed, L, compiled)
        parts.append((t, q, v, a, np.where(src >= 0, sel[np.maximum(src, 0)], -1)))
    if not parts:                             # nothing moves: hold the start for an instant
        z = np.zeros((2, 6))
        return (np.array([0.0, 1e-3]), positions[[0, -1]], z, z, poses[[0, -1]], 1)
    out, n_reconf, offset = [], 0, 0.0
    for i, (t, q, v, a, src) in enumerate(parts):
        first = 0 if i == 0 else 1
        out.append((t[first:] + offset, q[first:], v[first:], a[first:], src[first:]))
        offset += t[-1]
        if i == 0 and len(parts) == 2:
            n_reconf = len(t)
    times, q, v, a, src = (np.concatenate(x) for x in zip(*out))
    if len(parts) == 1:
        n_reconf = len(times) if parts[0][4][-1] == k else 1
    return times, q, v, a, waypoint_poses(robot, q, src, poses, compiled), n_reconf


def _limit_triple(limits: JointLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return limits.max_velocity, limits.max_acceleration, limits.max_jerk


def _after_stop(stop, times, q, v, a, poses, n_reconf) -> tuple:
    """The stop's waypoints, then the timed motion (which begins where the stop ends, at rest)."""
    D, k = stop.times[-1], len(stop.times) - 1
    return (np.concatenate((stop.times[:-1], times + D)), np.concatenate((stop.positions[:-1], q)),
            np.concatenate((stop.velocities[:-1], v)), np.concatenate((stop.accelerations[:-1], a)),
            np.concatenate((stop.poses[:-1], poses)), n_reconf + k)
