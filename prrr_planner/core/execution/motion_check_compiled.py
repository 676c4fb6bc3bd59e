"""Compiled kernels of the motion check (numba, ``nogil``): the reference's loop one sample at a time.

See :mod:`~prrr_planner.core.execution.motion_check`, which calls them and builds the result.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from ..jit import jit
from ..kinematics.compiled import _inverse_condition
from ..kinematics.robot import Robot

# Rows of the per-chain geometry handed to the kernels, (_ROWS, 3).
_G0X, _G0Y, _UX, _UY, _L1, _L2SQ, _PPX, _PPY, _L1SQ, _L1SQ_L2SQ, _SMIN, _SMAX = range(12)
_ROWS = 12
# Refusal codes of _check_kernel, in the reference's order of checks within a chunk.
_FK, _BRANCH, _UNREACHABLE, _MODE, _TYPE_TWO, _DEXTERITY, _LIMITS = range(1, 8)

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
