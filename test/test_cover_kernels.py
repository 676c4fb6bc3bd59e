"""The compiled path cover (numba) against its numpy reference: the same cover, array for array (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

from prrr_planner.core import jit
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle, figure_eight

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


@pytest.fixture(scope="module", params=[1, 2, 3])
def planner(request):
    return RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / f"radius_map_r{request.param}.npz",
                                        time_budget=None)


def random_path(planner, rng: np.random.Generator) -> np.ndarray:
    """A resampled circle, figure-eight or random polyline, anywhere (it may leave the map's domain)."""
    (x0, x1), (y0, y1) = planner.robot.config.workspace
    c = (rng.uniform(x0, x1), rng.uniform(y0, y1))
    kind = rng.integers(4)
    phi0 = planner.map.phi0
    if kind == 0:
        p = circle(c, rng.uniform(0.02, 0.2), int(rng.integers(8, 60)), phi=phi0)
    elif kind == 1:
        p = figure_eight(c, rng.uniform(0.02, 0.15), 60)
        p[:, 2] = phi0
    else:
        n = int(rng.integers(2, 12))
        p = np.column_stack([c[0] + np.cumsum(rng.normal(0, 0.04, n)), c[1] + np.cumsum(rng.normal(0, 0.04, n)),
                             np.full(n, phi0)])
        if kind == 3:                         # some points turned away from φ₀, some by less than the tolerance
            p[:, 2] += rng.choice([0.0, 5e-4, 0.3, -2e-3], n)
    return planner.resample(p)


def assert_same(got, expected):
    np.testing.assert_array_equal(got.optimization_points, expected.optimization_points)
    np.testing.assert_array_equal(got.covered_by, expected.covered_by)
    np.testing.assert_array_equal(got.from_map, expected.from_map)
    assert got.optimization_points.dtype == np.float64 and got.covered_by.dtype == np.int64
    assert got.from_map.dtype == bool


def test_compiled_cover_equals_the_numpy_cover_on_random_paths(planner):
    rng = np.random.default_rng(20240610 + planner.robot.redundancy)
    coverer = planner.coverer
    assert coverer.compiled
    mixed = 0
    for _ in range(60):
        X = random_path(planner, rng)
        expected = coverer.cover_numpy(X)
        got = coverer.cover(X)
        assert_same(got, expected)
        mixed += bool(expected.from_map.any() and not expected.from_map.all())
    assert mixed >= 3                         # paths partly off the domain or turned were among them


def test_compiled_cover_equals_the_numpy_cover_on_long_paths(planner):
    rng = np.random.default_rng(7)
    for _ in range(4):
        X = np.vstack([random_path(planner, rng) for _ in range(6)])    # hundreds to thousands of points
        assert_same(planner.coverer.cover(X), planner.coverer.cover_numpy(X))


def test_compiled_cover_of_edge_cases(planner):
    m = planner.map
    coverer = planner.coverer
    inside = planner.resample(circle((0.6, 0.45), 0.05, 20, phi=m.phi0))
    cases = [np.zeros((0, 3)), inside[:1], np.array([[np.nan, 0.4, 0.0]]), np.array([[0.6, np.nan, 0.0]]),
             np.array([[0.6, 0.45, np.nan]]), np.array([[1e9, -1e9, 0.0]]),
             np.vstack([inside, [[m.x[0] - 10 * m.delta, m.y[0], m.phi0]], inside[::-1]]),
             np.vstack([inside, inside]),                     # a path that passes twice
             np.array([[m.x[0], m.y[0], m.phi0], [m.x[-1], m.y[-1], m.phi0]])]   # grid corners
    for X in cases:
        with np.errstate(invalid="ignore"):   # the reference casts NaN to an index (then rejects it)
            expected = coverer.cover_numpy(X)
        assert_same(coverer.cover(X), expected)
    # The scratch table is left clean: the same answer twice in a row.
    assert_same(coverer.cover(inside), coverer.cover(inside))
    assert (coverer._slot == -1).all()
