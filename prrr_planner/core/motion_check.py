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
import weakref
from dataclasses import dataclass

import numpy as np

from .jit import jit
from .kernels import _inverse_condition
from .robot import _MIN_DISTANCE, Robot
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
    from . import kernels  # numba's availability is decided there (one warning for the package)
    return kernels.use_compiled(True) if compiled else kernels.available()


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


# -- compiled kernels (numba) -------------------------------------------------------------------
# Rows of the per-chain geometry handed to the kernels, (_ROWS, 3).
_G0X, _G0Y, _UX, _UY, _L1, _L2SQ, _PPX, _PPY, _L1SQ, _L1SQ_L2SQ, _SMIN, _SMAX = range(12)
_ROWS = 12
# Refusal codes of _check_kernel, in the reference's order of checks within a chunk.
_FK, _BRANCH, _UNREACHABLE, _MODE, _TYPE_TWO, _DEXTERITY, _LIMITS = range(1, 8)
_REASONS = {_FK: "the motion cannot be assembled (forward kinematics fails)",
            _BRANCH: "the platform would leave its assembly (another forward-kinematics branch)",
            _UNREACHABLE: "a configuration is unreachable",
            _MODE: "the motion leaves the working mode (a type-one singularity)",
            _TYPE_TWO: "the motion crosses a type-two singularity (det A changes sign)"}


_CONSTANTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _constants(robot: Robot) -> tuple:
    """(geometry, FK tolerance, lower and upper joint limits (6,), mode sign, L) of a robot, cached per robot."""
    if robot not in _CONSTANTS:
        cfg = robot.config
        lower, upper = cfg.joint_limits()
        _CONSTANTS[robot] = (*_geometry(robot), np.ascontiguousarray(lower, dtype=np.float64),
                             np.ascontiguousarray(upper, dtype=np.float64), float(cfg.mode_sign),
                             float(cfg.characteristic_length))
    return _CONSTANTS[robot]


def _geometry(robot: Robot) -> tuple[np.ndarray, float]:
    """Per-chain constants (_ROWS, 3) and the FK tolerance on |d² - l²|, as the reference computes them."""
    cfg = robot.config
    geo = np.empty((_ROWS, 3))
    geo[_G0X], geo[_G0Y] = cfg.base_joints[:, 0], cfg.base_joints[:, 1]
    geo[_UX], geo[_UY] = cfg.rail_directions[:, 0], cfg.rail_directions[:, 1]
    geo[_L1], geo[_L2SQ] = cfg.link1, cfg.link2 ** 2
    geo[_PPX], geo[_PPY] = cfg.platform_joints[:, 0], cfg.platform_joints[:, 1]
    geo[_L1SQ], geo[_L1SQ_L2SQ] = cfg.link1 ** 2, cfg.link1 ** 2 - cfg.link2 ** 2
    geo[_SMIN], geo[_SMAX] = cfg.stroke_min, cfg.stroke_max
    return geo, 1e-12 * 2.0 * float(cfg.link2.max())


@jit(nogil=True)
def _assemble_kernel(q, x, y, phi, geo, tol, out):
    """:func:`_assemble_waypoints_python` compiled: fills ``out`` (T, 3), returns the count assembled."""
    for k in range(q.shape[0]):
        mx = np.empty(3)
        my = np.empty(3)
        for i in range(3):
            mx[i] = geo[_G0X, i] + q[k, i] * geo[_UX, i] + geo[_L1, i] * math.cos(q[k, 3 + i])
            my[i] = geo[_G0Y, i] + q[k, i] * geo[_UY, i] + geo[_L1, i] * math.sin(q[k, 3 + i])
        a = np.empty((3, 3))
        r = np.empty(3)
        converged = False
        for _ in range(30):
            c, s = math.cos(phi), math.sin(phi)
            for i in range(3):
                rpx = geo[_PPX, i] * c - geo[_PPY, i] * s
                rpy = geo[_PPX, i] * s + geo[_PPY, i] * c
                ex, ey = x + rpx - mx[i], y + rpy - my[i]
                a[i, 0], a[i, 1], a[i, 2] = ex, ey, rpx * ey - rpy * ex
                r[i] = 0.5 * (ex * ex + ey * ey - geo[_L2SQ, i])
            worst = abs(r[0])                 # Python's max(): a NaN after the first is skipped
            if abs(r[1]) > worst:
                worst = abs(r[1])
            if abs(r[2]) > worst:
                worst = abs(r[2])
            if worst < 0.5 * tol:
                converged = True
                break
            a00, a01, a02 = a[0, 0], a[0, 1], a[0, 2]
            a10, a11, a12 = a[1, 0], a[1, 1], a[1, 2]
            a20, a21, a22 = a[2, 0], a[2, 1], a[2, 2]
            c0, c1, c2 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
            det = a00 * c0 + a01 * c1 + a02 * c2
            if not abs(det) > 1e-300 or not math.isfinite(det):
                break
            dx = (c0 * r[0] + (a02 * a21 - a01 * a22) * r[1] + (a01 * a12 - a02 * a11) * r[2]) / det
            dy = (c1 * r[0] + (a00 * a22 - a02 * a20) * r[1] + (a02 * a10 - a00 * a12) * r[2]) / det
            dp = (c2 * r[0] + (a01 * a20 - a00 * a21) * r[1] + (a00 * a11 - a01 * a10) * r[2]) / det
            x, y, phi = x - dx, y - dy, phi - dp
        if not converged:
            return k
        out[k, 0], out[k, 1], out[k, 2] = x, y, phi
    return q.shape[0]


@jit(inline=True)
def _nanmax(a, b):
    """np.maximum of two floats (NaN if either is)."""
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@jit(inline=True)
def _nanmin(a, b):
    """np.minimum of two floats (NaN if either is)."""
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@jit(inline=True)
def _interval(times, t):
    """np.clip(np.searchsorted(times, t, 'right') - 1, 0, len(times) - 2)."""
    lo, hi = 0, times.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if t < times[mid]:
            hi = mid
        else:
            lo = mid + 1
    return min(max(lo - 1, 0), times.shape[0] - 2)


@jit(inline=True)
def _sample(times, positions, velocities, hermite, t, q):
    """:meth:`JointTrajectory.sample` positions at one time t into q (6,), as scipy evaluates the spline."""
    T = times.shape[0]
    seg = _interval(times, t)
    if t >= times[T - 1]:
        for j in range(6):
            q[j] = positions[T - 1, j]
        return
    tc = min(max(t, times[0]), times[T - 1])
    i = _interval(times, tc)
    h = times[i + 1] - times[i]
    for j in range(6):
        y0, y1 = positions[i, j], positions[i + 1, j]
        if hermite:
            # scipy's CubicHermiteSpline coefficients, then PPoly's power sum in (tc - x_i).
            d0, d1 = velocities[i, j], velocities[i + 1, j]
            slope = (y1 - y0) / h
            tt = (d0 + d1 - 2.0 * slope) / h
            c0 = tt / h
            c1 = (slope - d0) / h - tt
            z = tc - times[i]
            value = 0.0 + y0
            value = value + d0 * z
            z2 = z * z
            value = value + c1 * z2
            value = value + c0 * (z2 * z)
        else:
            # make_interp_spline(k=1): de Boor's degree-one basis on knots (t0, t0, t1, ..., t_T-1, t_T-1).
            w = 1.0 / (times[i + 1] - times[i])
            value = 0.0 + y0 * (w * (times[i + 1] - tc))
            value = value + y1 * (w * (tc - times[i]))
        still = positions[seg, j] == positions[seg + 1, j]
        if hermite:
            still = still and velocities[seg, j] == 0.0 and velocities[seg + 1, j] == 0.0
        q[j] = positions[seg, j] if still else value


@jit(inline=True)
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    if v == 0.0:
        return 0.0
    return np.nan


@jit(inline=True)
def _dexterity(ex, ey, a2, b, inv_l, feasible):
    """:meth:`Robot.dexterity_from_state` for one configuration (rows of A per chain, diagonal b of B)."""
    r0 = np.empty(3)
    r1 = np.empty(3)
    r2 = np.empty(3)
    for i in range(3):
        beta = b[(i + 1) % 3] * b[(i + 2) % 3]
        r0[i] = beta * ex[i]
        r1[i] = beta * ey[i]
        r2[i] = beta * a2[i] * inv_l
    c2 = 0.0
    c1 = 0.0
    det = 0.0
    for i in range(3):
        n, m = (i + 1) % 3, (i + 2) % 3
        x = r1[n] * r2[m] - r2[n] * r1[m]
        y = r2[n] * r0[m] - r0[n] * r2[m]
        z = r0[n] * r1[m] - r1[n] * r0[m]
        v2 = r0[i] * r0[i] + r1[i] * r1[i] + r2[i] * r2[i]
        v1 = x * x + y * y + z * z
        c2 = v2 if i == 0 else c2 + v2
        c1 = v1 if i == 0 else c1 + v1
        if i == 0:
            det = r0[0] * x + r1[0] * y + r2[0] * z
    return _inverse_condition(c2, c1, det * det, feasible)


@jit(nogil=True)
def _check_kernel(times, positions, velocities, hermite, wp, n, per_chunk, min_dexterity, geo, tol, mode_sign,
                  length, lower, upper, branch_tolerance, mode_tolerance, min_d2):
    """:func:`check_motion`'s loop over chunks and :func:`_check_segments`, one sample at a time.

    Returns (code, t, seg, s, value, joint, lowest, samples): code 0 (safe) or the refusal (_FK ...
    _LIMITS) of the first chunk that fails, at its first sample failing that check (time t [s], segment
    seg, fraction s, dexterity or joint value, joint index); the lowest dexterity of a safe motion; the
    number of samples checked.
    """
    T = times.shape[0]
    inv_l = 1.0 / length
    q = np.empty(6)
    ex = np.empty(3)
    ey = np.empty(3)
    a2 = np.empty(3)
    b = np.empty(3)
    res = np.empty(3)
    x = np.empty(3)
    guess = np.empty(3)
    mx0 = np.empty(3)
    my0 = np.empty(3)
    cq = np.empty(3)
    sq = np.empty(3)
    first_fail = np.empty(8, dtype=np.int64)
    f_t = np.empty(8)
    f_seg = np.empty(8, dtype=np.int64)
    f_s = np.empty(8)
    f_val = np.empty(8)
    f_joint = np.empty(8, dtype=np.int64)
    lowest = np.inf
    det_ref = np.nan
    have_ref = False
    samples = 0
    first = 0
    while first < T - 1:
        stop = min(first + per_chunk, T - 1)
        last = first + per_chunk >= T - 1
        inner = (stop - first) * n
        count = inner + (1 if last else 0)
        samples += count
        first_fail[:] = -1
        chunk_min = np.inf
        ref = det_ref
        ref_known = have_ref
        for idx in range(count):
            if idx < inner:
                sg = first + idx // n
                s = (idx % n) / n
            else:
                sg = max(T - 2, 0)
                s = 1.0
            nx = min(sg + 1, T - 1)
            t = times[sg] + s * (times[nx] - times[sg])
            _sample(times, positions, velocities, hermite, t, q)
            code = 0
            # Forward kinematics: Robot.forward_kinematics_batch for this sample.
            for k in range(3):
                guess[k] = wp[sg, k] + s * (wp[nx, k] - wp[sg, k])
                x[k] = guess[k]
            for i in range(3):
                cq[i], sq[i] = math.cos(q[3 + i]), math.sin(q[3 + i])
                mx0[i] = geo[_G0X, i] + q[i] * geo[_UX, i] + geo[_L1, i] * cq[i]
                my0[i] = geo[_G0Y, i] + q[i] * geo[_UY, i] + geo[_L1, i] * sq[i]
            converged = False
            for _ in range(31):               # max_iterations + 1 passes, as the reference
                c, sn = math.cos(x[2]), math.sin(x[2])
                worst = 0.0
                finite = True
                for i in range(3):
                    rpx = geo[_PPX, i] * c - geo[_PPY, i] * sn
                    rpy = geo[_PPX, i] * sn + geo[_PPY, i] * c
                    exi = x[0] + rpx - mx0[i]
                    eyi = x[1] + rpy - my0[i]
                    ex[i], ey[i] = exi, eyi
                    a2[i] = rpx * eyi - rpy * exi
                    res[i] = 0.5 * (exi * exi + eyi * eyi - geo[_L2SQ, i])
                    v = 2.0 * abs(res[i])
                    if not math.isfinite(v):
                        finite = False
                    elif v > worst:
                        worst = v
                if not finite:
                    break
                if worst < tol:
                    converged = True
                    break
                # x -= A⁻¹ r with the adjugate; A's columns are ex, ey, a2 (rows: chains).
                c00 = ey[1] * a2[2] - a2[1] * ey[2]
                c01 = a2[1] * ex[2] - ex[1] * a2[2]
                c02 = ex[1] * ey[2] - ey[1] * ex[2]
                det = ex[0] * c00 + ey[0] * c01 + a2[0] * c02
                if not abs(det) > 1e-300:
                    break
                c10 = ey[2] * a2[0] - a2[2] * ey[0]
                c11 = a2[2] * ex[0] - ex[2] * a2[0]
                c12 = ex[2] * ey[0] - ey[2] * ex[0]
                c20 = ey[0] * a2[1] - a2[0] * ey[1]
                c21 = a2[0] * ex[1] - ex[0] * a2[1]
                c22 = ex[0] * ey[1] - ey[0] * ex[1]
                inv = 1.0 / det
                x[0] -= (c00 * res[0] + c10 * res[1] + c20 * res[2]) * inv
                x[1] -= (c01 * res[0] + c11 * res[1] + c21 * res[2]) * inv
                x[2] -= (c02 * res[0] + c12 * res[1] + c22 * res[2]) * inv
            if not converged:
                code = _FK
            if code == 0:
                step = 0.0
                off = 0.0
                for k in range(3):
                    w = length if k == 2 else 1.0
                    dw = (wp[nx, k] - wp[sg, k]) * w
                    do = (x[k] - guess[k]) * w
                    step = dw * dw if k == 0 else step + dw * dw
                    off = do * do if k == 0 else off + do * do
                if np.sqrt(off) > np.sqrt(step) + branch_tolerance:
                    code = _BRANCH
            if code == 0:
                # Robot.state(poses, λ): platform joints, then the closed-form chain geometry. c, sn
                # are still cos and sin of the converged φ (the last Newton pass did not step).
                feasible = True
                mode_worst = 0.0
                mode_nan = False
                for i in range(3):
                    rpx = geo[_PPX, i] * c - geo[_PPY, i] * sn
                    rpy = geo[_PPX, i] * sn + geo[_PPY, i] * c
                    lam = q[i]
                    dx = (x[0] + rpx) - (geo[_G0X, i] + lam * geo[_UX, i])
                    dy = (x[1] + rpy) - (geo[_G0Y, i] + lam * geo[_UY, i])
                    d2 = dx * dx + dy * dy
                    inv = 1.0 / _nanmax(d2, min_d2)
                    kk = (geo[_L1SQ_L2SQ, i] + d2) * (0.5 * inv)
                    h2 = geo[_L1SQ, i] * inv - kk * kk
                    sh = np.sqrt(_nanmax(h2, 0.0))
                    if mode_sign < 0:
                        sh = -sh
                    w = 1.0 - kk
                    ex[i] = w * dx - sh * dy
                    ey[i] = w * dy + sh * dx
                    a2[i] = rpx * ey[i] - rpy * ex[i]
                    b[i] = sh * d2
                    ok = h2 >= 0.0 and d2 > min_d2 and lam >= geo[_SMIN, i] and lam <= geo[_SMAX, i]
                    feasible = feasible and ok
                    # Working mode: the angle from θ_i to the IK's atan2(M - G). Exactly as the reference
                    # only where a cheap bound cannot decide it: where the cross product of (cos θ_i,
                    # sin θ_i) and M - G is below half the tolerance times their dot product, the angle
                    # is too (atan x ≤ x; rounding is ~1e-16 rad), and both say "same mode".
                    mgx, mgy = dx - ex[i], dy - ey[i]
                    if abs(cq[i] * mgy - sq[i] * mgx) <= 0.5 * mode_tolerance * (cq[i] * mgx + sq[i] * mgy):
                        continue
                    d = math.atan2(mgy, mgx) - q[3 + i]
                    dev = abs(math.atan2(math.sin(d), math.cos(d)))
                    if dev != dev:
                        mode_nan = True
                    elif dev > mode_worst:
                        mode_worst = dev
                if not feasible:
                    code = _UNREACHABLE
                elif not mode_nan and mode_worst > mode_tolerance:
                    code = _MODE
            if code == 0:
                det = (ex[0] * (ey[1] * a2[2] - a2[1] * ey[2]) - ey[0] * (ex[1] * a2[2] - a2[1] * ex[2])
                       + a2[0] * (ex[1] * ey[2] - ey[1] * ex[2]))
                sg_det = _sign(det)
                if not ref_known and idx == 0:
                    ref = sg_det
                    ref_known = True
                if ref_known and sg_det != ref:
                    code = _TYPE_TWO
            value = np.nan
            joint = -1
            if code == 0:
                f = _dexterity(ex, ey, a2, b, inv_l, True)
                chunk_min = min(chunk_min, f)
                if f < min_dexterity or f <= 0.0:
                    code = _DEXTERITY
                    value = f
            if code == 0:
                for j in range(6):
                    if q[j] < lower[j] or q[j] > upper[j]:
                        code = _LIMITS
                        value = q[j]
                        joint = j
                        break
            if code != 0 and first_fail[code] < 0:
                first_fail[code] = idx
                f_t[code], f_seg[code], f_s[code], f_val[code], f_joint[code] = t, sg, s, value, joint
        for code in range(1, 8):
            if code == _TYPE_TWO and first_fail[code] < 0 and ref_known and ref == 0.0:
                # Reference: "flip.any() or ref == 0" at argmax(flip), i.e. sample 0 when nothing flips.
                sg0 = first
                return _TYPE_TWO, times[sg0], sg0, 0.0, np.nan, -1, np.nan, samples
            if first_fail[code] >= 0:
                return code, f_t[code], f_seg[code], f_s[code], f_val[code], f_joint[code], np.nan, samples
        lowest = min(lowest, chunk_min)
        det_ref = ref
        have_ref = ref_known
        first += per_chunk
    return 0, np.nan, -1, np.nan, np.nan, -1, lowest, samples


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
