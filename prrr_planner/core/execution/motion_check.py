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
checked every δ/substeps or finer; a singularity between two samples would need dexterity to fall
from above ``min_dexterity`` to 0 within that distance.

Both functions run compiled kernels (numba, ``nogil``: a controller's validation thread leaves the
interpreter to its timers meanwhile) when numba is available, and the numpy reference otherwise
(``compiled=False`` asks for the reference). The kernels repeat the reference's operations in its
order, including the spline sampling of :meth:`JointTrajectory.sample` and the order in which a
chunk of samples is checked, so they report the same result, reason and poses. Only the dexterity
may differ in the last bit, where numpy's vectorised ``arccos`` (AVX-512) rounds differently from
the C library's (see core/kernels.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .. import jit
from ..kinematics.robot import _MIN_DISTANCE, Robot
from .motion_check_compiled import (
    _BRANCH,
    _DEXTERITY,
    _FK,
    _LIMITS,
    _MODE,
    _ROWS,
    _TYPE_TWO,
    _UNREACHABLE,
    _assemble_kernel,
    _check_kernel,
    _constants,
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


def _use_compiled(compiled: bool | None) -> bool:
    if compiled is False:
        return False
    return jit.use_compiled(True) if compiled else jit.available()


def assemble_waypoints(robot: Robot, positions: np.ndarray, start_pose, *,
                       compiled: bool | None = None) -> tuple[np.ndarray, int]:
    """Platform poses of waypoints by forward kinematics, each from the previous one.

    Parameters
    ----------
    robot : the robot.
    positions : (T, 6) joint positions, λ [m] then θ [rad].
    start_pose : (3,) pose near the first waypoint's, x, y [m], φ [rad].
    compiled : the compiled kernel (None: when numba is available) or the Python reference.

    Returns
    -------
    poses : (T, 3) poses; rows from the first waypoint that does not assemble on are NaN.
    count : waypoints assembled before the first that did not (T when all did).
    """
    if _use_compiled(compiled):
        q = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).reshape(-1, 6))
        x0 = np.asarray(start_pose, dtype=np.float64).reshape(3)
        out = np.full((len(q), 3), np.nan)
        geo, tol = _constants(robot)[:2]
        count = _assemble_kernel(q, float(x0[0]), float(x0[1]), float(x0[2]), geo, tol, out)
        return out, int(count)
    return _assemble_waypoints_python(robot, positions, start_pose)


def _assemble_waypoints_python(robot: Robot, positions: np.ndarray, start_pose) -> tuple[np.ndarray, int]:
    """:func:`assemble_waypoints` in plain Python floats (the reference): a few tens of µs a waypoint."""
    cfg = robot.config
    g0x, g0y = cfg.base_joints[:, 0].tolist(), cfg.base_joints[:, 1].tolist()
    ux, uy = cfg.rail_directions[:, 0].tolist(), cfg.rail_directions[:, 1].tolist()
    l1, l2sq = cfg.link1.tolist(), (cfg.link2 ** 2).tolist()
    ppx, ppy = cfg.platform_joints[:, 0].tolist(), cfg.platform_joints[:, 1].tolist()
    tol = 1e-12 * 2.0 * float(cfg.link2.max())
    x, y, phi = (float(v) for v in np.asarray(start_pose, dtype=np.float64).reshape(3))
    q = np.asarray(positions, dtype=np.float64).reshape(-1, 6)
    out = np.full((len(q), 3), np.nan)
    for k, row in enumerate(q.tolist()):
        mx = [g0x[i] + row[i] * ux[i] + l1[i] * math.cos(row[3 + i]) for i in range(3)]
        my = [g0y[i] + row[i] * uy[i] + l1[i] * math.sin(row[3 + i]) for i in range(3)]
        converged = False
        for _ in range(30):
            c, s = math.cos(phi), math.sin(phi)
            a = []
            r = []
            for i in range(3):
                rpx, rpy = ppx[i] * c - ppy[i] * s, ppx[i] * s + ppy[i] * c
                ex, ey = x + rpx - mx[i], y + rpy - my[i]
                a.append((ex, ey, rpx * ey - rpy * ex))
                r.append(0.5 * (ex * ex + ey * ey - l2sq[i]))    # Jacobian of r is A
            if max(abs(r[0]), abs(r[1]), abs(r[2])) < 0.5 * tol:
                converged = True
                break
            (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
            c0, c1, c2 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
            det = a00 * c0 + a01 * c1 + a02 * c2
            if not abs(det) > 1e-300 or not math.isfinite(det):
                break
            # x -= A⁻¹ r by Cramer's rule (adjugate columns).
            dx = (c0 * r[0] + (a02 * a21 - a01 * a22) * r[1] + (a01 * a12 - a02 * a11) * r[2]) / det
            dy = (c1 * r[0] + (a00 * a22 - a02 * a20) * r[1] + (a02 * a10 - a00 * a12) * r[2]) / det
            dp = (c2 * r[0] + (a01 * a20 - a00 * a21) * r[1] + (a00 * a11 - a01 * a10) * r[2]) / det
            x, y, phi = x - dx, y - dy, phi - dp
        if not converged:
            return out, k
        out[k] = x, y, phi
    return out, len(q)


def _det_a(st) -> np.ndarray:
    """The determinant of A per configuration from a chain state (rows e_i, (R p_i) × e_i), shape (...)."""
    a0, a1 = st.ex, st.ey
    a2 = st.rpx * a1 - st.rpy * a0
    return (a0[0] * (a1[1] * a2[2] - a2[1] * a1[2]) - a1[0] * (a0[1] * a2[2] - a2[1] * a0[2])
            + a2[0] * (a0[1] * a1[2] - a1[1] * a0[2]))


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
    compiled : the compiled kernels (None: when numba is available) or the numpy reference; the
        same result.
    """
    if len(trajectory.times) > 1 and _use_compiled(compiled):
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
    lowest, det_ref, samples = np.inf, None, 0
    for first in range(0, max(T - 1, 1), per_chunk):
        seg = np.arange(first, min(first + per_chunk, T - 1)) if T > 1 else np.zeros(0, dtype=np.int64)
        part = _check_segments(robot, trajectory, waypoint_poses, seg, n, min_dexterity, det_ref,
                               last=first + per_chunk >= T - 1)
        samples += part.samples
        if not part.ok:
            return MotionCheck(False, part.reason, nan, float("nan"), samples)
        lowest, det_ref = min(lowest, part.min_dexterity), part.det_ref
    return MotionCheck(True, "", waypoint_poses, float(lowest), samples)


_CHUNK_SAMPLES = 4096


@dataclass(frozen=True)
class _Part:
    ok: bool
    reason: str
    min_dexterity: float
    det_ref: float | None
    samples: int


def _check_segments(robot: Robot, trajectory: JointTrajectory, waypoint_poses: np.ndarray, seg: np.ndarray,
                    n: int, min_dexterity: float, det_ref, last: bool) -> _Part:
    """Check the samples of segments ``seg`` (waypoint i + k/n, k < n), plus the final waypoint if ``last``."""
    times_all = trajectory.times
    T = len(times_all)
    frac = np.arange(n) / n
    s = np.tile(frac, len(seg))
    seg = np.repeat(seg, n)
    if last:
        seg = np.r_[seg, max(T - 2, 0)].astype(np.int64)
        s = np.r_[s, 1.0 if T > 1 else 0.0]
    nxt = np.minimum(seg + 1, T - 1)
    times = times_all[seg] + s * (times_all[nxt] - times_all[seg])
    joints = trajectory.sample(times).positions if T > 1 else trajectory.positions[:1]
    guess = waypoint_poses[seg] + s[:, None] * (waypoint_poses[nxt] - waypoint_poses[seg])
    fk = robot.forward_kinematics_batch(joints[:, 3:], joints[:, :3], guess)
    L = robot.config.characteristic_length

    def refuse(i: int, what: str) -> _Part:
        k = int(seg[i]) + (1 if s[i] == 1.0 else 0)
        where = f"at t = {times[i]:.4f} s (waypoint {k}" + ("" if s[i] in (0.0, 1.0) else f" + {s[i]:.2f}") + ")"
        return _Part(False, f"{what} {where}", float("nan"), det_ref, len(times))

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
    mode = np.abs(np.angle(np.exp(1j * (theta - joints[:, 3:])))).max(axis=1) > _MODE_TOLERANCE
    if mode.any():
        return refuse(int(np.argmax(mode)), "the motion leaves the working mode (a type-one singularity)")
    det = _det_a(st)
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
    return _Part(True, "", float(f.min()), float(ref), len(times))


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


def _check_motion_compiled(robot: Robot, trajectory: JointTrajectory, start_pose, min_dexterity: float,
                           substeps: int) -> MotionCheck:
    """:func:`check_motion` by the kernels (T ≥ 2); the same result as the numpy reference."""
    times = np.ascontiguousarray(trajectory.times, dtype=np.float64)
    positions = np.ascontiguousarray(trajectory.positions, dtype=np.float64)
    T = len(times)
    nan = np.full((T, 3), np.nan)
    geo, tol, lower, upper, mode_sign, length = _constants(robot)
    if trajectory.poses is not None:
        waypoint_poses = np.asarray(trajectory.poses, dtype=np.float64)
    else:
        waypoint_poses = np.full((T, 3), np.nan)
        x0 = np.asarray(start_pose, dtype=np.float64).reshape(3)
        count = _assemble_kernel(positions, float(x0[0]), float(x0[1]), float(x0[2]), geo, tol, waypoint_poses)
        if count < T:
            return MotionCheck(False, f"waypoint {count} cannot be assembled (forward kinematics from the "
                                      "previous waypoint does not converge)", nan, float("nan"), int(count))
    hermite = trajectory.velocities is not None
    velocities = np.ascontiguousarray(trajectory.velocities, dtype=np.float64) if hermite else positions
    n = max(int(substeps), 1)
    code, t, seg, s, value, joint, lowest, samples = _check_kernel(
        times, positions, velocities, hermite, np.ascontiguousarray(waypoint_poses), n, max(_CHUNK_SAMPLES // n, 1),
        float(min_dexterity), geo, tol, mode_sign, length, lower, upper, BRANCH_TOLERANCE, _MODE_TOLERANCE,
        _MIN_DISTANCE ** 2)
    cfg = robot.config
    if code == 0:
        return MotionCheck(True, "", waypoint_poses, float(lowest), int(samples))
    k = int(seg) + (1 if s == 1.0 else 0)
    where = f"at t = {t:.4f} s (waypoint {k}" + ("" if s in (0.0, 1.0) else f" + {s:.2f}") + ")"
    if code == _DEXTERITY:
        what = f"dexterity {value:.4f} is below the minimum {min_dexterity:.4f}"
    elif code == _LIMITS:
        what = (f"{cfg.joint_names[joint]} = {value:.4f} leaves its limits "
                f"[{lower[joint]:.4f}, {upper[joint]:.4f}]")
    else:
        what = _REASONS[int(code)]
    return MotionCheck(False, f"{what} {where}", nan, float("nan"), int(samples))


def warm_up() -> float:
    """Compile (first start) or load from the cache the motion-check kernels; seconds it took (0 without numba)."""
    if not _use_compiled(None):
        return 0.0
    t0 = time.perf_counter()
    q = np.zeros((2, 6))
    geo = np.zeros((_ROWS, 3))
    out = np.full((2, 3), np.nan)
    _assemble_kernel(q, 0.0, 0.0, 0.0, geo, 1e-12, out)
    for hermite in (True, False):
        _check_kernel(np.array([0.0, 1.0]), q, q, hermite, np.zeros((2, 3)), 2, 2, 0.0, geo, 1e-12, 1.0, 1.0,
                      np.full(6, -1.0), np.full(6, 1.0), BRANCH_TOLERANCE, _MODE_TOLERANCE, _MIN_DISTANCE ** 2)
    return time.perf_counter() - t0
