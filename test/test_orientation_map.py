"""Alg. 1 over (x, y, φ), its map files and the orientation-aware path cover (no ROS)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.sparse as sp
from greedy_reference import greedy_cover_plain

from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.grid import grid_axis, rings
from prrr_planner.core.maps.map_file import MapFileError, load_map, save_map
from prrr_planner.core.maps.orientation_map import (
    OrientationMapSettings,
    ball_incidence,
    ball_offsets,
    build_orientation_map,
    phi_axis,
)
from prrr_planner.core.maps.path_cover import PathCoverer
from prrr_planner.core.maps.radius_map import (
    RadiusMapSettings,
    build_radius_map,
    criterion_grid,
    feasible_grid,
    sample_actuators,
)
from prrr_planner.core.planner import RedundancyPlanner

SMALL = OrientationMapSettings(delta=0.04, phi_step=0.3, phi_range=0.6, epsilon=0.1, samples=5, seed=3,
                               max_radius=0.12, workspace=((0.3, 0.9), (0.2, 0.8)))


@pytest.fixture(scope="module")
def small(robot):
    return build_orientation_map(robot, SMALL, workers=1)


def naive_radius_3d(f, domain, delta, h, epsilon, ring_radii):
    """Alg. 1 as printed, over (φ, x, y): per point grow the ball and check every neighbour and sample."""
    n_phi, nx, ny, nq = f.shape
    out = np.zeros((n_phi, nx, ny))
    for k in range(n_phi):
        for i in range(nx):
            for j in range(ny):
                if not domain[k, i, j]:
                    continue
                best = 0.0
                for rho in ring_radii:
                    ok = True
                    na, nc = int(rho / delta) + 1, int(rho / h) + 1
                    for c in range(-nc, nc + 1):
                        for a in range(-na, na + 1):
                            for b in range(-na, na + 1):
                                d = np.sqrt((delta * a) ** 2 + (delta * b) ** 2 + (h * c) ** 2)
                                if (a, b, c) == (0, 0, 0) or d > rho + 1e-12:
                                    continue
                                kk, ii, jj = k + c, i + a, j + b
                                if not (0 <= kk < n_phi and 0 <= ii < nx and 0 <= jj < ny) or not domain[kk, ii, jj]:
                                    ok = False
                                elif any(abs(f[kk, ii, jj, q] - f[k, i, j, q]) > epsilon for q in range(nq)):
                                    ok = False
                    if not ok:
                        break
                    best = rho
                out[k, i, j] = best
    return out


def test_radius_equals_naive_alg1_over_three_axes(robot, small):
    (x0, x1), (y0, y1) = SMALL.workspace
    x, y = grid_axis(x0, x1, SMALL.delta), grid_axis(y0, y1, SMALL.delta)
    phi = phi_axis(SMALL.phi0, SMALL.phi_range, SMALL.phi_step)
    q = sample_actuators(robot, SMALL.samples, np.random.default_rng(SMALL.seed))
    f = np.stack([criterion_grid(robot, x, y, p, q) for p in phi])
    domain = np.stack([feasible_grid(robot, x, y, p, q) for p in phi])
    h = robot.config.characteristic_length * SMALL.phi_step
    _, _, ring_radius = ball_offsets(SMALL.delta, h, SMALL.max_radius)
    reference = naive_radius_3d(f, domain, SMALL.delta, h, SMALL.epsilon, ring_radius)
    np.testing.assert_array_equal(small.domain, domain)
    np.testing.assert_array_equal(small.radius, reference)
    # Not a trivial map: several radii, some balls reach across slices (≥ L·Δφ), the φ = 0 slice present.
    assert len(np.unique(small.radius)) >= 4 and (small.radius >= h).sum() > 50
    assert small.phi.size == 5 and small.phi[2] == 0.0


def test_ring_offsets_are_sorted_and_grouped(robot):
    h = robot.config.characteristic_length * SMALL.phi_step
    offsets, ring_id, ring_radius = ball_offsets(SMALL.delta, h, SMALL.max_radius)
    d = np.sqrt(SMALL.delta ** 2 * (offsets[:, 1] ** 2 + offsets[:, 2] ** 2) + h ** 2 * offsets[:, 0] ** 2)
    assert np.all(np.diff(d) >= 0) and np.all(np.diff(ring_radius) > 0)
    np.testing.assert_allclose(ring_radius[ring_id], d, atol=1e-12)
    assert not np.any(np.all(offsets == 0, axis=1)) and d.max() <= SMALL.max_radius + 1e-12


def test_parallel_build_equals_inline_build(robot, small):
    par = build_orientation_map(robot, SMALL, workers=2)
    np.testing.assert_array_equal(par.radius, small.radius)
    np.testing.assert_array_equal(par.domain, small.domain)


def test_phi0_slice_matches_the_2d_radius_map_domain(robot, small):
    flat = build_radius_map(robot, RadiusMapSettings(delta=SMALL.delta, epsilon=SMALL.epsilon, samples=SMALL.samples,
                                                     seed=SMALL.seed, max_radius=SMALL.max_radius,
                                                     workspace=SMALL.workspace))
    k = int(np.flatnonzero(small.phi == 0.0)[0])
    np.testing.assert_array_equal(small.domain[k], flat.domain)
    # The 3-D ball holds the 2-D disc's neighbours: it cannot reach the 2-D disc's first failing ring.
    radii2 = np.array([r.radius for r in rings(SMALL.delta, SMALL.max_radius)])
    failing = np.searchsorted(radii2, flat.radius + 1e-12)           # index of the first 2-D ring that failed
    limited = flat.domain & (failing < radii2.size)
    assert limited.sum() > 20
    assert np.all(small.radius[k][limited] < radii2[failing[limited]] - 1e-12)


def test_file_round_trip_kind_and_refusals(robot, small, tmp_path):
    path = save_map(tmp_path / "o.npz", small)
    m = load_map(path, robot)
    assert isinstance(m, type(small)) and m.meta["kind"] == "orientation_map"
    np.testing.assert_array_equal(m.radius, small.radius)
    assert m.criterion[1] == 1 and m.phi_step == SMALL.phi_step and m.geometry_hash == robot.geometry_hash()
    assert isinstance(load_map(path, robot, kind="orientation_map"), type(small))
    with np.load(path, allow_pickle=False) as data:
        assert data["radius"].dtype == np.float64 and data["domain"].dtype == bool and data["meta"].dtype.kind == "U"
    # Asked for a 2-D map, the command rebuilds one at that path.
    with pytest.raises(MapFileError, match=r"kind 'orientation_map', not 'radius_map'; rebuild it with: .*build_map "
                                           r"--robot \S+ --redundancy 3 --epsilon 0.1 --delta 0.04 --samples 5 "
                                           r"--seed 3 --out \S+o.npz$"):
        load_map(path, robot, kind="radius_map")
    other = Robot(dataclasses.replace(robot.config, characteristic_length=0.3))
    with pytest.raises(MapFileError, match=r"another robot geometry.*--orientation"):
        load_map(path, other)
    with pytest.raises(MapFileError, match=r"redundancy r = 3, the robot uses r = 1.*--redundancy 1"):
        load_map(path, robot.with_redundancy(1))
    # A map from an older criterion is stale.
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    np.savez(path, **{**arrays, "meta": np.array(json.dumps({**meta, "criterion_version": 0}))})
    with pytest.raises(MapFileError, match=r"stale.*rebuild it with: ros2 run prrr_planner build_map"):
        load_map(path, robot)
    flat_path = save_map(tmp_path / "flat.npz", build_radius_map(robot, RadiusMapSettings(
        delta=0.05, samples=3, max_radius=0.1, workspace=SMALL.workspace)))
    assert load_map(flat_path, robot).meta["kind"] == "radius_map"
    with pytest.raises(MapFileError, match="kind 'radius_map', not 'orientation_map'"):
        load_map(flat_path, robot, kind="orientation_map")


def test_cover_round_trip_and_version_1_files_are_refused(robot, small, tmp_path):
    path = save_map(tmp_path / "o.npz", small)
    m = load_map(path, robot)
    np.testing.assert_array_equal(m.cover, small.cover)
    assert m.cover.dtype == np.int64 and m.cover.shape[1] == 3
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "cover"}
    meta = json.loads(str(arrays["meta"]))
    np.savez(path, **{**arrays, "meta": np.array(json.dumps({**meta, "format_version": 1}))})
    with pytest.raises(MapFileError, match=r"format version 1, .*version 2; rebuild it with: .*--orientation"):
        load_map(path, robot)


def _grid_distances(m, a, b):
    """Distances in (x, y, L·φ) between grid points a (K, 3) and b (M, 3) = (iφ, ix, iy), m."""
    pa, pb = m.points(a), m.points(b)
    w = np.array([1.0, 1.0, m.characteristic_length])
    return np.linalg.norm((pa[:, None, :] - pb[None, :, :]) * w, axis=-1)


def test_ball_cover_covers_every_domain_point_by_brute_force(small):
    m = small
    dom = np.argwhere(m.domain)
    assert m.cover.shape[1] == 3 and len(m.cover) > 0
    assert np.all(m.domain[tuple(m.cover.T)])
    assert len(np.unique(m.cover, axis=0)) == len(m.cover)
    assert np.any(m.radius[tuple(m.cover.T)] > 0) and len(m.cover) < len(dom)
    d = _grid_distances(m, m.cover, dom)                            # (K, n)
    rho = m.radius[tuple(m.cover.T)]
    assert np.all((d <= rho[:, None] + 1e-9).any(axis=0))


def test_ball_incidence_is_brute_force_and_greedy_equals_plain(small):
    m = small
    h = m.characteristic_length * m.phi_step
    inc, flat = ball_incidence(m.radius, m.domain, m.delta, h)
    dom = np.argwhere(m.domain)
    np.testing.assert_array_equal(np.unravel_index(flat, m.domain.shape), dom.T)
    d = _grid_distances(m, dom, dom)
    expected = d <= m.radius[tuple(dom.T)][:, None] + 1e-9
    np.testing.assert_array_equal(inc.toarray(), expected)
    plain = greedy_cover_plain(sp.csr_matrix(expected)).chosen
    np.testing.assert_array_equal(m.cover, dom[plain])


def brute_force_cover(m, X):
    """Sec. III-B in (x, y, L·φ) by enumeration: every domain ball against every eligible point."""
    L, M = m.characteristic_length, len(X)
    centre = 0.5 * (m.phi[0] + m.phi[-1])
    phi = centre + np.angle(np.exp(1j * (X[:, 2] - centre)))
    k = np.rint((phi - m.phi[0]) / m.phi_step).astype(int)
    i = np.rint((X[:, 0] - m.x[0]) / m.delta).astype(int)
    j = np.rint((X[:, 1] - m.y[0]) / m.delta).astype(int)
    n_phi, nx, ny = m.domain.shape
    eligible = [e for e in range(M) if 0 <= k[e] < n_phi and 0 <= i[e] < nx and 0 <= j[e] < ny
                and m.domain[k[e], i[e], j[e]]]
    gk, gi, gj = np.nonzero(m.domain)
    # np.nonzero walks the grid in flat order: candidates below are in grid order.
    rows, cols = [], []
    for e in eligible:
        d2 = (m.x[gi] - X[e, 0]) ** 2 + (m.y[gj] - X[e, 1]) ** 2 + (L * (m.phi[gk] - phi[e])) ** 2
        hit = np.flatnonzero(d2 <= (m.radius[gk, gi, gj] + 1e-12) ** 2)
        rows += hit.tolist()
        cols += [e] * hit.size
    rows, cols = np.array(rows, dtype=int), np.array(cols, dtype=int)
    cand = np.unique(rows)
    inc = sp.csr_matrix((np.ones(rows.size, bool), (np.searchsorted(cand, rows), cols)), shape=(cand.size, M))
    last = np.array([cols[rows == c].max() for c in cand])
    result = greedy_cover_plain(inc, priority=M - last)
    chosen = cand[result.chosen]
    rank = np.full(cand.size, -1)
    rank[result.chosen] = np.arange(result.chosen.size)          # candidate -> optimization point
    covered_by = np.where(result.covered_by >= 0, rank[result.covered_by], -1)
    return np.column_stack([m.x[gi[chosen]], m.y[gj[chosen]], m.phi[gk[chosen]]]), covered_by, eligible


@pytest.mark.parametrize("seed", range(6))
def test_cover_equals_brute_force_greedy(small, seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 40)
    c = rng.uniform(0.45, 0.75, 2)
    X = np.column_stack([c[0] + 0.12 * np.cos(t), c[1] + 0.12 * np.sin(t), 0.5 * np.sin(t + seed)])
    X[:3, 2] = [2.0, -2.0, 0.1 + 2 * np.pi]               # off the φ range twice, and a full turn more
    got = PathCoverer(small).cover(X)
    points, covered_by, eligible = brute_force_cover(small, X)
    n_map = int(got.from_map.sum())
    np.testing.assert_array_equal(got.optimization_points[:n_map], points)
    np.testing.assert_array_equal(got.covered_by[eligible] < n_map, covered_by[eligible] >= 0)
    covered = covered_by >= 0
    np.testing.assert_array_equal(got.covered_by[covered], covered_by[covered])
    assert not got.from_map[got.covered_by[0]] and not got.from_map[got.covered_by[1]]
    own = ~got.from_map[got.covered_by]
    np.testing.assert_array_equal(got.optimization_points[got.covered_by[own]], X[own])
    # Every covered point lies in its ball, in (x, y, L·φ), φ compared modulo 2π.
    o = got.optimization_points[got.covered_by[~own]]
    dphi = np.angle(np.exp(1j * (X[~own, 2] - o[:, 2])))
    d = np.sqrt(((X[~own, :2] - o[:, :2]) ** 2).sum(axis=1) + (small.characteristic_length * dphi) ** 2)
    rho = PathCoverer(small).radius_at(o)
    assert np.all(d <= rho + 1e-9) and n_map < own.size + n_map


def test_planner_reports_the_map_radius_of_each_optimization_point(robot, small):
    planner = RedundancyPlanner(robot, small)
    assert isinstance(planner.coverer, PathCoverer) and planner.coverer.map is small
    assert planner.with_settings(seed=2).coverer is planner.coverer
    t = np.linspace(0, 2 * np.pi, 60)
    path = np.column_stack([0.6 + 0.1 * np.cos(t), 0.5 + 0.1 * np.sin(t), 0.3 * np.sin(t)])
    plan = planner.plan(path)
    assert plan.success, plan.message
    assert len(plan.optimization_points) < len(plan.trajectory_points)
    cover = planner.coverer.cover(plan.trajectory_points)
    np.testing.assert_array_equal(plan.optimization_points, cover.optimization_points)
    m, O, rho = small, plan.optimization_points, plan.optimization_radii
    # A map point's radius is the map's ρ at its grid point; a trajectory point taken as it is has none.
    k = np.rint((O[:, 2] - m.phi[0]) / m.phi_step).astype(int)
    i = np.rint((O[:, 0] - m.x[0]) / m.delta).astype(int)
    j = np.rint((O[:, 1] - m.y[0]) / m.delta).astype(int)
    mp = cover.from_map
    assert mp.any() and np.all(rho[mp] > 0)
    np.testing.assert_array_equal(rho[mp], m.radius[k[mp], i[mp], j[mp]])
    np.testing.assert_array_equal(rho[~mp], 0.0)
    # Every trajectory point covered by a map point lies within that radius in (x, y, L·φ).
    X, owner = plan.trajectory_points, cover.covered_by
    by_map = mp[owner]
    o = O[owner[by_map]]
    dphi = np.angle(np.exp(1j * (X[by_map, 2] - o[:, 2])))
    d = np.sqrt(((X[by_map, :2] - o[:, :2]) ** 2).sum(axis=1) + (m.characteristic_length * dphi) ** 2)
    assert np.all(d <= rho[owner[by_map]] + 1e-9)


def _random_rotating_path(rng, m, n):
    """A random smooth path inside the map's box that turns through (and beyond) its φ range."""
    t = np.linspace(0, 2 * np.pi, n)
    lo, hi = np.array([m.x[0], m.y[0]]), np.array([m.x[-1], m.y[-1]])
    c = rng.uniform(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo))
    a = rng.uniform(0.02, 0.2 * (hi - lo).min(), 2)
    X = np.column_stack([c[0] + a[0] * np.cos(t), c[1] + a[1] * np.sin(rng.integers(1, 3) * t),
                         rng.uniform(0.3, 1.5) * np.sin(t + rng.uniform(0, 2 * np.pi)) + rng.uniform(-0.3, 0.3)])
    X[rng.integers(0, n, 2), 2] += 2 * np.pi                 # whole turns further: the same slices
    return X


@pytest.mark.parametrize("source", ["small", "file"])
def test_compiled_cover_equals_numpy_cover(robot, small, source):
    pytest.importorskip("numba")
    if source == "small":
        m = small
    else:
        try:
            m = load_map("config/maps/orientation_map_r3.npz", robot.with_redundancy(3), kind="orientation_map")
        except MapFileError as exc:
            pytest.skip(str(exc))
    coverer = PathCoverer(m, compiled=True)
    rng = np.random.default_rng(7)
    for n in (0, 1, 37, 201, 1500):
        X = _random_rotating_path(rng, m, n) if n else np.zeros((0, 3))
        if n > 3:
            X[1] = [m.x[0] - 1.0, m.y[0], 0.0]               # off the grid
            X[2, 2] = np.nan
        got, ref = coverer.cover(X), coverer.cover_numpy(X)
        np.testing.assert_array_equal(got.optimization_points, ref.optimization_points)
        np.testing.assert_array_equal(got.covered_by, ref.covered_by)
        np.testing.assert_array_equal(got.from_map, ref.from_map)
        assert np.all(coverer._slot == -1)
