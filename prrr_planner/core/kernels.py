"""Compiled hot path (numba): the criterion, the early-terminating fitness, SPSO-2011 and the greedy cover.

Each kernel is the numpy reference written out one scalar at a time, with the same operations in the
same order, so that it rounds as the reference does:

* criterion: :meth:`Robot.chain_state`, :meth:`Robot.dexterity_from_state`,
  ``robot._inverse_condition_number`` and the penalty of :meth:`Robot.objective_from_state`;
* fitness: :class:`~prrr_planner.core.fitness.PathObjective` with ``block_growth=1``: the
  early-terminating form walks each particle over the optimization points one at a time, worst
  first (ascending values of the previous call), and stops as soon as its running minimum falls to
  its personal best (Sec. III-C) — per particle, as the paper states it; the FE counts are those of
  the reference;
* optimizer: :func:`~prrr_planner.core.spso.spso` step for step (initialise, topology, best
  informants, move, confine, accept, stop rules), drawing the same numbers from the same
  ``numpy.random.Generator`` (numba draws numpy's stream for ``random`` and ``standard_normal``);
* cover: the dense greedy of :func:`~prrr_planner.core.cover.greedy_cover` (integers: exact).

So :func:`optimize_path` returns bitwise the same q_r, FEs and iterations as ``spso(PathObjective(...,
block_growth=1), ...)``. Criterion values agree bitwise where numpy's ``arccos`` is the C library's;
on CPUs with AVX-512 numpy uses its own vectorised ``arccos``, which differs from libm's in the last
bit for ~9 % of arguments, and F may then differ by an ulp (q_r depends on F only through
comparisons, which such a difference has not flipped in any test; ``NPY_DISABLE_CPU_FEATURES=X86_V4``
makes numpy use libm's).

All kernels are compiled once per user and cached (see :mod:`~prrr_planner.core.jit`); call
:func:`warm_up` at start-up so that the first plan does not pay for compiling or loading them.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from . import jit as _jit
from .jit import KernelWarning, jit, objmode
from .robot import _MIN_DISTANCE, _MIN_PENALTY, Robot
from .spso import C, SPSOResult, W, check_arguments

# Rows of the per-chain geometry (10 rows x 3 chains, a flat tuple) handed to the kernels (see geometry()).
_G0X, _G0Y, _UX, _UY, _L1SQ, _L1L2, _RMAX, _RMIN, _SMIN, _SMAX = range(10)
# Stop codes of _spso_kernel.
_RUNNING, _BUDGET, _TIME, _STAGNATION = 0, 1, 2, 3
_NO_LIMIT = np.iinfo(np.int64).max


def available() -> bool:
    """Whether numba imported, i.e. the compiled kernels can run."""
    return _jit.numba is not None


_warned = False


def use_compiled(requested: bool = True) -> bool:
    """Whether to run the compiled kernels: ``requested`` and available; warns once if not available."""
    global _warned
    if not requested:
        return False
    if available():
        return True
    if not _warned:
        _warned = True
        warnings.warn(f"prrr_planner: numba is not available ({_jit.IMPORT_ERROR}); planning with the "
                      "numpy reference, several times slower (pip install 'numba>=0.60')",
                      KernelWarning, stacklevel=2)
    return False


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


# -- the fitness F(O, q) (negated, for the minimiser) ---------------------------------------------
@jit
def _fitness_full(Q, n, free, geo, scal, px, py, rpx, rpy, values, cost, score):
    """Unchanged fitness of the first n rows of Q: values = -min over all K points; score = min over particles."""
    K = px.shape[1]
    for k in range(K):
        score[k] = math.inf
    for s in range(n):
        l0, l1, l2 = _lambdas(Q[s], free)
        running = math.inf
        for k in range(K):
            f = _objective(l0, l1, l2, _point(px, py, rpx, rpy, k), geo, scal)
            running = _min(running, f)
            score[k] = _min(score[k], f)
        values[s] = -running
        cost[s] = K


@jit
def _sort_order(order, score):
    """Reorder ``order`` (a permutation of 0..K-1) to np.argsort(score, kind='stable'), in place.

    Insertion sort by the key (score[i], i), a total order for scores without NaN (the criterion
    never returns NaN): the result does not depend on the starting permutation, and from the
    previous call's order, which the scores change little, it takes about K steps.
    """
    for j in range(1, order.size):
        item = order[j]
        key = score[item]
        i = j - 1
        while i >= 0 and (score[order[i]] > key or (score[order[i]] == key and order[i] > item)):
            order[i + 1] = order[i]
            i -= 1
        order[i + 1] = item


@jit
def _fitness_early(Q, n, free, geo, scal, px, py, rpx, rpy, bound, values, cost, score, order, seen, acc):
    """Early-terminating fitness (Sec. III-C), one particle at a time, one point at a time.

    Points in ascending order of ``score`` (worst first, ``order`` is updated to it); particle s
    stops as soon as its running minimum f is ≤ -bound[s] (it cannot improve its personal best any
    more) and is charged the points it evaluated. A point's score becomes the minimum over the
    particles that reached it.
    """
    K = px.shape[1]
    _sort_order(order, score)
    for k in range(K):
        seen[k] = False
        acc[k] = math.inf
    for s in range(n):
        l0, l1, l2 = _lambdas(Q[s], free)
        floor = -bound[s]
        running = math.inf
        j = 0
        while j < K:
            k = order[j]
            f = _objective(l0, l1, l2, _point(px, py, rpx, rpy, k), geo, scal)
            running = _min(running, f)
            acc[k] = _min(acc[k], f)
            seen[k] = True
            j += 1
            if not running > floor:
                break
        values[s] = -running
        cost[s] = j
    for k in range(K):
        if seen[k]:
            score[k] = acc[k]


# -- SPSO-2011, step by step as core/spso.py ---------------------------------------------------------
@jit
def _informant_links(rng, links, n, p_link):
    """Adaptive random topology on the first n particles: links[m, s] = m informs s."""
    for m in range(n):
        for s in range(n):
            links[m, s] = rng.random() < p_link
    for s in range(n):
        links[s, s] = True


@jit
def _best_informants(links, pf, n, g):
    """g[s] = argmin over the informants m of s of pf[m] (first on ties)."""
    for s in range(n):
        best = 0
        value = pf[0] if links[0, s] else math.inf
        for m in range(1, n):
            candidate = pf[m] if links[m, s] else math.inf
            if candidate < value:
                best, value = m, candidate
        g[s] = best


@jit
def _move(rng, x, v, p, g, n, coef, direction, u, offset):
    """One SPSO-2011 move of the first n particles (draws S·D normals, then S uniforms)."""
    D = x.shape[1]
    w, c = coef[0], coef[1]
    for s in range(n):
        for d in range(D):
            direction[s, d] = rng.standard_normal()
    for s in range(n):
        u[s] = rng.random()
    for s in range(n):
        own = g[s] == s
        radius2 = 0.0
        norm2 = 0.0
        for d in range(D):
            xd = x[s, d]
            pp = xd + c * (p[s, d] - xd)
            if own:
                centre = 0.5 * (xd + pp)
            else:
                centre = (xd + pp + (xd + c * (p[g[s], d] - xd))) * (1.0 / 3.0)
            offset[d] = centre - xd
            if d == 0:
                radius2 = offset[d] * offset[d]
                norm2 = direction[s, d] * direction[s, d]
            else:
                radius2 = radius2 + offset[d] * offset[d]
                norm2 = norm2 + direction[s, d] * direction[s, d]
        scale = math.sqrt(radius2) * u[s] / math.sqrt(norm2)
        for d in range(D):
            v[s, d] = w * v[s, d] + offset[d] + scale * direction[s, d]
            x[s, d] = x[s, d] + v[s, d]


@jit
def _confine(x, v, lo, hi, n):
    """Clamp to the box; v ← -v/2 in each coordinate that left it."""
    for s in range(n):
        for d in range(x.shape[1]):
            if x[s, d] < lo[d]:
                x[s, d] = lo[d]
                v[s, d] = -0.5 * v[s, d]
            elif x[s, d] > hi[d]:
                x[s, d] = hi[d]
                v[s, d] = -0.5 * v[s, d]


@jit
def _argmin(a, n):
    best = 0
    for i in range(1, n):
        if a[i] < a[best]:
            best = i
    return best


@jit
def _now():
    with objmode(t="float64"):
        t = time.perf_counter()
    return t


@jit
def _spso_kernel(rng, lo, hi, size, budget, has_target, target, time_budget, start, stagnation, stagnation_tol,
                 p_link, early, coef, free, geo, scal, px, py, rpx, rpy):
    """SPSO-2011 over the path objective; returns (x, value, evaluations, iterations, reached, stop code).

    ``budget`` is the FE budget (int64 max for none); ``time_budget`` < 0 and ``stagnation`` < 0
    switch those rules off; ``start`` is the ``time.perf_counter()`` the time budget counts from.
    """
    D, K = lo.size, px.shape[1]
    x = np.empty((size, D))
    for s in range(size):
        for d in range(D):
            x[s, d] = lo[d] + (hi[d] - lo[d]) * rng.random()
    v = np.empty((size, D))
    for s in range(size):
        for d in range(D):
            low = lo[d] - x[s, d]
            v[s, d] = low + ((hi[d] - x[s, d]) - low) * rng.random()
    values = np.empty(size)
    cost = np.empty(size, dtype=np.int64)
    score = np.empty(K)
    _fitness_full(x, size, free, geo, scal, px, py, rpx, rpy, values, cost, score)
    # The initial evaluations count; if the budget is smaller than the swarm, keep what fits.
    n = 0
    spent = 0
    while n < size and spent + cost[n] <= budget:
        spent += cost[n]
        n += 1
    if n == 0:
        n, spent = 1, cost[0]
    evaluations = spent
    p = x.copy()
    pf = values.copy()
    best = _argmin(pf, n)
    reached = False
    if has_target and pf[best] <= target:
        reached = True
        spent = 0
        for s in range(n):
            spent += cost[s]
            if values[s] <= target:
                break
        evaluations = spent
    links = np.zeros((size, size), dtype=np.bool_)
    g = np.empty(size, dtype=np.int64)
    direction = np.empty((size, D))
    u = np.empty(size)
    offset = np.empty(D)
    seen = np.empty(K, dtype=np.bool_)
    acc = np.empty(K)
    order = np.arange(K)
    iterations, since_improvement, rebuild, code = 0, 0, True, _RUNNING
    while not reached:
        if evaluations >= budget:
            code = _BUDGET
            break
        if time_budget >= 0.0 and _now() - start >= time_budget:
            code = _TIME
            break
        if stagnation >= 0 and since_improvement >= stagnation:
            code = _STAGNATION
            break
        iterations += 1
        if rebuild:
            _informant_links(rng, links, n, p_link)
        _best_informants(links, pf, n, g)
        _move(rng, x, v, p, g, n, coef, direction, u, offset)
        _confine(x, v, lo, hi, n)
        if early:
            _fitness_early(x, n, free, geo, scal, px, py, rpx, rpy, pf, values, cost, score, order, seen, acc)
        else:
            _fitness_full(x, n, free, geo, scal, px, py, rpx, rpy, values, cost, score)
        # accept: count FEs in particle order, stop counting past the budget or after a target hit.
        spent = evaluations
        last = -1
        for s in range(n):
            spent += cost[s]
            if spent > budget:
                break
            last = s
            if has_target and values[s] <= target:
                reached = True
                break
        for s in range(last + 1):
            if values[s] < pf[s]:
                pf[s] = values[s]
                for d in range(D):
                    p[s, d] = x[s, d]
        if last >= 0:
            for s in range(last + 1):
                evaluations += cost[s]
        else:
            evaluations = budget
        new_best = _argmin(pf, n)
        gain = pf[best] - pf[new_best]
        rebuild = not gain > 0.0
        since_improvement = 0 if gain > stagnation_tol else since_improvement + 1
        best = new_best
    return p[best].copy(), pf[best], evaluations, iterations, reached, code


def optimize_path(robot: Robot, points, *, early: bool, swarm_size: int = 40, max_evaluations: int | None = None,
                  target: float | None = None, time_budget: float | None = None, stagnation: int | None = None,
                  stagnation_tol: float = 0.0, informants: int = 3, rng=None, side: float = 0.0) -> SPSOResult:
    """Minimise -F(O, q_r) over the robot's stroke box with the compiled SPSO-2011.

    Same result as ``spso(PathObjective(robot, points, early=early, block_growth=1),
    robot.stroke_bounds(), bounded=early, ...)`` with the same arguments and generator state.

    Parameters
    ----------
    robot : the robot, with the redundancy r of q_r.
    points : (K, 3) optimization points (x [m], y [m], φ [rad]).
    early : early-terminating fitness (Sec. III-C) instead of the unchanged one.
    swarm_size, max_evaluations, target, time_budget, stagnation, stagnation_tol, informants, rng :
        as for :func:`~prrr_planner.core.spso.spso` (``target`` on -F, ``time_budget`` in s).
    side : accepted sign of det A (+1, -1) or 0 for either, as in :meth:`Robot.objective_from_state`.

    Returns
    -------
    SPSOResult
        ``x`` (r,) q_r in m, ``value`` = -F, FEs and iterations as the reference counts them.
    """
    start = time.perf_counter()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError("optimize_path needs at least one optimization point")
    lo, hi, size, budget = check_arguments(robot.stroke_bounds(), swarm_size, max_evaluations, target,
                                           time_budget, stagnation)
    rng = np.random.default_rng(rng)
    p_link = 1.0 - (1.0 - 1.0 / size) ** informants
    geo, scal = geometry(robot, side)
    free = np.asarray(robot.free_actuators, dtype=np.int64)
    x, value, evaluations, iterations, reached, code = _spso_kernel(
        rng, lo, hi, size, _NO_LIMIT if budget == math.inf else int(budget), target is not None,
        0.0 if target is None else float(target), -1.0 if time_budget is None else float(time_budget), start,
        -1 if stagnation is None else int(stagnation), float(stagnation_tol), float(p_link), bool(early),
        np.array([W, C]), free, geo, scal, *point_arrays(robot, pts))
    if reached:
        message = f"target {target} reached"
    else:
        message = {_BUDGET: f"FE budget of {budget} reached",
                   _TIME: f"time budget of {0.0 if time_budget is None else time_budget * 1e3:.1f} ms reached",
                   _STAGNATION: f"no improvement in {stagnation} iterations"}[int(code)]
    success = bool(reached) if target is not None else True
    return SPSOResult(x, float(value), int(evaluations), int(iterations), success, message)


class CompiledObjective:
    """The compiled fitness behind the interface of :class:`~prrr_planner.core.fitness.PathObjective`.

    For :func:`~prrr_planner.core.spso.spso` (numpy loop, compiled fitness) and for tests; behaves as
    ``PathObjective(robot, points, early=early, block_growth=1)``.

    Parameters
    ----------
    robot : the robot, with the redundancy r of q_r.
    points : (K, 3) optimization points (x, y, φ), m and rad.
    early : early-terminating form (uses ``bound``, the personal bests).
    side : accepted sign of det A (+1, -1) or 0 for either (see :meth:`Robot.objective_from_state`).
    """

    def __init__(self, robot: Robot, points, early: bool = False, side: float = 0.0):
        self.robot = robot
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(self.points) == 0:
            raise ValueError("CompiledObjective needs at least one optimization point")
        self.early = bool(early)
        self.evaluations = 0
        self._geo, self._scal = geometry(robot, side)
        self._free = np.asarray(robot.free_actuators, dtype=np.int64)
        self._points = point_arrays(robot, self.points)
        self._score = np.zeros(len(self.points))
        self._order = np.arange(len(self.points))

    @property
    def bounded(self) -> bool:
        return self.early

    def criterion(self, q) -> np.ndarray:
        """Penalised criterion f at every point for settings q (S, r): shape (S, K)."""
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        return _criterion_matrix(Q, self._free, self._geo, self._scal, *self._points)

    def __call__(self, q, bound=None):
        from .spso import Evaluated
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        n = len(Q)
        values, cost = np.empty(n), np.empty(n, dtype=np.int64)
        if not self.early or bound is None:
            _fitness_full(Q, n, self._free, self._geo, self._scal, *self._points, values, cost, self._score)
        else:
            K = len(self.points)
            _fitness_early(Q, n, self._free, self._geo, self._scal, *self._points,
                           np.ascontiguousarray(bound, dtype=np.float64), values, cost, self._score,
                           self._order, np.empty(K, dtype=np.bool_), np.empty(K))
        self.evaluations += int(cost.sum())
        return Evaluated(values, cost)


# -- the greedy cover ----------------------------------------------------------------------------
@jit
def _greedy_dense_kernel(by_element, rank, scale):
    """Greedy set cover of a dense (n_elements, n_sets) incidence; keys gain·scale + rank (see cover._keys)."""
    n_elements, n_sets = by_element.shape
    gains = np.zeros(n_sets, dtype=np.int64)
    for e in range(n_elements):               # branch-free row sweeps: LLVM vectorizes them
        row = by_element[e]
        for j in range(n_sets):
            gains[j] += np.int64(row[j])
    for j in range(n_sets):
        gains[j] = gains[j] * scale + rank[j]
    uncovered = np.ones(n_elements, dtype=np.bool_)
    covered_by = np.full(n_elements, -1, dtype=np.int64)
    chosen = np.empty(n_sets, dtype=np.int64)
    picks = 0
    while n_sets > 0:
        j = 0
        for c in range(1, n_sets):
            if gains[c] > gains[j]:
                j = c
        if gains[j] < scale:                  # gain 0: nothing left to cover
            break
        for e in range(n_elements):
            if uncovered[e] and by_element[e, j]:
                uncovered[e] = False
                covered_by[e] = j
                row = by_element[e]
                for c in range(n_sets):       # every set holding e loses one
                    gains[c] -= scale * np.int64(row[c])
        chosen[picks] = j
        picks += 1
    return chosen[:picks].copy(), covered_by


def greedy_cover_dense(incidence: np.ndarray, rank: np.ndarray | None, scale: int) -> tuple[np.ndarray, np.ndarray]:
    """Compiled dense greedy: (chosen (K,), covered_by (n_elements,)) for an (n_sets, n_elements) bool array.

    ``rank`` and ``scale`` are the tie-break keys of ``cover._keys`` (None: no priority).
    """
    by_element = np.ascontiguousarray(np.asarray(incidence, dtype=np.bool_).T)    # a view for path covers
    r = np.zeros(by_element.shape[1], dtype=np.int64) if rank is None else np.ascontiguousarray(rank, np.int64)
    return _greedy_dense_kernel(by_element, r, int(scale))


# -- start-up ------------------------------------------------------------------------------------
def warm_up() -> float:
    """Compile (first start) or load from the cache (later starts) every kernel, with tiny inputs.

    Call it once before a real-time loop starts; afterwards the first plan is as fast as the rest.
    The inputs have the types of real calls, so no kernel compiles again later.

    Returns
    -------
    float
        Seconds it took (0.0 without numba).
    """
    if not available():
        return 0.0
    t0 = time.perf_counter()
    rows = np.zeros((10, 3))
    rows[_L1SQ], rows[_SMIN], rows[_SMAX], rows[_RMAX] = 1.0, -1.0, 1.0, 2.0
    geo, scal = tuple(float(g) for g in rows.ravel()), (1e-24, 1e-12, 1.0, 0.0, 0.0)
    pts = tuple(np.full((3, 2), 0.5) for _ in range(4))
    free = np.array([0], dtype=np.int64)
    rng = np.random.default_rng(0)
    lo, hi = np.array([-0.1]), np.array([0.1])
    for early in (False, True):
        _spso_kernel(rng, lo, hi, 4, 40, True, -2.0, 1.0, time.perf_counter(), 2, 0.0, 0.5, early,
                     np.array([W, C]), free, geo, scal, *pts)
    greedy_cover_dense(np.eye(3, dtype=bool), None, 1)
    segment_prefix(np.zeros(6), np.ones(6), 2, geo, scal, (0.0,) * 6, 0.0)
    return time.perf_counter() - t0
