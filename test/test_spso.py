"""SPSO-2011 on standard test functions, and its interface (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from prrr_planner.core.optimize.spso import Evaluated, spso


def sphere(X):
    return (X ** 2).sum(axis=1)


def rosenbrock(X):
    return (100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2).sum(axis=1)


def rastrigin(X):
    return (X ** 2 - 10.0 * np.cos(2.0 * np.pi * X) + 10.0).sum(axis=1)


def success_rate(f, half_width, dim, target, budget, runs=20):
    results = [spso(f, [[-half_width, half_width]] * dim, max_evaluations=budget, target=target, rng=seed)
               for seed in range(runs)]
    assert all(r.evaluations <= budget for r in results)
    return np.mean([r.success for r in results]), results


@pytest.mark.parametrize("dim", [2, 5, 10])
def test_sphere_reaches_1e_8(dim):
    """Sphere ("Parabola", problem 0 of the reference code's problemDef.c: [-100, 100]^D).

    SPSO-2011 solves it in every run; we ask for 1e-8 within 10,000·D FEs in all 20 runs.
    """
    rate, results = success_rate(sphere, 100.0, dim, 1e-8, 10_000 * dim)
    assert rate == 1.0
    assert np.mean([r.evaluations for r in results]) < 5_000 * dim


def test_reference_code_benchmarks_30d():
    """The reference code's own success criteria (standard_pso_2011_c/problemDef.c, Clerc 2011).

    Parabola 30-D on [-100, 100]: error 0.01 within 75,000 FEs (SPSO-2011 succeeds in every run).
    Rosenbrock 30-D on [-30, 30]: error 100 within 75,000 FEs. Clerc's Results.pdf in the same
    archive tabulates the success rates (it could not be read here, so the thresholds below are
    ours: 100 % on the parabola, at least 70 % on Rosenbrock; measured: 100 % and 90 %).
    """
    rate, _ = success_rate(sphere, 100.0, 30, 0.01, 75_000, runs=10)
    assert rate == 1.0
    rate, _ = success_rate(rosenbrock, 30.0, 30, 100.0, 75_000, runs=10)
    assert rate >= 0.7


@pytest.mark.parametrize("dim, target, budget, min_rate", [(2, 1e-6, 20_000, 1.0), (5, 1e-2, 50_000, 0.8),
                                                          (10, 10.0, 100_000, 0.9)])
def test_rosenbrock(dim, target, budget, min_rate):
    """Rosenbrock on [-30, 30]^D (measured here: 100 %, 93 %, 100 % of 20-30 runs)."""
    rate, _ = success_rate(rosenbrock, 30.0, dim, target, budget)
    assert rate >= min_rate


@pytest.mark.parametrize("dim, target, budget, min_rate", [(2, 1e-6, 20_000, 0.95), (5, 1.0, 50_000, 0.5),
                                                          (10, 10.0, 100_000, 0.85)])
def test_rastrigin(dim, target, budget, min_rate):
    """Rastrigin on [-5.12, 5.12]^D (reference: problem 3, error 50 in 30-D within 75,000 FEs).

    SPSO-2011 is rotation invariant and so does not exploit Rastrigin's separability; it is known
    to do worse here than SPSO-2007. Measured: 100 %, 67 %, 95 % of 20-30 runs.
    """
    rate, _ = success_rate(rastrigin, 5.12, dim, target, budget)
    assert rate >= min_rate


def test_same_seed_same_run_and_generator_accepted():
    a = spso(rosenbrock, [[-5, 5]] * 3, max_evaluations=4000, rng=7)
    b = spso(rosenbrock, [[-5, 5]] * 3, max_evaluations=4000, rng=np.random.default_rng(7))
    c = spso(rosenbrock, [[-5, 5]] * 3, max_evaluations=4000, rng=8)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.value == b.value and a.evaluations == b.evaluations
    assert not np.array_equal(a.x, c.x)


def test_budget_is_exact_and_positions_stay_in_bounds():
    seen = []

    def f(X):
        seen.append(X.copy())
        return sphere(X)

    res = spso(f, [[-1, 2], [3, 4]], max_evaluations=1003, rng=0)
    assert res.evaluations == 1003 and "FE budget" in res.message and res.success
    allx = np.concatenate(seen)
    assert np.all(allx >= [-1, 3]) and np.all(allx <= [2, 4])
    assert np.all(res.x >= [-1, 3]) and np.all(res.x <= [2, 4])


def test_target_stops_and_counts_up_to_the_particle_that_hit():
    calls = []

    def f(X):
        values = sphere(X)
        calls.append(values)
        return values

    res = spso(f, [[-10, 10]] * 2, target=1e-3, max_evaluations=100_000, rng=1)
    assert res.success and res.value <= 1e-3 and "target" in res.message
    # Counted like the sequential reference: every earlier call, then up to the first hit.
    first_hit = int(np.argmax(calls[-1] <= 1e-3))
    assert res.evaluations == 40 * (len(calls) - 1) + first_hit + 1
    assert res.value == calls[-1][first_hit]


def test_counted_evaluations_from_fitness():
    def f(X):
        return Evaluated(sphere(X), np.full(len(X), 7))

    res = spso(f, [[-1, 1]] * 2, max_evaluations=7 * 40 * 5, rng=0)
    assert res.evaluations == 7 * 40 * 5 and res.iterations == 4


def test_callback_time_and_stagnation_stops():
    res = spso(sphere, [[-1, 1]] * 2, callback=lambda r: r.iterations >= 3, rng=0)
    assert res.iterations == 3 and res.message == "stopped by callback"
    res = spso(lambda X: np.zeros(len(X)), [[-1, 1]] * 2, stagnation=5, rng=0)
    assert res.iterations == 5 and "no improvement in 5" in res.message
    res = spso(sphere, [[-1, 1]] * 2, time_budget=0.01, rng=0)
    assert "time budget" in res.message


@pytest.mark.parametrize("bounds, match", [([[0, 1, 2]], r"shape \(D, 2\)"), ([[1, 0]], "min <= max"),
                                           ([[0, np.inf]], "finite")])
def test_bad_bounds(bounds, match):
    with pytest.raises(ValueError, match=match):
        spso(sphere, bounds)


def test_steps_topology_informants_confinement():
    from prrr_planner.core.optimize.spso import best_informants, confine, informant_links
    rng = np.random.default_rng(3)
    links = informant_links(rng, 40, 1.0 - (1.0 - 1.0 / 40) ** 3)
    assert links.shape == (40, 40) and links.diagonal().all()
    assert 0.03 < links[~np.eye(40, dtype=bool)].mean() < 0.12     # p = 0.073
    pf = np.array([3.0, 1.0, 2.0, 1.0])
    only_self = np.eye(4, dtype=bool)
    np.testing.assert_array_equal(best_informants(only_self, pf), [0, 1, 2, 3])
    np.testing.assert_array_equal(best_informants(np.ones((4, 4), dtype=bool), pf), [1, 1, 1, 1])  # first on ties
    x, v = confine(np.array([[-2.0, 0.5], [0.2, 3.0]]), np.array([[-1.0, 0.1], [0.3, 4.0]]),
                   np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    np.testing.assert_array_equal(x, [[-1.0, 0.5], [0.2, 1.0]])
    np.testing.assert_array_equal(v, [[0.5, 0.1], [0.3, -2.0]])


def test_stop_rules_in_order():
    from prrr_planner.core.optimize.spso import Swarm, stop_rule
    s = Swarm(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2), 0, evaluations=100,
              since_improvement=5)
    assert stop_rule(s, 100, 0.0, None, None) == "FE budget of 100 reached"
    assert stop_rule(s, 101, 0.02, 0.01, 5) == "time budget of 10.0 ms reached"
    assert stop_rule(s, 101, 0.0, 0.01, 5) == "no improvement in 5 iterations"
    assert stop_rule(s, 101, 0.0, 0.01, 6) == ""
