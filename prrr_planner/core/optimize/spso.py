"""SPSO-2011 (Clerc 2012), vectorised over the swarm, with a scipy-like interface.

:func:`spso` is a thin loop over small steps — :func:`initialise`, :func:`informant_links` (topology),
:func:`best_informants`, :func:`move`, :func:`confine`, :func:`accept` (FE accounting, personal bests)
and :func:`stop_rule` — which :mod:`~prrr_planner.core.optimize.spso_compiled` compiles step for step, in the
same order of draws.

Follows the reference C code ``standard_pso_2011_c/PSO.c``: adaptive random
topology, hypersphere sampling around the centre of gravity G of x, p' and l', confinement by
clamping with v ← -v/2, strict improvement of personal bests. One deliberate difference: the swarm
moves synchronously (all particles use the bests of the previous iteration), which lets numpy
evaluate the whole swarm in one call; the C code updates the bests particle by particle.

The optimizer *minimises*. A fitness may report its own cost in function evaluations (FEs) by
returning :class:`Evaluated`, and may stop evaluating a particle early once it is proven not to
improve that particle's personal best (``bounded=True``, paper Sec. III-C).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

W = 1.0 / (2.0 * math.log(2.0))     # inertia weight w
C = 0.5 + math.log(2.0)             # acceleration c


@dataclass(frozen=True)
class Evaluated:
    """What a fitness returns when it counts its own FEs.

    Attributes
    ----------
    values : (S,) objective values (minimised). With ``bound`` given, a particle stopped early
        may carry any value ≥ its bound.
    evaluations : (S,) int, FEs spent on each particle.
    """

    values: np.ndarray
    evaluations: np.ndarray


@dataclass(frozen=True)
class SPSOResult:
    """Outcome of :func:`spso` (also passed to ``callback`` after each iteration).

    Attributes
    ----------
    x : (D,) best position.    value : its objective value.
    evaluations : FEs spent (up to the particle that reached ``target``, when it was reached).
    iterations : swarm moves after the initialisation.
    success : ``target`` reached, or (without target) a normal stop.
    message : which stopping rule ended the run.
    """

    x: np.ndarray
    value: float
    evaluations: int
    iterations: int
    success: bool
    message: str


def _evaluate(fitness, X, bound) -> tuple[np.ndarray, np.ndarray]:
    out = fitness(X) if bound is None else fitness(X, bound=bound)
    if isinstance(out, Evaluated):
        return np.asarray(out.values, dtype=np.float64), np.asarray(out.evaluations, dtype=np.int64)
    values = np.asarray(out, dtype=np.float64)
    return values, np.ones(len(X), dtype=np.int64)


def _check_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(bounds, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ValueError(f"bounds must have shape (D, 2) of (min, max) rows; got shape {b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b[:, 0] > b[:, 1]):
        raise ValueError("bounds must be finite with min <= max in every row")
    return b[:, 0].copy(), b[:, 1].copy()


# -- the steps of one run; spso_compiled compiles the same steps, in the same order of draws ---------
@dataclass
class Swarm:
    """State of one SPSO run between iterations (mutated in place by the steps below).

    Attributes
    ----------
    x, v : (S, D) positions and velocities.     p, pf : (S, D) personal bests and their (S,) values.
    best : index of the best personal best (the first on ties).
    evaluations : FEs counted so far.     iterations : swarm moves after the initialisation.
    since_improvement : iterations since the best improved by more than ``stagnation_tol``.
    rebuild : draw a new topology before the next move (no strict improvement of the best).
    links : (S, S) bool, links[m, s] = m informs s.
    reached : the target was reached.
    """

    x: np.ndarray
    v: np.ndarray
    p: np.ndarray
    pf: np.ndarray
    best: int
    evaluations: int
    iterations: int = 0
    since_improvement: int = 0
    rebuild: bool = True
    links: np.ndarray | None = None
    reached: bool = False


def initialise(fitness: Callable, lo: np.ndarray, hi: np.ndarray, size: int, budget: float,
               target: float | None, rng: np.random.Generator) -> Swarm:
    """Draw x ~ U(box), v ~ U(box - x), evaluate them (counted) and keep what fits the FE budget.

    Parameters
    ----------
    fitness : the fitness, called once without a bound.
    lo, hi : (D,) box.     size : S.     budget : FE budget (``math.inf`` for none).
    target : stop value or None.     rng : the run's generator.
    """
    x = rng.uniform(lo, hi, size=(size, lo.size))
    v = rng.uniform(lo - x, hi - x)
    values, cost = _evaluate(fitness, x, None)
    spent_before = np.cumsum(cost)
    # The initial evaluations count; if the budget is smaller than the swarm, keep what fits.
    keep = spent_before <= budget
    if not keep.any():
        keep[0] = True
    x, v, values = x[keep], v[keep], values[keep]
    swarm = Swarm(x, v, x.copy(), values.copy(), int(np.argmin(values)), int(spent_before[keep][-1]))
    if target is not None and swarm.pf[swarm.best] <= target:
        swarm.reached = True
        swarm.evaluations = int(spent_before[np.nonzero(values <= target)[0][0]])
    return swarm


def informant_links(rng: np.random.Generator, size: int, p_link: float) -> np.ndarray:
    """Adaptive random topology: (S, S) bool, links[m, s] = m informs s; every particle informs itself."""
    links = rng.random((size, size)) < p_link
    links[np.diag_indices(size)] = True
    return links


def best_informants(links: np.ndarray, pf: np.ndarray) -> np.ndarray:
    """Index l(s) of the best personal best among the informants of each particle (first on ties), (S,)."""
    return np.where(links, pf[:, None], np.inf).argmin(axis=0)


def move(x: np.ndarray, v: np.ndarray, p: np.ndarray, g: np.ndarray,
         rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One SPSO-2011 move: v ← w v + x' - x, x ← x + v, x' uniform in the hypersphere H(G, |G - x|).

    G = (x + p' + l')/3 with p' = x + c(p - x), l' = x + c(l - x), or (x + p')/2 for a particle that
    is its own best informant ``g``. Draws S·D normals, then S uniforms. Returns the new (x, v).
    """
    own = (g == np.arange(len(x)))[:, None]
    pp = x + C * (p - x)
    lp = x + C * (p[g] - x)
    centre = np.where(own, 0.5 * (x + pp), (x + pp + lp) * (1.0 / 3.0))
    offset = centre - x
    radius = np.sqrt((offset * offset).sum(axis=1))
    direction = rng.standard_normal(x.shape)
    scale = radius * rng.random(len(x)) / np.sqrt((direction * direction).sum(axis=1))
    v = W * v + offset + scale[:, None] * direction
    return x + v, v


def confine(x: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clamp x to the box and reverse and halve v in each coordinate that left it: (x, v)."""
    low, high = x < lo, x > hi
    return np.where(low, lo, np.where(high, hi, x)), np.where(low | high, -0.5 * v, v)


def stop_rule(swarm: Swarm, budget: float, elapsed: float, time_budget: float | None,
              stagnation: int | None) -> str:
    """The message of the first stopping rule that holds before the next move, or '' to go on."""
    if swarm.evaluations >= budget:
        return f"FE budget of {budget} reached"
    if time_budget is not None and elapsed >= time_budget:
        return f"time budget of {time_budget * 1e3:.1f} ms reached"
    if stagnation is not None and swarm.since_improvement >= stagnation:
        return f"no improvement in {stagnation} iterations"
    return ""


def accept(swarm: Swarm, values: np.ndarray, cost: np.ndarray, budget: float, target: float | None,
           stagnation_tol: float) -> None:
    """Count the FEs in particle order and update personal bests, best, topology and stagnation.

    Sequential semantics: particles past the FE budget, or after the first one that reaches the
    target, are not counted and not accepted; a personal best improves only strictly.
    """
    spent = swarm.evaluations + np.cumsum(cost)
    counted = spent <= budget
    improved = (values < swarm.pf) & counted
    if target is not None:
        hits = np.nonzero((values <= target) & counted)[0]
        if hits.size:
            # Like the sequential reference: the run ends at the first particle that hits.
            counted &= np.arange(len(values)) <= hits[0]
            improved &= counted
            swarm.reached = True
    swarm.p[improved], swarm.pf[improved] = swarm.x[improved], values[improved]
    swarm.evaluations = int(spent[counted][-1]) if counted.any() else budget
    new_best = int(np.argmin(swarm.pf))
    gain = swarm.pf[swarm.best] - swarm.pf[new_best]
    swarm.rebuild = not gain > 0               # no strict improvement: new random topology
    swarm.since_improvement = 0 if gain > stagnation_tol else swarm.since_improvement + 1
    swarm.best = new_best


def check_arguments(bounds, swarm_size, max_evaluations, target, time_budget,
                    stagnation) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Validate :func:`spso`'s arguments: (lo, hi, S, budget), budget ``math.inf`` for none."""
    lo, hi = _check_bounds(bounds)
    if int(swarm_size) != swarm_size or swarm_size < 1:
        raise ValueError(f"swarm_size must be a positive integer; got {swarm_size!r}")
    if max_evaluations is None and target is None and time_budget is None and stagnation is None:
        max_evaluations = 10_000 * lo.size
    return lo, hi, int(swarm_size), math.inf if max_evaluations is None else int(max_evaluations)


def finish(swarm: Swarm, target: float | None, message: str) -> SPSOResult:
    """The :class:`SPSOResult` of a finished run."""
    if swarm.reached:
        message = f"target {target} reached"
    success = swarm.reached if target is not None else True
    return SPSOResult(swarm.p[swarm.best].copy(), float(swarm.pf[swarm.best]), swarm.evaluations,
                      swarm.iterations, bool(success), message)


def spso(fitness: Callable, bounds, *, swarm_size: int = 40, max_evaluations: int | None = None,
         target: float | None = None, time_budget: float | None = None, stagnation: int | None = None,
         stagnation_tol: float = 0.0, informants: int = 3, bounded: bool = False,
         rng=None, callback: Callable[[SPSOResult], bool | None] | None = None) -> SPSOResult:
    """Minimise ``fitness`` over the box ``bounds`` with SPSO-2011.

    Parameters
    ----------
    fitness : callable ``(S, D) -> (S,)`` or ``-> Evaluated``; with ``bounded=True`` it is called as
        ``fitness(X, bound=personal_best_values)`` after the initial evaluation.
    bounds : (D, 2) rows of (min, max).
    swarm_size : S (40).
    max_evaluations : FE budget; never exceeded (particles beyond it are not accepted). Default
        10,000·D when no other stopping rule is given.
    target : stop as soon as a value ≤ target is found (``success`` then means it was reached).
    time_budget : wall-clock budget in s, checked after each iteration.
    stagnation : stop after this many iterations without the best improving by > ``stagnation_tol``.
    informants : K, each particle informs about K others; p = 1 - (1 - 1/S)^K.
    rng : seed or numpy.random.Generator.
    callback : called with an :class:`SPSOResult` after each iteration; returning True stops.

    Returns
    -------
    SPSOResult
    """
    lo, hi, size, budget = check_arguments(bounds, swarm_size, max_evaluations, target, time_budget, stagnation)
    rng = np.random.default_rng(rng)
    start = time.perf_counter()
    p_link = 1.0 - (1.0 - 1.0 / size) ** informants        # of the asked S, even if the budget keeps fewer
    swarm = initialise(fitness, lo, hi, size, budget, target, rng)
    message = ""
    while not swarm.reached:
        message = stop_rule(swarm, budget, time.perf_counter() - start, time_budget, stagnation)
        if message:
            break
        swarm.iterations += 1
        if swarm.rebuild:
            swarm.links = informant_links(rng, len(swarm.x), p_link)
        g = best_informants(swarm.links, swarm.pf)
        swarm.x, swarm.v = confine(*move(swarm.x, swarm.v, swarm.p, g, rng), lo, hi)
        values, cost = _evaluate(fitness, swarm.x, swarm.pf if bounded else None)
        accept(swarm, values, cost, budget, target, stagnation_tol)
        if callback is not None and callback(SPSOResult(swarm.p[swarm.best].copy(), float(swarm.pf[swarm.best]),
                                                        swarm.evaluations, swarm.iterations, False, "running")):
            message = "stopped by callback"
            break
    return finish(swarm, target, message)
