"""The dexterity criterion f = 1/κ(J_h) and det A of a chain state (numpy, the reference).

The compiled twins are :func:`~prrr_planner.core.kinematics.compiled.dexterity_and_det` and
:func:`~prrr_planner.core.kinematics.compiled.det_a`, which round as these functions do.
"""

from __future__ import annotations

import numpy as np

# Rows of A other than k, in cyclic order: a_{k+1} × a_{k+2} is column k of adj(A).
_NEXT = np.array([1, 2, 0])
_AFTER = np.array([2, 0, 1])


def rows_of_a(st) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns of A chain first, each (3, ...): e_x, e_y and (R p) × e (row i of A = chain i), m and m²."""
    return st.ex, st.ey, st.rpx * st.ey - st.rpy * st.ex


def dexterity_and_det(st, characteristic_length: float) -> tuple[np.ndarray, np.ndarray]:
    """(1/κ(J_h), det M) for a chain state, each shape (...); f = 0 where infeasible or singular.

    det M = (b₀b₁b₂)² det A / L has the sign of det A wherever no chain is at a type-one
    singularity (b_i ≠ 0), and is 0 where one is (f is 0 there too): its sign tells on which side
    of the type-two singularities det A = 0 a configuration lies.

    κ(J_h) = κ(J_h⁻¹) with J_h⁻¹ = B⁻¹ A D⁻¹, D = diag(1, 1, L), and κ is scale
    free, so M = diag(β) A D⁻¹ with β_i = Π_{k≠i} b_k (= b₀b₁b₂ J_h⁻¹) has the same condition
    number and needs neither an inverse nor a division by b_i, which vanishes at type-one
    singularities. The eigenvalues of MᵀM solve x³ - c₂x² + c₁x - c₀ with c₂ = ‖M‖²_F,
    c₁ = ‖adj M‖²_F (the squared cross products of its rows) and c₀ = det(M)².
    """
    a0, a1, a2 = rows_of_a(st)
    b = st.b
    n, m = _NEXT, _AFTER
    beta = b[n] * b[m]
    r0, r1 = beta * a0, beta * a1
    r2 = beta * a2 * (1.0 / characteristic_length)
    c2 = (r0 * r0 + r1 * r1 + r2 * r2).sum(axis=0)
    r0n, r0m, r1n, r1m, r2n, r2m = r0[n], r0[m], r1[n], r1[m], r2[n], r2[m]
    x = r1n * r2m - r2n * r1m                          # row i+1 × row i+2: cofactors of M
    y = r2n * r0m - r0n * r2m
    z = r0n * r1m - r1n * r0m
    c1 = (x * x + y * y + z * z).sum(axis=0)
    det = r0[0] * x[0] + r1[0] * y[0] + r2[0] * z[0]
    return inverse_condition_number(c2, c1, det * det, st.feasible), det


def det_a(st) -> np.ndarray:
    """Det A per configuration of a chain state (rows e_i, (R p_i) × e_i), shape (...), m⁴."""
    a0, a1, a2 = rows_of_a(st)
    return (a0[0] * (a1[1] * a2[2] - a2[1] * a1[2]) - a1[0] * (a0[1] * a2[2] - a2[1] * a0[2])
            + a2[0] * (a0[1] * a1[2] - a1[1] * a0[2]))


def inverse_condition_number(c2, c1, c0, feasible) -> np.ndarray:
    """sqrt(λ_min/λ_max) from the characteristic polynomial x³ - c₂x² + c₁x - c₀ of MᵀM; shape (...).

    The largest root comes from the trigonometric formula; the smallest as c₀/(λ_max λ_mid), which
    stays accurate near a singularity where subtracting roots would not.
    """
    tiny = 1e-300                                          # guards 0/0 without np.errstate (hot path)
    usable = c2 > 1e-100                                   # J' = 0 (or nearly): no direction at all
    s = 1.0 / np.where(usable, c2, 1.0)                    # normalise so that c₂ = 1
    c1 = c1 * (s * s)
    c0 = c0 * (s * s * s)
    # Depressed cubic t³ + Pt + Q with x = 1/3 + t: P = c₁ - 1/3 ≤ 0.
    rr = np.sqrt(np.maximum((1.0 / 3.0 - c1) * (1.0 / 3.0), 0.0))
    q = c1 * (1.0 / 3.0) - c0 - 2.0 / 27.0
    arg = np.minimum(np.maximum(-q / np.maximum(2.0 * rr * rr * rr, tiny), -1.0), 1.0)
    lam_max = 1.0 / 3.0 + 2.0 * rr * np.cos(np.arccos(arg) * (1.0 / 3.0))
    p = c0 / lam_max                                       # λ_mid · λ_min (λ_max ≥ 1/3)
    total = (c1 - p) / lam_max                             # λ_mid + λ_min
    lam_mid = 0.5 * (total + np.sqrt(np.maximum(total * total - 4.0 * p, 0.0)))
    # λ_min ≤ λ_mid always; the clamp matters where both are at rounding level.
    lam_min = np.minimum(p / np.maximum(lam_mid, tiny), lam_mid)
    ratio = np.sqrt(np.minimum(np.maximum(lam_min / lam_max, 0.0), 1.0))
    return np.where(feasible & usable & np.isfinite(ratio), ratio, 0.0)
