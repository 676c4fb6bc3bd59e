"""Compiled fitness F(O, q) (numba), the twin of the numpy reference PathObjective.

:class:`~prrr_planner.core.optimize.fitness.PathObjective` with ``block_growth=1``, one particle and one
optimization point at a time (the early-terminating form of Sec. III-C stops a particle as soon as its running
minimum falls to its personal best). The criterion at one point is :func:`kinematics.compiled.objective`.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from ..kinematics.compiled import fmin, objective
from ..kinematics.geometry import as_geometry, check_side, kernel_geometry
from ..kinematics.robot import Robot
from .spso import Evaluated


def point_arrays(robot: Robot, points) -> tuple[np.ndarray, ...]:
    """Platform joints P_i and offsets R(φ)p_i of optimization points (K, 3): four (3, K) arrays, m.

    Computed by :meth:`Robot.platform_joints` (numpy's sin and cos), as the reference does.
    """
    j = robot.platform_joints(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (j.px, j.py, j.rpx, j.rpy))


@jit(inline=True)
def _point(px, py, rpx, rpy, k):
    """Point k of the (3, K) point arrays: (P_x, P_y, (Rp)_x, (Rp)_y) per chain, as objective() reads it."""
    return ((px[0, k], py[0, k], rpx[0, k], rpy[0, k]), (px[1, k], py[1, k], rpx[1, k], rpy[1, k]),
            (px[2, k], py[2, k], rpx[2, k], rpy[2, k]))


@jit(inline=True)
def _lambdas(q, free):
    """λ (3-tuple) from q_r (r,): the free actuators take q, the locked ones stay 0."""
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
def criterion_matrix(Q, free, geometry, side, px, py, rpx, rpy):
    """The penalised criterion for settings Q (S, r) at every point: (S, K)."""
    geo = as_geometry(geometry)
    n, K = Q.shape[0], px.shape[1]
    out = np.empty((n, K))
    for s in range(n):
        lam = _lambdas(Q[s], free)
        for k in range(K):
            out[s, k] = objective(lam, _point(px, py, rpx, rpy, k), geo, side)
    return out


# -- the fitness F(O, q) (negated, for the minimiser) ---------------------------------------------
@jit
def _fitness_full(Q, n, free, geometry, side, px, py, rpx, rpy, values, cost, score):
    """Unchanged fitness of the first n rows of Q: values = -min over all K points; score = min over particles."""
    geo = as_geometry(geometry)
    K = px.shape[1]
    for k in range(K):
        score[k] = math.inf
    for s in range(n):
        lam = _lambdas(Q[s], free)
        running = math.inf
        for k in range(K):
            f = objective(lam, _point(px, py, rpx, rpy, k), geo, side)
            running = fmin(running, f)
            score[k] = fmin(score[k], f)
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
def _fitness_early(Q, n, free, geometry, side, px, py, rpx, rpy, bound, values, cost, score, order, seen, acc):
    """Early-terminating fitness (Sec. III-C), one particle at a time, one point at a time.

    Points in ascending order of ``score`` (worst first, ``order`` is updated to it); particle s
    stops as soon as its running minimum f is ≤ -bound[s] (it cannot improve its personal best any
    more) and is charged the points it evaluated. A point's score becomes the minimum over the
    particles that reached it.
    """
    geo = as_geometry(geometry)
    K = px.shape[1]
    _sort_order(order, score)
    for k in range(K):
        seen[k] = False
        acc[k] = math.inf
    for s in range(n):
        lam = _lambdas(Q[s], free)
        floor = -bound[s]
        running = math.inf
        j = 0
        while j < K:
            k = order[j]
            f = objective(lam, _point(px, py, rpx, rpy, k), geo, side)
            running = fmin(running, f)
            acc[k] = fmin(acc[k], f)
            seen[k] = True
            j += 1
            if not running > floor:
                break
        values[s] = -running
        cost[s] = j
    for k in range(K):
        if seen[k]:
            score[k] = acc[k]


class CompiledObjective:
    """The compiled fitness behind the interface of :class:`~prrr_planner.core.optimize.fitness.PathObjective`.

    For :func:`~prrr_planner.core.optimize.spso.spso` (numpy loop, compiled fitness) and for tests; behaves as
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
        self._geo, self._side = kernel_geometry(robot), check_side(side)
        self._free = np.asarray(robot.free_actuators, dtype=np.int64)
        self._points = point_arrays(robot, self.points)
        self._score = np.zeros(len(self.points))
        self._order = np.arange(len(self.points))

    def criterion(self, q) -> np.ndarray:
        """Penalised criterion f at every point for settings q (S, r): shape (S, K)."""
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        return criterion_matrix(Q, self._free, self._geo, self._side, *self._points)

    def __call__(self, q, bound=None):
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=np.float64)))
        n = len(Q)
        values, cost = np.empty(n), np.empty(n, dtype=np.int64)
        if not self.early or bound is None:
            _fitness_full(Q, n, self._free, self._geo, self._side, *self._points, values, cost, self._score)
        else:
            K = len(self.points)
            _fitness_early(Q, n, self._free, self._geo, self._side, *self._points,
                           np.ascontiguousarray(bound, dtype=np.float64), values, cost, self._score,
                           self._order, np.empty(K, dtype=np.bool_), np.empty(K))
        self.evaluations += int(cost.sum())
        return Evaluated(values, cost)


