"""Alg. 1 (radius map), Alg. 2 (workspace cover) and map files (no ROS)."""

from __future__ import annotations

import dataclasses
import json
import re
import zipfile

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import ROOT
from greedy_reference import greedy_cover_plain
from hypothesis import given, settings
from hypothesis import strategies as st

from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.cover import disc_incidence, greedy_cover
from prrr_planner.core.maps.grid import grid_axis, rings
from prrr_planner.core.maps.map_file import MapFileError, load_map, save_map
from prrr_planner.core.maps.radius_map import (
    CRITERION,
    CRITERION_VERSION,
    RadiusMapSettings,
    build_radius_map,
    criterion_grid,
    feasible_grid,
    radius_from_criterion,
    sample_actuators,
)

SMALL = RadiusMapSettings(delta=0.03, epsilon=0.05, samples=6, seed=7, max_radius=0.15,
                          workspace=((0.2, 1.0), (0.0, 0.8)))


@pytest.fixture(scope="module")
def small(robot):
    """A small grid: its criterion, domain and fast radius map."""
    (x0, x1), (y0, y1) = SMALL.workspace
    x, y = grid_axis(x0, x1, SMALL.delta), grid_axis(y0, y1, SMALL.delta)
    q = sample_actuators(robot, SMALL.samples, np.random.default_rng(SMALL.seed))
    f = criterion_grid(robot, x, y, SMALL.phi0, q)
    domain = feasible_grid(robot, x, y, SMALL.phi0, q)
    radius = radius_from_criterion(f, domain, SMALL.delta, SMALL.epsilon, SMALL.max_radius)
    return x, y, f, domain, radius


def naive_radius(f, domain, delta, epsilon, max_radius):
    """Alg. 1 as printed: per point, grow the disc and check every neighbour and sample."""
    nx, ny, _ = f.shape
    radii = [ring.radius for ring in rings(delta, max_radius)]
    out = np.zeros((nx, ny))
    for i in range(nx):
        for j in range(ny):
            if not domain[i, j]:
                continue
            best = 0.0
            for rho in radii:
                ok = True
                n = int(rho / delta) + 1
                for a in range(-n, n + 1):
                    for b in range(-n, n + 1):
                        if (a, b) == (0, 0) or delta * np.hypot(a, b) > rho + 1e-12:
                            continue
                        ii, jj = i + a, j + b
                        if not (0 <= ii < nx and 0 <= jj < ny) or not domain[ii, jj]:
                            ok = False
                            continue
                        for k in range(f.shape[2]):
                            if abs(f[ii, jj, k] - f[i, j, k]) > epsilon:
                                ok = False
                if not ok:
                    break
                best = rho
            out[i, j] = best
    return out


def test_rings_are_the_distinct_grid_distances():
    r = rings(0.005, 0.0355)
    np.testing.assert_allclose([x.radius for x in r[:5]], 0.005 * np.sqrt([1, 2, 4, 5, 8]))
    assert r[-1].radius == pytest.approx(0.005 * np.sqrt(50))          # the paper's 0.0355 m
    assert [len(x.offsets) for x in r[:3]] == [4, 4, 4]


def test_fast_radius_map_equals_naive_reference(small):
    x, y, f, domain, radius = small
    assert domain.sum() > 100 and (radius > 0).sum() > 50 and len(np.unique(radius)) > 3
    reference = naive_radius(f, domain, SMALL.delta, SMALL.epsilon, SMALL.max_radius)
    np.testing.assert_array_equal(radius, reference)


def test_epsilon_guarantee_holds_on_the_samples(small):
    x, y, f, domain, radius = small
    nx, ny, _ = f.shape
    checked = 0
    for i, j in zip(*np.nonzero(domain)):
        rho = radius[i, j]
        n = int(rho / SMALL.delta) + 1
        for a in range(-n, n + 1):
            for b in range(-n, n + 1):
                if SMALL.delta * np.hypot(a, b) <= rho + 1e-12 and (a, b) != (0, 0):
                    ii, jj = i + a, j + b
                    assert 0 <= ii < nx and 0 <= jj < ny and domain[ii, jj]
                    assert np.max(np.abs(f[ii, jj] - f[i, j])) <= SMALL.epsilon
                    checked += 1
    assert checked > 500


def test_domain_is_feasible_for_every_sample(robot, small):
    """Domain points reach every sampled setting (checked point by point with the IK); the others miss one."""
    x, y, f, domain, _ = small
    q = sample_actuators(robot, SMALL.samples, np.random.default_rng(SMALL.seed))
    lams = robot.lambdas_from_q(q)
    rng = np.random.default_rng(5)
    inside, outside = np.argwhere(domain), np.argwhere(~domain)
    assert len(inside) and len(outside)
    for (i, j) in inside[rng.choice(len(inside), min(40, len(inside)), replace=False)]:
        poses = np.tile([x[i], y[j], SMALL.phi0], (len(lams), 1))
        assert robot.inverse_kinematics(poses, lams).feasible.all()
        assert np.all(f[i, j] > 0)
    for (i, j) in outside[rng.choice(len(outside), min(40, len(outside)), replace=False)]:
        poses = np.tile([x[i], y[j], SMALL.phi0], (len(lams), 1))
        assert not robot.inverse_kinematics(poses, lams).feasible.all()
        assert f[i, j].min() == 0


def test_cover_covers_every_domain_point_and_lazy_equals_plain(small):
    x, y, f, domain, radius = small
    inc = disc_incidence(radius, domain, SMALL.delta)
    lazy, plain = greedy_cover(inc), greedy_cover_plain(inc)
    np.testing.assert_array_equal(lazy.chosen, plain.chosen)
    np.testing.assert_array_equal(lazy.covered_by, plain.covered_by)
    flat_domain = domain.ravel()
    assert np.all(lazy.covered_by[flat_domain] >= 0)          # every domain point covered
    assert np.all(lazy.covered_by[~flat_domain] == -1)        # nothing outside it
    assert len(lazy.chosen) < flat_domain.sum() / 2            # and the discs do save points
    # Each point is covered by a disc that contains it.
    ix, iy = np.divmod(np.flatnonzero(flat_domain), domain.shape[1])
    cx, cy = np.divmod(lazy.covered_by[flat_domain], domain.shape[1])
    dist = SMALL.delta * np.hypot(ix - cx, iy - cy)
    assert np.all(dist <= radius[cx, cy] + 1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 30), st.integers(1, 40), st.floats(0.05, 0.6), st.integers(0, 2 ** 31))
def test_lazy_greedy_equals_plain_greedy_on_random_sets(n_sets, n_elements, density, seed):
    rng = np.random.default_rng(seed)
    inc = sp.csr_matrix(rng.random((n_sets, n_elements)) < density)
    lazy, plain = greedy_cover(inc), greedy_cover_plain(inc)
    np.testing.assert_array_equal(lazy.chosen, plain.chosen)
    np.testing.assert_array_equal(lazy.covered_by, plain.covered_by)
    coverable = np.asarray(inc.sum(axis=0)).ravel() > 0
    assert np.all((lazy.covered_by >= 0) == coverable)
    # A dense incidence, with and without a tie-break priority, makes the same choices.
    dense = inc.toarray()
    np.testing.assert_array_equal(greedy_cover(dense).chosen, plain.chosen)
    # With a tie-break priority, dense, sparse and the compiled twin make the plain greedy's choices, also
    # with priorities so large that gain x (max priority + 1) passes int32.
    for priority in (rng.integers(0, 3, n_sets), rng.integers(0, 2 ** 40, n_sets)):
        expected = greedy_cover_plain(inc, priority=priority)
        for form, compiled in ((dense, False), (inc, False), (inc, True)):
            got = greedy_cover(form, priority=priority, compiled=compiled)
            np.testing.assert_array_equal(got.chosen, expected.chosen)
            np.testing.assert_array_equal(got.covered_by, expected.covered_by)


def test_build_is_deterministic_by_seed(robot):
    a, b = build_radius_map(robot, SMALL), build_radius_map(robot, SMALL)
    for name in ("x", "y", "radius", "domain", "cover"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = build_radius_map(robot, dataclasses.replace(SMALL, seed=8))
    assert not np.array_equal(a.radius, c.radius)


@pytest.fixture
def small_map_file(robot, tmp_path):
    path = tmp_path / "map.npz"
    save_map(path, build_radius_map(robot, SMALL))
    return path


def test_map_file_round_trip(robot, small_map_file):
    m = load_map(small_map_file, robot)
    ref = build_radius_map(robot, SMALL)
    np.testing.assert_array_equal(m.radius, ref.radius)
    np.testing.assert_array_equal(m.cover, ref.cover)
    assert m.meta["format_version"] == 2 and m.meta["geometry_hash"] == robot.geometry_hash()
    assert m.meta["kind"] == "radius_map" and (m.meta["criterion"], m.meta["criterion_version"]) == (
        CRITERION, CRITERION_VERSION)
    assert m.meta["free_actuators"] == [1, 2, 3] and m.epsilon == 0.05 and m.delta == 0.03
    with np.load(small_map_file, allow_pickle=False) as data:
        assert data["x"].dtype == np.float64 and data["domain"].dtype == bool
        assert data["cover"].dtype == np.int64 and data["meta"].dtype.kind == "U"


def rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    np.savez(path, **arrays)


def test_truncated_file_is_a_clear_error(robot, small_map_file):
    data = small_map_file.read_bytes()
    small_map_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(MapFileError,
                       match=r"truncated or not a map file; rebuild it with: ros2 run prrr_planner build_map"):
        load_map(small_map_file, robot)


def test_missing_file_is_a_clear_error(robot, tmp_path):
    with pytest.raises(MapFileError, match=r"does not exist; rebuild it with: ros2 run prrr_planner build_map"):
        load_map(tmp_path / "nope.npz", robot)


def test_wrong_version_is_a_clear_error(robot, small_map_file):
    with np.load(small_map_file, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    rewrite(small_map_file, meta=np.array(json.dumps({**meta, "format_version": 99})))
    with pytest.raises(MapFileError, match=r"format version 99.*ros2 run prrr_planner build_map .*--redundancy 3"):
        load_map(small_map_file, robot)


@pytest.mark.parametrize("change", [{"criterion_version": CRITERION_VERSION + 1}, {"criterion": "manipulability"},
                                    {"criterion": None}])
def test_a_map_of_another_or_no_criterion_is_refused(robot, small_map_file, change):
    with np.load(small_map_file, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    meta = {k: v for k, v in {**meta, **change}.items() if v is not None}
    rewrite(small_map_file, meta=np.array(json.dumps(meta)))
    match = "lacks ['criterion']" if "criterion" not in meta else "stale: built by criterion"
    with pytest.raises(MapFileError, match=re.escape(match) + r".*rebuild it with: ros2 run prrr_planner build_map"):
        load_map(small_map_file, robot)


def test_a_2d_map_of_format_version_1_is_refused_with_the_rebuild_command(robot, small_map_file):
    with np.load(small_map_file, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    old = {k: v for k, v in meta.items() if k not in ("kind", "criterion", "criterion_version")}
    rewrite(small_map_file, meta=np.array(json.dumps({**old, "format_version": 1})))
    with pytest.raises(MapFileError, match=r"format version 1, this package reads radius_map format version 2; "
                                           r"rebuild it with: ros2 run prrr_planner build_map .*--redundancy 3"):
        load_map(small_map_file, robot)


def test_wrong_geometry_and_redundancy_are_clear_errors(robot, small_map_file):
    other = Robot(dataclasses.replace(robot.config, characteristic_length=0.3))
    with pytest.raises(MapFileError, match=r"another robot geometry.*ros2 run prrr_planner build_map"):
        load_map(small_map_file, other)
    with pytest.raises(MapFileError, match=r"redundancy r = 3, the robot uses r = 1.*--redundancy 1"):
        load_map(small_map_file, robot.with_redundancy(1))
    with pytest.raises(MapFileError, match=r"epsilon = 0.05, expected 0.1"):
        load_map(small_map_file, robot, expect={"epsilon": 0.1})


@pytest.mark.parametrize("change, match", [
    ({"radius": np.zeros((3, 3))}, "'radius' must be float64"),
    ({"domain": np.zeros((27, 27), dtype=np.int8)}, "'domain' must be bool"),
    ({"cover": np.array([[0, 1, 2]])}, "'cover' must be int"),
    ({"meta": np.array("{not json")}, "not valid JSON"),
    ({"cover": np.array([[10_000, 0]])}, "outside the grid"),
])
def test_corrupt_arrays_are_clear_errors(robot, small_map_file, change, match):
    rewrite(small_map_file, **change)
    with pytest.raises(MapFileError, match=match):
        load_map(small_map_file, robot)


def test_pickled_object_arrays_are_refused(robot, small_map_file):
    rewrite(small_map_file, meta=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(MapFileError, match="cannot be read"):
        load_map(small_map_file, robot)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_shipped_maps_match_shipped_robot(robot, r):
    path = ROOT / "config" / "maps" / f"radius_map_r{r}.npz"
    m = load_map(path, robot.with_redundancy(r))
    assert m.meta["free_actuators"] == list(range(1, r + 1))
    assert (m.delta, m.epsilon, m.meta["samples"], m.phi0) == (0.005, 0.05, 64, 0.0)
    assert m.x[0] == 0.0 and m.x[-1] == pytest.approx(1.2) and m.y[-1] == pytest.approx(1.1)
    assert m.domain.sum() > 20_000 and 0.02 < m.radius.max() <= m.meta["max_radius"]
    assert zipfile.is_zipfile(path)


@pytest.mark.slow
@pytest.mark.parametrize("r", [1, 2, 3])
def test_shipped_maps_are_what_the_builder_makes_now(robot, r):
    """Rebuilding with the recorded settings reproduces the shipped arrays exactly (so they are current)."""
    shipped = load_map(ROOT / "config" / "maps" / f"radius_map_r{r}.npz", robot.with_redundancy(r))
    meta = shipped.meta
    settings = RadiusMapSettings(delta=meta["delta"], epsilon=meta["epsilon"], samples=meta["samples"],
                                 seed=meta["seed"], phi0=meta["phi0"], max_radius=meta["max_radius"])
    fresh = build_radius_map(robot.with_redundancy(r), settings)
    for name in ("x", "y", "radius", "domain", "cover"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(shipped, name))


def test_from_files_reads_the_map_file_once(monkeypatch):
    from prrr_planner.core.maps import map_file
    from prrr_planner.core.planner import RedundancyPlanner
    reads = []
    read = map_file._read
    monkeypatch.setattr(map_file, "_read", lambda path, fail: reads.append(path) or read(path, fail))
    maps = ROOT / "config" / "maps"
    planner = RedundancyPlanner.from_files(ROOT / "config" / "robot.yaml", maps / "radius_map_r2.npz")
    assert planner.robot.redundancy == planner.map.redundancy == 2
    assert len(reads) == 1
