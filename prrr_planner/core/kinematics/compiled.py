"""Compiled scalar twins of the kinematics (numba), written once for every kernel that needs them.

Each function is the numpy reference written out one scalar at a time, with the same operations in the
same order, so that it rounds as the reference does:

* :func:`platform_joint` and :func:`chain_state`: :meth:`Robot.platform_joints` and :meth:`Robot.chain_state`;
* :func:`inverse_kinematics_rows`: :meth:`Robot.ik_from_state` of :meth:`Robot.state`, pose by pose;
* :func:`dexterity_and_det`, :func:`det_a` and :func:`violation`: the criterion of
  :mod:`~prrr_planner.core.kinematics.criterion`;
* :func:`objective`: :meth:`Robot.objective_from_state` at one point;
* :func:`forward_kinematics`: :func:`~prrr_planner.core.kinematics.forward.forward_kinematics_batch` for one
  configuration.

They read the robot from a :class:`~prrr_planner.core.kinematics.geometry.KernelGeometry`.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from .geometry import as_geometry


@jit(inline=True)
def fmax(a, b):
    """np.maximum for two floats (NaN propagates)."""
    return a if (a >= b or a != a) else b


@jit(inline=True)
def fmin(a, b):
    """np.minimum for two floats (NaN propagates)."""
    return a if (a <= b or a != a) else b


# -- chain state ---------------------------------------------------------------------------------------
@jit(inline=True)
def platform_joint(ch, x, y, c, s):
    """(P_x, P_y, (Rp)_x, (Rp)_y) of one chain at pose (x, y, φ) with c, s = cos φ, sin φ, m."""
    rpx = ch.ppx * c - ch.ppy * s
    rpy = ch.ppx * s + ch.ppy * c
    return x + rpx, y + rpy, rpx, rpy


@jit
def chain_state(px, py, lam, ch, min_d2, negative_mode):
    """One chain of Robot.chain_state: (dx, dy, |d|², e_x, e_y, b, feasible) for P = (px, py) and λ.

    d = P - G [m], e = P - M [m], b = (M - G) × (P - M) [m²]; closed form, see Robot.chain_state.
    """
    dx = px - (ch.g0x + lam * ch.ux)
    dy = py - (ch.g0y + lam * ch.uy)
    d2 = dx * dx + dy * dy
    inv = 1.0 / fmax(d2, min_d2)
    kk = (ch.l1sq_minus_l2sq + d2) * (0.5 * inv)
    h2 = ch.l1sq * inv - kk * kk
    sh = math.sqrt(fmax(h2, 0.0))
    if negative_mode:
        sh = -sh
    w = 1.0 - kk
    ex = w * dx - sh * dy
    ey = w * dy + sh * dx
    ok = (h2 >= 0.0) and (d2 > min_d2) and (lam >= ch.stroke_min) and (lam <= ch.stroke_max)
    return dx, dy, d2, ex, ey, sh * d2, ok


@jit
def inverse_kinematics_rows(poses, lambdas, geometry):
    """Robot.ik_from_state(Robot.state(poses, λ)) one pose at a time: θ (N, 3) [rad] (NaN where infeasible), ok (N,).

    ``poses`` (N, 3) x, y [m], φ [rad]; ``lambdas`` (N, 3) m. θ_i = atan2 of M - G = d - e of chain i.
    """
    geo = as_geometry(geometry)
    n = poses.shape[0]
    theta = np.empty((n, 3))
    ok = np.empty(n, np.bool_)
    ch = geo.chains
    for k in range(n):
        c, s = math.cos(poses[k, 2]), math.sin(poses[k, 2])
        feasible = True
        for i in range(3):
            px, py = platform_joint(ch[i], poses[k, 0], poses[k, 1], c, s)[:2]
            dx, dy, _, ex, ey, _, good = chain_state(px, py, lambdas[k, i], ch[i], geo.min_d2, geo.negative_mode)
            theta[k, i] = math.atan2(dy - ey, dx - ex)
            feasible = feasible and good
        ok[k] = feasible
        if not feasible:
            theta[k, 0] = theta[k, 1] = theta[k, 2] = np.nan
    return theta, ok


# -- the criterion ---------------------------------------------------------------------------------------
@jit
def inverse_condition(c2, c1, c0, feasible):
    """criterion.inverse_condition_number for one (c₂, c₁, c₀)."""
    tiny = 1e-300
    usable = c2 > 1e-100
    s = 1.0 / (c2 if usable else 1.0)
    c1 = c1 * (s * s)
    c0 = c0 * (s * s * s)
    rr = math.sqrt(fmax((1.0 / 3.0 - c1) * (1.0 / 3.0), 0.0))
    q = c1 * (1.0 / 3.0) - c0 - 2.0 / 27.0
    arg = fmin(fmax(-q / fmax(2.0 * rr * rr * rr, tiny), -1.0), 1.0)
    lam_max = 1.0 / 3.0 + 2.0 * rr * math.cos(math.acos(arg) * (1.0 / 3.0))
    p = c0 / lam_max
    total = (c1 - p) / lam_max
    lam_mid = 0.5 * (total + math.sqrt(fmax(total * total - 4.0 * p, 0.0)))
    lam_min = fmin(p / fmax(lam_mid, tiny), lam_mid)
    ratio = math.sqrt(fmin(fmax(lam_min / lam_max, 0.0), 1.0))
    if feasible and usable and math.isfinite(ratio):
        return ratio
    return 0.0


@jit(inline=True)
def _cofactors(r0, r1, r2, n, m):
    """Row n × row m of M (rows (r0, r1, r2) per chain): cofactors of row k = the third chain."""
    return (r1[n] * r2[m] - r2[n] * r1[m], r2[n] * r0[m] - r0[n] * r2[m], r0[n] * r1[m] - r1[n] * r0[m])


@jit
def dexterity_and_det(a0, a1, a2, b, inv_length, feasible):
    """(1/κ(J_h), det M) for rows of A per chain, a0 = e_x, a1 = e_y, a2 = (Rp) × e, and b, each a 3-tuple.

    criterion.dexterity_and_det for one configuration: M = diag(β) A D⁻¹, β_i = b_{i+1} b_{i+2}.
    """
    beta = (b[1] * b[2], b[2] * b[0], b[0] * b[1])
    r0 = (beta[0] * a0[0], beta[1] * a0[1], beta[2] * a0[2])
    r1 = (beta[0] * a1[0], beta[1] * a1[1], beta[2] * a1[2])
    r2 = (beta[0] * a2[0] * inv_length, beta[1] * a2[1] * inv_length, beta[2] * a2[2] * inv_length)
    c2 = ((r0[0] * r0[0] + r1[0] * r1[0] + r2[0] * r2[0]) + (r0[1] * r0[1] + r1[1] * r1[1] + r2[1] * r2[1])
          + (r0[2] * r0[2] + r1[2] * r1[2] + r2[2] * r2[2]))
    x0, y0, z0 = _cofactors(r0, r1, r2, 1, 2)
    x1, y1, z1 = _cofactors(r0, r1, r2, 2, 0)
    x2, y2, z2 = _cofactors(r0, r1, r2, 0, 1)
    c1 = (x0 * x0 + y0 * y0 + z0 * z0) + (x1 * x1 + y1 * y1 + z1 * z1) + (x2 * x2 + y2 * y2 + z2 * z2)
    det = r0[0] * x0 + r1[0] * y0 + r2[0] * z0
    return inverse_condition(c2, c1, det * det, feasible), det


@jit(inline=True)
def det_a(a0, a1, a2):
    """Det A for rows of A per chain (3-tuples a0 = e_x, a1 = e_y, a2 = (Rp) × e), criterion.det_a."""
    return (a0[0] * (a1[1] * a2[2] - a2[1] * a1[2]) - a1[0] * (a0[1] * a2[2] - a2[1] * a0[2])
            + a2[0] * (a0[1] * a1[2] - a1[1] * a0[2]))


@jit
def violation(d2, lam, ch):
    """Reach and stroke violation of one chain, m (np.nan_to_num(nan=1e3) included)."""
    d = math.sqrt(d2)
    v = (fmax(d - ch.reach_max, 0.0) + fmax(ch.reach_min - d, 0.0)
         + fmax(lam - ch.stroke_max, 0.0) + fmax(ch.stroke_min - lam, 0.0))
    if v != v:
        return 1e3
    if v == math.inf:
        return np.finfo(np.float64).max
    return v


@jit
def objective(lam, pt, geo, side):
    """Penalised criterion for λ (3-tuple) at one point: f = 1/κ(J_h) if feasible, else -violation.

    ``pt`` = the point's (P_x, P_y, (Rp)_x, (Rp)_y) per chain (3 4-tuples, see :func:`platform_joint`);
    with ``side`` = ±1 a feasible point whose det M does not have that sign scores -(f + min_penalty).
    """
    ch = geo.chains
    s0 = chain_state(pt[0][0], pt[0][1], lam[0], ch[0], geo.min_d2, geo.negative_mode)
    s1 = chain_state(pt[1][0], pt[1][1], lam[1], ch[1], geo.min_d2, geo.negative_mode)
    s2 = chain_state(pt[2][0], pt[2][1], lam[2], ch[2], geo.min_d2, geo.negative_mode)
    a0, a1 = (s0[3], s1[3], s2[3]), (s0[4], s1[4], s2[4])
    a2 = (pt[0][2] * s0[4] - pt[0][3] * s0[3], pt[1][2] * s1[4] - pt[1][3] * s1[3],
          pt[2][2] * s2[4] - pt[2][3] * s2[3])
    feasible = s0[6] and s1[6] and s2[6]
    f, det = dexterity_and_det(a0, a1, a2, (s0[5], s1[5], s2[5]), geo.inv_length, feasible)
    if feasible:
        if side != 0.0 and not det * side > 0.0:
            return -(f + geo.min_penalty)
        return f
    v = violation(s0[2], lam[0], ch[0]) + violation(s1[2], lam[1], ch[1]) + violation(s2[2], lam[2], ch[2])
    return -fmax(v, geo.min_penalty)


@jit
def singularity_side(x, y, phi, lam, geometry):
    """:meth:`Robot.singularity_side` of one configuration (x, y [m], φ [rad], λ 3-tuple [m]).

    +1.0 or -1.0, the sign of det A where the configuration is feasible with a criterion > 0; else 0.0.
    """
    geo = as_geometry(geometry)
    ch = geo.chains
    c, s = math.cos(phi), math.sin(phi)
    pt = (platform_joint(ch[0], x, y, c, s), platform_joint(ch[1], x, y, c, s), platform_joint(ch[2], x, y, c, s))
    for sign in (1.0, -1.0):
        if objective(lam, pt, geo, sign) > 0.0:      # f on that side, negative on the other or infeasible
            return sign
    return 0.0


# -- forward kinematics ------------------------------------------------------------------------------------
@jit(inline=True)
def elbows(q, geo):
    """Elbows M_i = G_i(λ_i) + l_i1 (cos θ_i, sin θ_i) of joints q = (λ, θ) (6,): (mx, my, cos θ, sin θ) 3-tuples."""
    ch = geo.chains
    c0, c1, c2 = math.cos(q[3]), math.cos(q[4]), math.cos(q[5])
    s0, s1, s2 = math.sin(q[3]), math.sin(q[4]), math.sin(q[5])
    mx = (ch[0].g0x + q[0] * ch[0].ux + ch[0].l1 * c0, ch[1].g0x + q[1] * ch[1].ux + ch[1].l1 * c1,
          ch[2].g0x + q[2] * ch[2].ux + ch[2].l1 * c2)
    my = (ch[0].g0y + q[0] * ch[0].uy + ch[0].l1 * s0, ch[1].g0y + q[1] * ch[1].uy + ch[1].l1 * s1,
          ch[2].g0y + q[2] * ch[2].uy + ch[2].l1 * s2)
    return mx, my, (c0, c1, c2), (s0, s1, s2)


@jit(inline=True)
def _loop_row(ch, x, y, c, s, mx, my):
    """Row (e_x, e_y, (Rp) × e) of A and residual ½(‖P - M‖² - l2²) of one chain at pose (x, y, φ)."""
    rpx = ch.ppx * c - ch.ppy * s
    rpy = ch.ppx * s + ch.ppy * c
    ex = x + rpx - mx
    ey = y + rpy - my
    return ex, ey, rpx * ey - rpy * ex, 0.5 * (ex * ex + ey * ey - ch.l2sq)


@jit(inline=True)
def _worst(r0, r1, r2):
    """2 max |r_i|, or NaN if any is not finite (the reference's ``isfinite(worst)``)."""
    worst = 0.0
    for v in (2.0 * abs(r0), 2.0 * abs(r1), 2.0 * abs(r2)):
        if not math.isfinite(v):
            return np.nan
        if v > worst:
            worst = v
    return worst


@jit(inline=True)
def _newton_step(e0, e1, e2):
    """A⁻¹ r by the adjugate for rows e_i = (a_i0, a_i1, a_i2, r_i); (ok, dx, dy, dφ), ok False if det A ≈ 0."""
    c00 = e1[1] * e2[2] - e1[2] * e2[1]
    c01 = e1[2] * e2[0] - e1[0] * e2[2]
    c02 = e1[0] * e2[1] - e1[1] * e2[0]
    det = e0[0] * c00 + e0[1] * c01 + e0[2] * c02
    if not abs(det) > 1e-300:
        return False, 0.0, 0.0, 0.0
    c10 = e2[1] * e0[2] - e2[2] * e0[1]
    c11 = e2[2] * e0[0] - e2[0] * e0[2]
    c12 = e2[0] * e0[1] - e2[1] * e0[0]
    c20 = e0[1] * e1[2] - e0[2] * e1[1]
    c21 = e0[2] * e1[0] - e0[0] * e1[2]
    c22 = e0[0] * e1[1] - e0[1] * e1[0]
    inv = 1.0 / det
    return (True, (c00 * e0[3] + c10 * e1[3] + c20 * e2[3]) * inv, (c01 * e0[3] + c11 * e1[3] + c21 * e2[3]) * inv,
            (c02 * e0[3] + c12 * e1[3] + c22 * e2[3]) * inv)


@jit(inline=True)
def forward_kinematics(mx, my, x, y, phi, geo):
    """Newton from (x, y, φ) for elbows (mx, my): (converged, x, y, φ, cos φ, sin φ) of the last iterate.

    forward_kinematics_batch for one configuration: geo.fk_max_iterations + 1 residual checks, each
    followed by a step x -= A⁻¹ r while not converged.
    """
    ch = geo.chains
    c, s = math.cos(phi), math.sin(phi)
    for _ in range(geo.fk_max_iterations + 1):
        c, s = math.cos(phi), math.sin(phi)
        e0 = _loop_row(ch[0], x, y, c, s, mx[0], my[0])
        e1 = _loop_row(ch[1], x, y, c, s, mx[1], my[1])
        e2 = _loop_row(ch[2], x, y, c, s, mx[2], my[2])
        worst = _worst(e0[3], e1[3], e2[3])
        if worst != worst:
            break
        if worst < geo.fk_tolerance:
            return True, x, y, phi, c, s
        ok, dx, dy, dp = _newton_step(e0, e1, e2)
        if not ok:
            break
        x, y, phi = x - dx, y - dy, phi - dp
    return False, x, y, phi, c, s


@jit(inline=True)
def wrap_angle(angle):
    """angles.wrap_angle for one float: ``angle`` wrapped to (-π, π], rad."""
    return math.atan2(math.sin(angle), math.cos(angle))
