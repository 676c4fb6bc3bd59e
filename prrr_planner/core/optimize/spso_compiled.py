"""Compiled SPSO-2011 (numba) over the path objective, the twin of the numpy reference.

:func:`~prrr_planner.core.optimize.spso.spso` step for step (initialise, topology, best informants, move,
confine, accept, stop rules), drawing the same numbers from the same ``numpy.random.Generator``: the same q_r,
FEs and iterations as ``spso(PathObjective(..., block_growth=1), ...)``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..jit import jit, objmode
from ..kinematics.geometry import as_geometry, check_side, kernel_geometry, warm_up_geometry
from ..kinematics.robot import Robot
from .fitness_compiled import _fitness_early, _fitness_full, point_arrays
from .spso import C, SPSOResult, W, check_arguments

# Stop codes of _spso_kernel.
_RUNNING, _BUDGET, _TIME, _STAGNATION = 0, 1, 2, 3
_NO_LIMIT = np.iinfo(np.int64).max


# -- SPSO-2011, step by step as core/optimize/spso.py ---------------------------------------------------------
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
                 p_link, early, coef, free, geometry, side, px, py, rpx, rpy):
    """SPSO-2011 over the path objective; returns (x, value, evaluations, iterations, reached, stop code).

    ``budget`` is the FE budget (int64 max for none); ``time_budget`` < 0 and ``stagnation`` < 0
    switch those rules off; ``start`` is the ``time.perf_counter()`` the time budget counts from.
    """
    geo = as_geometry(geometry)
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
    _fitness_full(x, size, free, geo, side, px, py, rpx, rpy, values, cost, score)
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
            _fitness_early(x, n, free, geo, side, px, py, rpx, rpy, pf, values, cost, score, order, seen, acc)
        else:
            _fitness_full(x, n, free, geo, side, px, py, rpx, rpy, values, cost, score)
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
                  stagnation_tol: float = 0.0, informants: int = 3, rng=None, side: float = 0.0,
                  bounds=None) -> SPSOResult:
    """Minimise -F(O, q_r) over the robot's stroke box (or ``bounds``) with the compiled SPSO-2011.

    Same result as ``spso(PathObjective(robot, points, early=early, block_growth=1),
    bounds or robot.stroke_bounds(), bounded=early, ...)`` with the same arguments and generator state.

    Parameters
    ----------
    robot : the robot, with the redundancy r of q_r.
    points : (K, 3) optimization points (x [m], y [m], φ [rad]).
    early : early-terminating fitness (Sec. III-C) instead of the unchanged one.
    swarm_size, max_evaluations, target, time_budget, stagnation, stagnation_tol, informants, rng :
        as for :func:`~prrr_planner.core.optimize.spso.spso` (``target`` on -F, ``time_budget`` in s).
    side : accepted sign of det A (+1, -1) or 0 for either, as in :meth:`Robot.objective_from_state`.
    bounds : (r, 2) the box of q_r searched, m; None for ``robot.stroke_bounds()``.

    Returns
    -------
    SPSOResult
        ``x`` (r,) q_r in m, ``value`` = -F, FEs and iterations as the reference counts them.
    """
    start = time.perf_counter()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        raise ValueError("optimize_path needs at least one optimization point")
    box = robot.stroke_bounds() if bounds is None else bounds
    lo, hi, size, budget = check_arguments(box, swarm_size, max_evaluations, target, time_budget, stagnation)
    rng = np.random.default_rng(rng)
    p_link = 1.0 - (1.0 - 1.0 / size) ** informants
    geo = kernel_geometry(robot)
    free = np.asarray(robot.free_actuators, dtype=np.int64)
    x, value, evaluations, iterations, reached, code = _spso_kernel(
        rng, lo, hi, size, _NO_LIMIT if budget == math.inf else int(budget), target is not None,
        0.0 if target is None else float(target), -1.0 if time_budget is None else float(time_budget), start,
        -1 if stagnation is None else int(stagnation), float(stagnation_tol), float(p_link), bool(early),
        np.array([W, C]), free, geo, check_side(side), *point_arrays(robot, pts))
    if reached:
        message = f"target {target} reached"
    else:
        message = {_BUDGET: f"FE budget of {budget} reached",
                   _TIME: f"time budget of {0.0 if time_budget is None else time_budget * 1e3:.1f} ms reached",
                   _STAGNATION: f"no improvement in {stagnation} iterations"}[int(code)]
    success = bool(reached) if target is not None else True
    return SPSOResult(x, float(value), int(evaluations), int(iterations), success, message)


def warm_up() -> None:
    """Compile (first start) or load from the cache the optimizer kernels, with tiny inputs of real types."""
    pts = tuple(np.full((3, 2), 0.5) for _ in range(4))
    free = np.array([0], dtype=np.int64)
    rng = np.random.default_rng(0)
    lo, hi = np.array([-0.1]), np.array([0.1])
    for early in (False, True):
        _spso_kernel(rng, lo, hi, 4, 40, True, -2.0, 1.0, time.perf_counter(), 2, 0.0, 0.5, early,
                     np.array([W, C]), free, warm_up_geometry(), 0.0, *pts)
