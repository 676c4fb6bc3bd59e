"""Compiled scalar twins of the kinematics (numba): the chain state, the criterion, the segment check.

Each function is the numpy reference of :class:`~prrr_planner.core.kinematics.robot.Robot` written out one
scalar at a time, with the same operations in the same order, so that it rounds as the reference does
(:meth:`Robot.chain_state`, :meth:`Robot.dexterity_from_state`, the penalty of
:meth:`Robot.objective_from_state`).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from .robot import _MIN_DISTANCE, _MIN_PENALTY, Robot

# Rows of the per-chain geometry (10 rows x 3 chains, a flat tuple) handed to the kernels (see geometry()).
_G0X, _G0Y, _UX, _UY, _L1SQ, _L1L2, _RMAX, _RMIN, _SMIN, _SMAX = range(10)


# -- inputs ------------------------------------------------------------------------------------
def geometry(robot: Robot, side: float = 0.0) -> tuple[tuple, tuple]:
    """Per-chain constants (10 rows x 3 chains, row-major) and 5 scalars of the criterion, from the robot.

    Scalars: (|d|² below which a chain is degenerate [m²], smallest penalty, 1/L [1/m], 1.0 for the
    negative working mode else 0.0, the accepted sign of det A: ``side`` of
    :meth:`Robot.objective_from_state`, 0.0 for either). Passed as arguments, never as globals, so a
    cached kernel cannot go stale when the robot's constants change.
    """
    k = robot._consts                                          # what chain_state reads, (3,) each
    geo = np.stack([k["g0x"], k["g0y"], k["ux"], k["uy"], k["l1sq"], k["l1sq_minus_l2sq"], k["reach_max"],
                    k["reach_min"], k["stroke_min"], k["stroke_max"]]).astype(np.float64)
    cfg = robot.config
    scalars = (_MIN_DISTANCE ** 2, _MIN_PENALTY, 1.0 / cfg.characteristic_length, 1.0 if cfg.mode_sign < 0 else 0.0,
               _side(side))
    # Tuples, not arrays: passed by value into the per-FE helpers (an array argument costs two
    # atomic reference counts per call).
    return tuple(float(g) for g in geo.ravel()), tuple(float(c) for c in scalars)


def point_arrays(robot: Robot, points) -> tuple[np.ndarray, ...]:
    """Platform joints P_i and offsets R(φ)p_i of optimization points (K, 3): four (3, K) arrays, m.

    Computed by :meth:`Robot.platform_joints` (numpy's sin and cos), as the reference does.
    """
    j = robot.platform_joints(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (j.px, j.py, j.rpx, j.rpy))


def _side(side) -> float:
    """``side`` as the criterion reads it: 1.0, -1.0 or 0.0 (either side), or ValueError."""
    value = float(side)
    if value not in (-1.0, 0.0, 1.0):
        raise ValueError(f"side must be +1, -1 (the sign of det A to accept) or 0 (either); got {side!r}")
    return value


# -- the criterion -----------------------------------------------------------------------------
@jit
def _max(a, b):
    """np.maximum for two floats (NaN propagates)."""
    return a if (a >= b or a != a) else b


@jit
def _min(a, b):
    """np.minimum for two floats (NaN propagates)."""
    return a if (a <= b or a != a) else b


@jit
def _chain(px, py, lam, geo, i, scal):
    """Chain i of Robot.chain_state: (e_x, e_y, b, |d|², feasible) for P_i = (px, py) and λ_i."""
    dx = px - (geo[3 * _G0X + i] + lam * geo[3 * _UX + i])
    dy = py - (geo[3 * _G0Y + i] + lam * geo[3 * _UY + i])
    d2 = dx * dx + dy * dy
    inv = 1.0 / _max(d2, scal[0])
    kk = (geo[3 * _L1L2 + i] + d2) * (0.5 * inv)
    h2 = geo[3 * _L1SQ + i] * inv - kk * kk
    sh = math.sqrt(_max(h2, 0.0))
    if scal[3] != 0.0:
        sh = -sh
    w = 1.0 - kk
    ex = w * dx - sh * dy
    ey = w * dy + sh * dx
    ok = (h2 >= 0.0) and (d2 > scal[0]) and (lam >= geo[3 * _SMIN + i]) and (lam <= geo[3 * _SMAX + i])
    return ex, ey, sh * d2, d2, ok


@jit
def _inverse_condition(c2, c1, c0, feasible):
    """robot._inverse_condition_number for one (c₂, c₁, c₀)."""
    tiny = 1e-300
    usable = c2 > 1e-100
    s = 1.0 / (c2 if usable else 1.0)
    c1 = c1 * (s * s)
    c0 = c0 * (s * s * s)
    rr = math.sqrt(_max((1.0 / 3.0 - c1) * (1.0 / 3.0), 0.0))
    q = c1 * (1.0 / 3.0) - c0 - 2.0 / 27.0
    arg = _min(_max(-q / _max(2.0 * rr * rr * rr, tiny), -1.0), 1.0)
    lam_max = 1.0 / 3.0 + 2.0 * rr * math.cos(math.acos(arg) * (1.0 / 3.0))
    p = c0 / lam_max
    total = (c1 - p) / lam_max
    lam_mid = 0.5 * (total + math.sqrt(_max(total * total - 4.0 * p, 0.0)))
    lam_min = _min(p / _max(lam_mid, tiny), lam_mid)
    ratio = math.sqrt(_min(_max(lam_min / lam_max, 0.0), 1.0))
    if feasible and usable and math.isfinite(ratio):
        return ratio
    return 0.0


@jit
def _violation(d2, lam, geo, i):
    """Reach and stroke violation of chain i, m (np.nan_to_num(nan=1e3) included)."""
    d = math.sqrt(d2)
    v = (_max(d - geo[3 * _RMAX + i], 0.0) + _max(geo[3 * _RMIN + i] - d, 0.0)
         + _max(lam - geo[3 * _SMAX + i], 0.0) + _max(geo[3 * _SMIN + i] - lam, 0.0))
    if v != v:
        return 1e3
    if v == math.inf:
        return np.finfo(np.float64).max
    return v


@jit
def _objective(l0, l1, l2, pt, geo, scal):
    """Penalised criterion for λ = (l0, l1, l2) at one point: f = 1/κ(J_h) if feasible, else -violation.

    With ``scal[4]`` = ±1 a feasible point whose det M does not have that sign scores -(f + 1e-12).

    ``pt`` = (P_x, P_y, (Rp)_x, (Rp)_y) of the point, chain by chain (see _point). Scalars and tuples
    only, so a call costs no reference counting.
    """
    ex0, ey0, b0, d20, ok0 = _chain(pt[0], pt[3], l0, geo, 0, scal)
    ex1, ey1, b1, d21, ok1 = _chain(pt[1], pt[4], l1, geo, 1, scal)
    ex2, ey2, b2, d22, ok2 = _chain(pt[2], pt[5], l2, geo, 2, scal)
    inv_length = scal[2]
    # Rows of M = diag(β) A D⁻¹, β_i = b_{i+1} b_{i+2}.
    beta0, beta1, beta2 = b1 * b2, b2 * b0, b0 * b1
    r00, r10, r20 = beta0 * ex0, beta0 * ey0, beta0 * (pt[6] * ey0 - pt[9] * ex0) * inv_length
    r01, r11, r21 = beta1 * ex1, beta1 * ey1, beta1 * (pt[7] * ey1 - pt[10] * ex1) * inv_length
    r02, r12, r22 = beta2 * ex2, beta2 * ey2, beta2 * (pt[8] * ey2 - pt[11] * ex2) * inv_length
    c2 = ((r00 * r00 + r10 * r10 + r20 * r20) + (r01 * r01 + r11 * r11 + r21 * r21)
          + (r02 * r02 + r12 * r12 + r22 * r22))
    # Cofactors: row i+1 × row i+2.
    x0, y0, z0 = r11 * r22 - r21 * r12, r21 * r02 - r01 * r22, r01 * r12 - r11 * r02
    x1, y1, z1 = r12 * r20 - r22 * r10, r22 * r00 - r02 * r20, r02 * r10 - r12 * r00
    x2, y2, z2 = r10 * r21 - r20 * r11, r20 * r01 - r00 * r21, r00 * r11 - r10 * r01
    c1 = (x0 * x0 + y0 * y0 + z0 * z0) + (x1 * x1 + y1 * y1 + z1 * z1) + (x2 * x2 + y2 * y2 + z2 * z2)
    det = r00 * x0 + r10 * y0 + r20 * z0
    feasible = ok0 and ok1 and ok2
    f = _inverse_condition(c2, c1, det * det, feasible)
    if feasible:
        if scal[4] != 0.0 and not det * scal[4] > 0.0:
            return -(f + scal[1])
        return f
    v = _violation(d20, l0, geo, 0) + _violation(d21, l1, geo, 1) + _violation(d22, l2, geo, 2)
    return -_max(v, scal[1])


@jit(inline=True)
def _point(px, py, rpx, rpy, k):
    """Point k of the (3, K) point arrays as one 12-tuple (P_x, P_y, (Rp)_x, (Rp)_y, each per chain)."""
    return (px[0, k], px[1, k], px[2, k], py[0, k], py[1, k], py[2, k],
            rpx[0, k], rpx[1, k], rpx[2, k], rpy[0, k], rpy[1, k], rpy[2, k])


@jit(inline=True)
def _lambdas(q, free):
    """λ (3 floats) from q_r (r,): the free actuators take q, the locked ones stay 0."""
    lam0, lam1, lam2 = 0.0, 0.0, 0.0
    for j in range(free.size):
        if free[j] == 0:
            lam0 = q[j]
        elif free[j] == 1:
            lam1 = q[j]
        else:
            lam2 = q[j]
    return lam0, lam1, lam2


@jit
def _criterion_matrix(Q, free, geo, scal, px, py, rpx, rpy):
    """The penalised criterion for settings Q (S, r) at every point: (S, K)."""
    n, K = Q.shape[0], px.shape[1]
    out = np.empty((n, K))
    for s in range(n):
        l0, l1, l2 = _lambdas(Q[s], free)
        for k in range(K):
            out[s, k] = _objective(l0, l1, l2, _point(px, py, rpx, rpy, k), geo, scal)
    return out


# -- straight segments in (x, y, φ, λ), for the reconfiguration search -------------------------------
@jit
def _segment_prefix(a, b, n, geo, scal, pj, floor):
    """Leading samples a + (b - a)·k/n, k = 0..n, of a segment in (x, y, φ, λ₁, λ₂, λ₃) that are safe.

    Safe: feasible, on the side ``scal[4]`` of det A (when not 0) and criterion ≥ ``floor`` and > 0.
    ``pj`` = the platform joints p_i in the platform frame, (p₁x, p₂x, p₃x, p₁y, p₂y, p₃y), m. Returns
    the count of safe samples before the first unsafe one (n + 1: the whole segment is safe).
    """
    inv = 1.0 / n
    for k in range(n + 1):
        t = k * inv
        x = a[0] + t * (b[0] - a[0])
        y = a[1] + t * (b[1] - a[1])
        phi = a[2] + t * (b[2] - a[2])
        l0 = a[3] + t * (b[3] - a[3])
        l1 = a[4] + t * (b[4] - a[4])
        l2 = a[5] + t * (b[5] - a[5])
        c, s = math.cos(phi), math.sin(phi)
        rx0, rx1, rx2 = pj[0] * c - pj[3] * s, pj[1] * c - pj[4] * s, pj[2] * c - pj[5] * s
        ry0, ry1, ry2 = pj[0] * s + pj[3] * c, pj[1] * s + pj[4] * c, pj[2] * s + pj[5] * c
        pt = (x + rx0, x + rx1, x + rx2, y + ry0, y + ry1, y + ry2, rx0, rx1, rx2, ry0, ry1, ry2)
        f = _objective(l0, l1, l2, pt, geo, scal)
        if not (f >= floor and f > 0.0):
            return k
    return n + 1


def segment_prefix(a: np.ndarray, b: np.ndarray, n: int, geo: tuple, scal: tuple, pj: tuple, floor: float) -> int:
    """Compiled :func:`_segment_prefix`: a, b (6,) float64 configurations, n ≥ 1 steps; see there."""
    return int(_segment_prefix(a, b, n, geo, scal, pj, floor))



def warm_up() -> None:
    """Compile (first start) or load from the cache the kernels of this module."""
    rows = np.zeros((10, 3))
    rows[_L1SQ], rows[_SMIN], rows[_SMAX], rows[_RMAX] = 1.0, -1.0, 1.0, 2.0
    geo, scal = tuple(float(g) for g in rows.ravel()), (1e-24, 1e-12, 1.0, 0.0, 0.0)
    segment_prefix(np.zeros(6), np.ones(6), 2, geo, scal, (0.0,) * 6, 0.0)
