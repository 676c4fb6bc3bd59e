"""Compiled fitness F(O, q) (numba), the twin of the numpy reference PathObjective.

:class:`~prrr_planner.core.optimize.fitness.PathObjective` with ``block_growth=1``, one particle and one
optimization point at a time (the early-terminating form of Sec. III-C stops a particle as soon as its running
minimum falls to its personal best).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from ..kinematics.compiled import _criterion_matrix, _lambdas, _min, _objective, _point, geometry, point_arrays
from ..kinematics.robot import Robot
from .spso import Evaluated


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


