"""The objective F(O, q) = min over O of f(o, q) (Eq. 3), unchanged and early-terminating (Sec. III-C).

Both forms are vectorised over the swarm and count FEs exactly: one FE is one f at one (o, q) pair.
For :func:`~prrr_planner.core.optimize.spso.spso`, which minimises, they return -F.

The early-terminating form exploits that PSO only accepts a position that beats the particle's
personal best: the running minimum over the points can only fall, so a particle is closed as soon
as it falls to its personal best. Points are walked worst first (ascending order of their values
in the previous call), in blocks, so that most particles are closed after one point while the
number of numpy calls per iteration stays small. ``block_growth=1`` walks one
point at a time, exactly as in the paper.

This is the readable reference. The compiled form (:mod:`~prrr_planner.core.optimize.fitness_compiled`,
:func:`~prrr_planner.core.optimize.spso_compiled.optimize_path`) walks each particle one point at a time
and returns the same FEs and q_r as ``block_growth=1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics.robot import Robot
from .spso import Evaluated


@dataclass
class PathObjective:
    """-F(O, q) for actuator settings q_r of shape (S, r), over fixed optimization points.

    Parameters
    ----------
    robot : the robot, with the redundancy r of q_r.
    points : (K, 3) optimization points (x, y, φ), m and rad.
    early : use the early-terminating form (needs ``bound``, the personal bests, from the optimizer).
    block_growth : blocks of points the early-terminating form walks: an integer g walks blocks of
        1, g, g², ... points (g = 1: one point at a time, exactly as in the paper); None evaluates the
        worst point and then all others at once. The default 4 keeps most of the FE savings of g = 2
        at the wall time of the unchanged fitness (figures in docs/benchmark.md).
    side : accept only configurations with this sign of det A (+1 or -1; the robot's side of the
        type-two singularities), the other side penalised as in :meth:`Robot.objective_from_state`;
        0 accepts both.

    Attributes
    ----------
    evaluations : total FEs spent so far.
    """

    robot: Robot
    points: np.ndarray
    early: bool = False
    block_growth: int | None = 4
    evaluations: int = 0
    side: float = 0.0
    _prepared: tuple = field(init=False, repr=False)
    _score: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        if len(self.points) == 0:
            raise ValueError("PathObjective needs at least one optimization point")
        if self.block_growth is not None and (int(self.block_growth) != self.block_growth
                                              or self.block_growth < 1):
            raise ValueError("block_growth must be None or an integer >= 1")
        # Platform joints do not depend on q: compute their trigonometry once per path.
        self._prepared = self.robot.platform_joints(self.points).expand()          # (3, 1, K)
        self._score = np.zeros(len(self.points))

    @property
    def bounded(self) -> bool:
        """Whether spso should pass the personal bests (``spso(..., bounded=True)``)."""
        return self.early

    def criterion(self, q: np.ndarray, index: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Penalised criterion f at the points ``index`` for settings q (S, r): shape (S, k)."""
        # (3, S, 1), C-contiguous so that every (3, S, K) temporary is contiguous too (faster ufuncs).
        lam = np.ascontiguousarray(self.robot.lambdas_from_q(np.asarray(q, dtype=np.float64)).T)[:, :, None]
        joints = self._prepared if isinstance(index, slice) else self._prepared.take(index)
        return self.robot.objective_from_state(self.robot.chain_state(joints, lam), self.side)

    def full(self, q: np.ndarray) -> np.ndarray:
        """F(O, q) (not negated) for q (S, r), every point evaluated; counts S·K FEs."""
        f = self.criterion(q)
        self.evaluations += f.size
        self._score = f.min(axis=0)
        return f.min(axis=1)

    def __call__(self, q: np.ndarray, bound: np.ndarray | None = None) -> Evaluated:
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        n, k = len(q), len(self.points)
        if not self.early or bound is None:
            return Evaluated(-self.full(q), np.full(n, k, dtype=np.int64))
        # A particle is closed once its running minimum reaches its personal best -bound.
        floor = -np.asarray(bound, dtype=np.float64)
        order = np.argsort(self._score, kind="stable")            # worst first
        running = np.full(n, np.inf)
        cost = np.zeros(n, dtype=np.int64)
        open_ = np.arange(n)
        start, size = 0, 1
        while start < k and open_.size:
            block = order[start:start + size]
            f = self.criterion(q[open_], block)                   # (open, block)
            running[open_] = np.minimum(running[open_], f.min(axis=1))
            cost[open_] += block.size
            self._score[block] = f.min(axis=0)
            open_ = open_[running[open_] > floor[open_]]
            start += size
            size = k if self.block_growth is None else size * self.block_growth
        self.evaluations += int(cost.sum())
        return Evaluated(-running, cost)
