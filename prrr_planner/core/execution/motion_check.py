"""The check of a joint trajectory as the robot will execute it: the continuous motion, not only waypoints.

A controller interpolates the joints between waypoints (see :meth:`JointTrajectory.sample`) and the
platform follows by forward kinematics. :func:`check_motion` samples that interpolation between every
pair of waypoints, solves the forward kinematics of every sample by Newton from the neighbouring
waypoint poses, and requires along the whole motion:

* every sample assembles, near the waypoint poses (no jump to another assembly of the platform);
* the same working mode (the IK of the pose gives back the sampled angles: no type-one singularity
  crossed) and the same sign of det A (no type-two singularity crossed);
* dexterity at least ``min_dexterity`` and every joint within its limits.

With waypoints at most δ apart in (x, y, L·φ) and ``substeps`` samples per segment, the motion is
checked every δ/substeps or finer. Between samples the dexterity is bounded, not assumed
(:mod:`~prrr_planner.core.execution.motion_bound`): where its Lipschitz bound could reach below
``min_dexterity`` the interval is bisected, every new sample checked like the others, and an interval
still unproven at the smallest step is refused; a singularity between two samples (dexterity 0) is
one such dip. Far from the minimum this adds no sample.

Both functions run compiled kernels (numba, ``nogil``: a controller's validation thread leaves the
interpreter to its timers meanwhile) when numba is available, and the numpy reference otherwise
(``compiled=False`` asks for the reference). The kernels repeat the reference's operations in its
order, including the spline sampling of :meth:`JointTrajectory.sample` and the order in which a
chunk of samples is checked, so they report the same result, reason and poses. Only the dexterity
may differ in the last bit, where numpy's vectorised ``arccos`` may round differently from the C
library's (SIMD builds of numpy).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .. import jit
from ..kinematics import forward
from ..kinematics.angles import wrap_angle
from ..kinematics.criterion import det_a
from ..kinematics.geometry import kernel_geometry, warm_up_geometry
from ..kinematics.robot import Robot
from . import motion_bound
from .motion_check_compiled import (
    _BOUND,
    _BRANCH,
    _DEXTERITY,
    _FK,
    _LIMITS,
    _MODE,
    _TYPE_TWO,
    _UNREACHABLE,
    CheckRules,
    _assemble_kernel,
)
from .motion_check_walk import (
    _check_kernel,
    bisect_rest,
    check_in_halves,
    chunk_refusal,
    chunk_samples,
    first_reference,
)
from .trajectory import JointTrajectory

# Samples whose angles differ from the IK of their pose by more than this are in another working mode.
_MODE_TOLERANCE = 1e-6        # rad
# Between waypoints the platform follows the joint interpolation, not the straight line between the
# waypoint poses; it may deviate from that line by a little (the tracking error), but a deviation
# beyond the step plus this is another assembly of the platform. Assemblies lie centimetres apart
# away from type-two singularities, which the dexterity bound keeps the motion from.
BRANCH_TOLERANCE = 5e-3      # m in (x, y, L·φ)


@dataclass(frozen=True)
class MotionCheck:
    """Result of :func:`check_motion`.

    Attributes
    ----------
    ok : the whole motion is safe.
    reason : why not ('' if ok).
    poses : (T, 3) platform pose at each waypoint by forward kinematics (NaN after a failure).
    min_dexterity : lowest dexterity over every sample (NaN if not reached).
    samples : number of configurations checked.
    """

    ok: bool
    reason: str
    poses: np.ndarray
    min_dexterity: float
    samples: int

    @property
    def end_pose(self) -> np.ndarray:
        """(3,) platform pose at the last waypoint."""
        return self.poses[-1]


def assemble_waypoints(robot: Robot, positions: np.ndarray, start_pose, *,
                       compiled: bool | None = None) -> tuple[np.ndarray, int]:
    """Platform poses of waypoints by forward kinematics, each from the previous one.

    Parameters
    ----------
    robot : the robot.
    positions : (T, 6) joint positions, λ [m] then θ [rad].
    start_pose : (3,) pose near the first waypoint's, x, y [m], φ [rad].
    compiled : the compiled kernel or the numpy reference (:func:`~prrr_planner.core.kinematics.forward.
        assemble_waypoints`), the same poses; None: as :func:`~prrr_planner.core.jit.use_compiled` decides.

    Returns
    -------
    poses : (T, 3) poses; rows from the first waypoint that does not assemble on are NaN.
    count : waypoints assembled before the first that did not (T when all did).
    """
    if not jit.use_compiled(compiled):
        return forward.assemble_waypoints(robot.config, positions, start_pose)
    q = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).reshape(-1, 6))
    x0 = np.asarray(start_pose, dtype=np.float64).reshape(3)
    out = np.full((len(q), 3), np.nan)
    count = _assemble_kernel(q, float(x0[0]), float(x0[1]), float(x0[2]), kernel_geometry(robot), out)
    return out, int(count)


def check_motion(robot: Robot, trajectory: JointTrajectory, *, start_pose, min_dexterity: float,
                 substeps: int = 4, compiled: bool | None = None) -> MotionCheck:
    """Check the continuous motion of ``trajectory`` from ``start_pose`` (the pose at waypoint 0).

    Parameters
    ----------
    robot : the robot.
    trajectory : the joint trajectory; its ``poses`` are used as the waypoint poses when given (the
        planner's own trajectories), else found by forward kinematics from ``start_pose``.
    start_pose : (3,) platform pose at the first waypoint, x, y [m], φ [rad].
    min_dexterity : lowest dexterity allowed anywhere along the motion.
    substeps : samples per segment between waypoints (1 = the waypoints only).
    compiled : the compiled kernels or the numpy reference, the same result; None: as
        :func:`~prrr_planner.core.jit.use_compiled` decides (when numba is available).
    """
    compiled = jit.use_compiled(compiled)
    if len(trajectory.times) > 1 and compiled:
        return _check_motion_compiled(robot, trajectory, start_pose, min_dexterity, substeps)
    T = len(trajectory.times)
    nan = np.full((T, 3), np.nan)
    if trajectory.poses is not None:
        waypoint_poses = np.asarray(trajectory.poses, dtype=np.float64)
    else:
        waypoint_poses, count = assemble_waypoints(robot, trajectory.positions, start_pose, compiled=False)
        if count < T:
            return MotionCheck(False, f"waypoint {count} cannot be assembled (forward kinematics from the "
                                      "previous waypoint does not converge)", nan, float("nan"), count)
    n = max(int(substeps), 1)
    # Segment by segment in chunks: no numpy call runs long, so a thread that checks a long trajectory
    # never keeps another (the controller's execution) from the interpreter for more than a few ms.
    per_chunk = max(_CHUNK_SAMPLES // n, 1)
    lowest, det_ref, samples, dexterity = np.inf, None, 0, []
    for first in range(0, max(T - 1, 1), per_chunk):
        seg = np.arange(first, min(first + per_chunk, T - 1)) if T > 1 else np.zeros(0, dtype=np.int64)
        part = _check_segments(robot, trajectory, waypoint_poses, seg, n, min_dexterity, det_ref,
                               last=first + per_chunk >= T - 1)
        samples += part.samples
        if not part.ok:
            return MotionCheck(False, part.reason, nan, float("nan"), samples)
        lowest, det_ref = min(lowest, part.min_dexterity), part.det_ref
        dexterity.append(part.dexterity)
    if T > 1:
        part = _bisect(robot, trajectory, waypoint_poses, np.concatenate(dexterity), n, min_dexterity, det_ref)
        samples += part.samples
        if not part.ok:
            return MotionCheck(False, part.reason, nan, float("nan"), samples)
        lowest = min(lowest, part.min_dexterity)
    return MotionCheck(True, "", waypoint_poses, float(lowest), samples)


_CHUNK_SAMPLES = 4096


@dataclass(frozen=True)
class _Part:
    ok: bool
    reason: str
    min_dexterity: float
    det_ref: float | None
    samples: int
    dexterity: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _check_segments(robot: Robot, trajectory: JointTrajectory, waypoint_poses: np.ndarray, seg: np.ndarray,
                    n: int, min_dexterity: float, det_ref, last: bool) -> _Part:
    """Check the samples of segments ``seg`` (waypoint i + k/n, k < n), plus the final waypoint if ``last``."""
    T = len(trajectory.times)
    frac = np.arange(n) / n
    s = np.tile(frac, len(seg))
    seg = np.repeat(seg, n)
    if last:
        seg = np.r_[seg, max(T - 2, 0)].astype(np.int64)
        s = np.r_[s, 1.0 if T > 1 else 0.0]
    return _check_samples(robot, trajectory, waypoint_poses, seg, s, min_dexterity, det_ref)


def _bisect(robot: Robot, trajectory: JointTrajectory, waypoint_poses: np.ndarray, dexterity: np.ndarray,
            n: int, min_dexterity: float, det_ref: float) -> _Part:
    """Bisect the intervals between samples where the dexterity may fall below the minimum (see motion_bound).

    ``dexterity`` holds the regular samples' values. Each round checks the midpoints of the intervals
    not yet proven safe, in chunks of the motion's order, then bounds both halves.
    """
    times = trajectory.times
    iv = motion_bound.first_intervals(times, dexterity, n)
    iv = iv.select(motion_bound.lower_bound(times, iv) < min_dexterity)
    lowest, samples = np.inf, 0
    for depth in range(1, motion_bound.DEPTH + 1):
        if len(iv) == 0:
            break
        mid = motion_bound.midpoints(iv)
        f_mid = np.empty(len(iv))
        for first in range(0, len(iv), _CHUNK_SAMPLES):
            part = _check_samples(robot, trajectory, waypoint_poses, iv.seg[first:first + _CHUNK_SAMPLES],
                                  mid[first:first + _CHUNK_SAMPLES], min_dexterity, det_ref)
            samples += part.samples
            if not part.ok:
                return dataclasses.replace(part, samples=samples)
            lowest = min(lowest, part.min_dexterity)
            f_mid[first:first + _CHUNK_SAMPLES] = part.dexterity
        iv = motion_bound.halves(times, iv, mid, f_mid)
        bound = motion_bound.lower_bound(times, iv)
        low = bound < min_dexterity
        if depth == motion_bound.DEPTH and low.any():
            i = int(np.argmax(low))
            seg, s = int(iv.seg[i]), float(iv.lo[i])
            t = times[seg] + s * (times[seg + 1] - times[seg])
            return _Part(False, f"{_bound_reason(bound[i], min_dexterity)} {_where(t, seg, s)}", float("nan"),
                         det_ref, samples)
        iv = iv.select(low)
    return _Part(True, "", float(lowest), det_ref, samples)


def _bound_reason(bound: float, min_dexterity: float) -> str:
    return (f"dexterity may fall below the minimum {min_dexterity:.4f} between samples (bound {bound:.6f} "
            "at the smallest step)")


def _check_samples(robot: Robot, trajectory: JointTrajectory, waypoint_poses: np.ndarray, seg: np.ndarray,
                   s: np.ndarray, min_dexterity: float, det_ref) -> _Part:
    """Check the samples at fractions ``s`` of segments ``seg`` (both (m,)), all at once, in the order of checks."""
    times_all = trajectory.times
    T = len(times_all)
    nxt = np.minimum(seg + 1, T - 1)
    times = times_all[seg] + s * (times_all[nxt] - times_all[seg])
    joints = trajectory.sample(times).positions if T > 1 else trajectory.positions[:1]
    guess = waypoint_poses[seg] + s[:, None] * (waypoint_poses[nxt] - waypoint_poses[seg])
    fk = robot.forward_kinematics_batch(joints[:, 3:], joints[:, :3], guess)
    L = robot.config.characteristic_length

    def refuse(i: int, what: str) -> _Part:
        return _Part(False, f"{what} {_where(times[i], seg[i], s[i])}", float("nan"), det_ref, len(times))

    if not fk.converged.all():
        return refuse(int(np.argmin(fk.converged)), "the motion cannot be assembled (forward kinematics fails)")
    step = np.linalg.norm((waypoint_poses[nxt] - waypoint_poses[seg]) * [1.0, 1.0, L], axis=1)
    off = np.linalg.norm((fk.poses - guess) * [1.0, 1.0, L], axis=1)
    jump = off > step + BRANCH_TOLERANCE
    if jump.any():
        return refuse(int(np.argmax(jump)), "the platform would leave its assembly (another forward-kinematics "
                                            "branch)")
    st = robot.state(fk.poses, joints[:, :3])
    theta, feasible = robot.ik_from_state(st)
    if not feasible.all():
        return refuse(int(np.argmin(feasible)), "a configuration is unreachable")
    mode = np.abs(wrap_angle(theta - joints[:, 3:])).max(axis=1) > _MODE_TOLERANCE
    if mode.any():
        return refuse(int(np.argmax(mode)), "the motion leaves the working mode (a type-one singularity)")
    det = det_a(st)
    ref = np.sign(det[0]) if det_ref is None else det_ref
    flip = np.sign(det) != ref
    if flip.any() or ref == 0:
        return refuse(int(np.argmax(flip)), "the motion crosses a type-two singularity (det A changes sign)")
    f = robot.dexterity_from_state(st)
    low = (f < min_dexterity) | (f <= 0)
    if low.any():
        i = int(np.argmax(low))
        return refuse(i, f"dexterity {f[i]:.4f} is below the minimum {min_dexterity:.4f}")
    lower, upper = robot.config.joint_limits()
    outside = (joints < lower) | (joints > upper)
    if outside.any():
        i, j = np.argwhere(outside)[0]
        return refuse(int(i), f"{robot.config.joint_names[j]} = {joints[i, j]:.4f} leaves its limits "
                              f"[{lower[j]:.4f}, {upper[j]:.4f}]")
    return _Part(True, "", float(f.min()), float(ref), len(times), f)


def pose_distance_to_segment(pose, a, b, characteristic_length: float) -> float:
    """Distance of ``pose`` from the segment a-b in the pose metric (x, y, L·φ), m; all (3,)."""
    w = np.array([1.0, 1.0, characteristic_length])
    p, a, b = np.asarray(pose) * w, np.asarray(a) * w, np.asarray(b) * w
    ab = b - a
    length2 = float(ab @ ab)
    s = 0.0 if length2 == 0.0 else min(max(float((p - a) @ ab) / length2, 0.0), 1.0)
    return float(np.linalg.norm(p - a - s * ab))


_REASONS = {_FK: "the motion cannot be assembled (forward kinematics fails)",
            _BRANCH: "the platform would leave its assembly (another forward-kinematics branch)",
            _UNREACHABLE: "a configuration is unreachable",
            _MODE: "the motion leaves the working mode (a type-one singularity)",
            _TYPE_TWO: "the motion crosses a type-two singularity (det A changes sign)"}


def _rules(robot: Robot, substeps: int, min_dexterity: float) -> CheckRules:
    n = max(int(substeps), 1)
    lower, upper = robot.config.joint_limits()
    return CheckRules(n, max(_CHUNK_SAMPLES // n, 1), _CHUNK_SAMPLES, float(min_dexterity), BRANCH_TOLERANCE,
                      _MODE_TOLERANCE, tuple(float(v) for v in lower), tuple(float(v) for v in upper))


def _check_motion_compiled(robot: Robot, trajectory: JointTrajectory, start_pose, min_dexterity: float,
                           substeps: int) -> MotionCheck:
    """:func:`check_motion` by the kernels (T ≥ 2); the same result as the numpy reference."""
    times = np.ascontiguousarray(trajectory.times, dtype=np.float64)
    positions = np.ascontiguousarray(trajectory.positions, dtype=np.float64)
    T = len(times)
    nan = np.full((T, 3), np.nan)
    if trajectory.poses is not None:
        waypoint_poses = np.asarray(trajectory.poses, dtype=np.float64)
    else:
        waypoint_poses, count = assemble_waypoints(robot, positions, start_pose, compiled=True)
        if count < T:
            return MotionCheck(False, f"waypoint {count} cannot be assembled (forward kinematics from the "
                                      "previous waypoint does not converge)", nan, float("nan"), int(count))
    degree = 1 if trajectory.velocities is None else (3 if trajectory.accelerations is None else 5)
    velocities = positions if degree == 1 else np.ascontiguousarray(trajectory.velocities, dtype=np.float64)
    accelerations = positions if degree < 5 else np.ascontiguousarray(trajectory.accelerations, dtype=np.float64)
    rules = _rules(robot, substeps, min_dexterity)
    out = check_in_halves(times, positions, velocities, accelerations, degree, np.ascontiguousarray(waypoint_poses),
                        kernel_geometry(robot), rules)
    if out.code == 0:
        return MotionCheck(True, "", waypoint_poses, float(out.lowest), int(out.samples))
    return MotionCheck(False, f"{_reason(robot, out, rules)} {_where(out.t, out.seg, out.s)}", nan, float("nan"),
                       int(out.samples))


def _where(t: float, seg: int, s: float) -> str:
    """Where a sample lies: time and waypoint (+ fraction of the segment)."""
    k = int(seg) + (1 if s == 1.0 else 0)
    return f"at t = {t:.4f} s (waypoint {k}" + ("" if s in (0.0, 1.0) else f" + {s:.2f}") + ")"


def _reason(robot: Robot, out, rules: CheckRules) -> str:
    """Why the kernel refused (its Refusal ``out``), as the reference words it."""
    if out.code == _DEXTERITY:
        return f"dexterity {out.value:.4f} is below the minimum {rules.min_dexterity:.4f}"
    if out.code == _BOUND:
        return _bound_reason(out.value, rules.min_dexterity)
    if out.code == _LIMITS:
        j = int(out.joint)
        return (f"{robot.config.joint_names[j]} = {out.value:.4f} leaves its limits "
                f"[{rules.lower[j]:.4f}, {rules.upper[j]:.4f}]")
    return _REASONS[int(out.code)]


def warm_up() -> float:
    """Compile (first start) or load from the cache the motion-check kernels; seconds it took (0 without numba)."""
    if not jit.available():
        return 0.0
    t0 = time.perf_counter()
    q = np.zeros((2, 6))
    geo = warm_up_geometry()
    _assemble_kernel(q, 0.0, 0.0, 0.0, geo, np.full((2, 3), np.nan))
    rules = CheckRules(2, 2, 4, 0.0, BRANCH_TOLERANCE, _MODE_TOLERANCE, (-1.0,) * 6, (1.0,) * 6)
    times, wp, dex = np.array([0.0, 1.0]), np.zeros((2, 3)), np.zeros(3)
    for degree in (1, 3, 5):
        _check_kernel(times, q, q, q, degree, wp, geo, rules)
        # The entries check_in_halves calls from Python (compiled for these argument types once).
        first_reference(times, q, q, q, degree, wp, geo, rules)
        chunk_samples(times, q, q, q, degree, wp, 0, 0, 3, geo, rules, np.nan, False, dex)
        bisect_rest(times, q, q, q, degree, wp, geo, rules, dex, 0.0, np.inf, 3)
    chunk_refusal(times, 0, 8, -1, np.nan, -1, 0.0, True, rules, 3)
    return time.perf_counter() - t0
