"""Alg. 1 over (x, y, φ): the orientation radius map (the paper defines A(o) in any dimension).

The 2-D map of :mod:`.radius_map` holds for one platform orientation φ₀ only. Here φ is a third grid
axis: slices every Δφ over ``φ₀ ± phi_range``, and neighbourhoods are balls in the metric
(x, y, L·φ), L the characteristic length of J_h's scaling. For every grid point o, ρ_o is the largest
ball radius such that every grid neighbour within it lies on the grid, in the domain, and within ε of
f(o, q) for every sample q ∈ Q_r: the 2-D rule of :func:`.radius_map.radius_from_criterion` with rings
of distinct 3-D grid distances δ_3 = √(δ²(a² + b²) + (L·Δφ)²c²).

The build computes f slice by slice (:func:`.radius_map.criterion_grid` at each φ, the same Q_r as the
2-D map for the same seed) into a temporary memory-mapped array, then the radii of each slice with a
compiled kernel that reads only the slices within ρ_max / (L·Δφ) of it. Both stages run in parallel
over slices (``concurrent.futures.ProcessPoolExecutor``); ``progress`` callbacks let a tool draw bars.

Alg. 2 over (x, y, φ) is then the 2-D greedy cover (:func:`.cover.greedy_cover`) of the domain by
the balls B(o, ρ_o), on the sparse incidence of :func:`ball_incidence` (rows and columns are the
domain points in C order, so ties go to the lowest grid index as in 2-D).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..jit import jit
from ..kinematics.robot import Robot
from .cover import greedy_cover
from .grid import grid_axis
from .radius_map import CRITERION, CRITERION_VERSION, MapMeta, criterion_grid, feasible_grid, sample_actuators

KIND = "orientation_map"


@dataclass(frozen=True)
class OrientationMapSettings:
    """Parameters of Alg. 1 over (x, y, φ).

    Attributes
    ----------
    delta : grid spacing δ in x and y, m.
    phi_step : slice spacing Δφ, rad (default 2°).
    phi_range : slices at φ₀ + kΔφ for |kΔφ| ≤ phi_range, rad (default 1.2).
    phi0 : centre orientation φ₀, rad (a slice always sits on it).
    epsilon : tolerance ε on |f(o', q) - f(o, q)|.
    samples : N_q, random actuator settings in Q_r.
    seed : seed of Q_r (the same Q_r as the 2-D map of that seed).
    max_radius : balls stop growing at this radius, m (in the metric (x, y, L·φ)).
    workspace : ((x_min, x_max), (y_min, y_max)) in m, or None for the robot's workspace box.
    """

    delta: float = 0.005
    phi_step: float = float(np.deg2rad(2.0))
    phi_range: float = 1.2
    phi0: float = 0.0
    epsilon: float = 0.05
    samples: int = 64
    seed: int = 0
    max_radius: float = 0.05
    workspace: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self):
        checks = [(self.delta > 0, "delta must be > 0 m"), (self.phi_step > 0, "phi_step must be > 0 rad"),
                  (0 <= self.phi_range < np.pi, "phi_range must be in [0, pi) rad"),
                  (np.isfinite(self.phi0), "phi0 must be finite"), (self.epsilon > 0, "epsilon must be > 0"),
                  (int(self.samples) == self.samples and self.samples >= 1, "samples must be an integer >= 1"),
                  (self.max_radius >= self.delta, "max_radius must be >= delta")]
        for ok, message in checks:
            if not ok:
                raise ValueError(f"OrientationMapSettings: {message}")


@dataclass(frozen=True, eq=False)
class OrientationMap(MapMeta):
    """The radius map over (x, y, φ), the public contract of orientation map files.

    Attributes
    ----------
    x : (nx,) grid x, m.     y : (ny,) grid y, m.     phi : (nφ,) slice orientations, rad (increasing).
    radius : (nφ, nx, ny) ρ_o in m, ball radius in the metric (x, y, L·φ); 0 outside the domain.
    domain : (nφ, nx, ny) bool, grid points feasible for every sample in Q_r.
    cover : (K, 3) int64 grid indices (iφ, ix, iy) of the greedy cover of the domain by the balls
        B(o, ρ_o) (Alg. 2 over (x, y, φ)), in the order they were chosen.
    meta : provenance (kind, format version, geometry hash, r, ε, δ, Δφ, N_q, seed, criterion, ...).
    """

    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    radius: np.ndarray
    domain: np.ndarray
    cover: np.ndarray
    meta: dict

    @property
    def phi_step(self) -> float:
        return float(self.meta["phi_step"])

    def points(self, index: np.ndarray) -> np.ndarray:
        """Poses (K, 3) (x [m], y [m], φ [rad]) of grid indices (K, 3) = (iφ, ix, iy)."""
        index = np.asarray(index).reshape(-1, 3)
        return np.column_stack([self.x[index[:, 1]], self.y[index[:, 2]], self.phi[index[:, 0]]])


def phi_axis(phi0: float, phi_range: float, phi_step: float) -> np.ndarray:
    """Slices φ₀ + kΔφ, |kΔφ| ≤ phi_range (within rounding), rad; φ₀ is always one of them."""
    n = int(np.floor(phi_range / phi_step + 1e-9))
    return phi0 + phi_step * np.arange(-n, n + 1)


def ball_offsets(delta: float, phi_metric_step: float, max_radius: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid offsets of the 3-D balls, grouped into rings of equal distance.

    Parameters
    ----------
    delta : δ, m.   phi_metric_step : L·Δφ, m.   max_radius : m.

    Returns
    -------
    offsets : (S, 3) int64 (c, a, b) = (φ, x, y) offsets ≠ 0 with distance ≤ max_radius, by distance.
    ring_id : (S,) int64, index of each offset's ring.
    ring_radius : (R,) float64, the distinct distances in increasing order, m.
    """
    na = int(np.floor(max_radius / delta + 1e-9))
    nc = int(np.floor(max_radius / phi_metric_step + 1e-9))
    c, a, b = np.meshgrid(np.arange(-nc, nc + 1), np.arange(-na, na + 1), np.arange(-na, na + 1), indexing="ij")
    c, a, b = c.ravel(), a.ravel(), b.ravel()
    dist = np.sqrt(delta ** 2 * (a * a + b * b) + phi_metric_step ** 2 * (c * c))
    keep = (dist > 0) & (dist <= max_radius + 1e-12)
    order = np.lexsort((b[keep], a[keep], c[keep], dist[keep]))
    offsets = np.column_stack([c[keep], a[keep], b[keep]])[order].astype(np.int64)
    d = dist[keep][order]
    new_ring = np.r_[True, np.diff(d) > 1e-12]
    ring_id = np.cumsum(new_ring) - 1
    return offsets, ring_id.astype(np.int64), d[new_ring]


@jit(nogil=True)
def _slice_radius_kernel(f, domain, center, offsets, ring_id, ring_radius, epsilon):
    """ρ_o of one slice from the slices around it.

    Parameters
    ----------
    f : (m, nx, ny, N_q) float64 criterion of slices lo .. lo + m - 1 (the whole grid's φ extent there).
    domain : (m, nx, ny) bool.
    center : index in 0 .. m - 1 of the slice to compute.
    offsets, ring_id, ring_radius : :func:`ball_offsets`; no |c| exceeds the block around ``center``
        unless that slice is off the grid (a violation, as off-grid x, y are).
    epsilon : ε.

    Returns
    -------
    (nx, ny) float64 radii, m.
    """
    m, nx, ny, nq = f.shape
    out = np.zeros((nx, ny))
    n_off = offsets.shape[0]
    for i in range(nx):
        for j in range(ny):
            if not domain[center, i, j]:
                continue
            rho = ring_radius[ring_id[n_off - 1]] if n_off > 0 else 0.0
            for s in range(n_off):
                kk = center + offsets[s, 0]
                ii = i + offsets[s, 1]
                jj = j + offsets[s, 2]
                ok = 0 <= kk < m and 0 <= ii < nx and 0 <= jj < ny
                if ok:
                    ok = domain[kk, ii, jj]
                if ok:
                    for q in range(nq):
                        if not abs(f[kk, ii, jj, q] - f[center, i, j, q]) <= epsilon:
                            ok = False
                            break
                if not ok:
                    r = ring_id[s]
                    rho = ring_radius[r - 1] if r > 0 else 0.0
                    break
            out[i, j] = rho
    return out


def radius_from_criterion_3d(f: np.ndarray, domain: np.ndarray, delta: float, phi_metric_step: float,
                             epsilon: float, max_radius: float, slices=None) -> np.ndarray:
    """ρ_o for the slices ``slices`` (default all) of a criterion grid ``f`` (nφ, nx, ny, N_q), m.

    Only the slices within ``max_radius / (L·Δφ)`` of each computed slice are read, so ``f`` may be a
    memory map. Returns (len(slices), nx, ny).
    """
    offsets, ring_id, ring_radius = ball_offsets(delta, phi_metric_step, max_radius)
    n_phi = domain.shape[0]
    w = int(np.abs(offsets[:, 0]).max(initial=0))
    slices = range(n_phi) if slices is None else slices
    out = []
    for k in slices:
        lo, hi = max(0, k - w), min(n_phi, k + w + 1)
        block = np.ascontiguousarray(np.asarray(f[lo:hi], dtype=np.float64))
        out.append(_slice_radius_kernel(block, np.ascontiguousarray(np.asarray(domain[lo:hi], dtype=bool)),
                                        k - lo, offsets, ring_id, ring_radius, float(epsilon)))
    return np.stack(out) if out else np.zeros((0,) + domain.shape[1:])


def ball_incidence(radius: np.ndarray, domain: np.ndarray, delta: float, phi_metric_step: float
                   ) -> tuple[sp.csr_matrix, np.ndarray]:
    """Grid balls B(o, ρ_o) in (x, y, L·φ) as a sparse (n, n) bool matrix over the n domain points.

    Row / column i is the i-th domain point in C order of the (nφ, nx, ny) grid; row i holds the
    domain points within ρ_i of it (always itself). Returns the matrix and the (n,) flat grid index
    of each domain point. Grid points of a ball outside the grid or the domain are left out (Alg. 1
    makes them none).
    """
    shape = domain.shape
    flat = np.flatnonzero(domain)
    n = flat.size
    idx = np.int32 if n < 2 ** 31 else np.int64          # int32 halves the ~10⁸ pairs of a full map
    lookup = np.full(domain.size, -1, dtype=idx)
    lookup[flat] = np.arange(n, dtype=idx)
    rho = np.asarray(radius).reshape(-1)[flat]
    order = np.argsort(-rho, kind="stable").astype(idx)   # balls by decreasing radius: an offset reaches a prefix
    rho_sorted = -rho[order]
    k, i, j = np.unravel_index(flat[order], shape)
    rows, cols = [np.arange(n, dtype=idx)], [np.arange(n, dtype=idx)]
    max_r = float(rho.max(initial=0.0))
    if max_r > 0:
        offsets, ring_id, ring_radius = ball_offsets(delta, phi_metric_step, max(max_r, delta))
        reach = np.searchsorted(rho_sorted, -(ring_radius - 1e-12), side="right")   # #balls with ρ ≥ ring
        for (c, a, b), m in zip(offsets.tolist(), reach[ring_id].tolist()):
            if m == 0:
                continue
            kk, ii, jj = k[:m] + c, i[:m] + a, j[:m] + b
            on = (kk >= 0) & (kk < shape[0]) & (ii >= 0) & (ii < shape[1]) & (jj >= 0) & (jj < shape[2])
            target = lookup[(kk[on] * shape[1] + ii[on]) * shape[2] + jj[on]]
            inside = target >= 0
            rows.append(order[:m][on][inside])
            cols.append(target[inside])
    r, c = np.concatenate(rows), np.concatenate(cols)
    inc = sp.csr_matrix((np.ones(r.size, dtype=bool), (r, c)), shape=(n, n))
    return inc, flat


def orientation_cover(radius: np.ndarray, domain: np.ndarray, delta: float, phi_metric_step: float, *,
                      progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """Alg. 2 over (x, y, φ): (K, 3) int64 grid indices (iφ, ix, iy) of the greedy ball cover of the domain."""
    inc, flat = ball_incidence(radius, domain, delta, phi_metric_step)
    report = None
    if progress is not None:
        last = [-1]

        def report(done, total):                     # tens of thousands of picks: report each 0.1 %
            step = max(1, total // 1000)
            if done // step != last[0] or done == total:
                last[0] = done // step
                progress(done, total)
    chosen = greedy_cover(inc, progress=report, compiled=False).chosen      # the reference: it reports progress
    return np.column_stack(np.unravel_index(flat[chosen], domain.shape)).astype(np.int64).reshape(-1, 3)


# ---------------------------------------------------------------------------------------------------
# Parallel build: tasks run in worker processes and talk through memory maps in a temporary directory.

def _criterion_task(robot, x, y, phi_k, q, f_path, d_path, shape, k):
    f = np.lib.format.open_memmap(f_path, mode="r+")
    d = np.lib.format.open_memmap(d_path, mode="r+")
    f[k] = criterion_grid(robot, x, y, phi_k, q)
    d[k] = feasible_grid(robot, x, y, phi_k, q)
    f.flush()
    d.flush()
    return k


def _radius_task(f_path, d_path, delta, h, epsilon, max_radius, k):
    f = np.lib.format.open_memmap(f_path, mode="r")
    d = np.lib.format.open_memmap(d_path, mode="r")
    return k, radius_from_criterion_3d(f, d, delta, h, epsilon, max_radius, slices=[k])[0]


def _run(tasks, workers, progress, stage):
    """Run (fn, args) tasks inline (workers == 1) or in a process pool; results in task order."""
    results = [None] * len(tasks)
    if progress:
        progress(stage, 0, len(tasks))
    if workers == 1:
        for i, (fn, args) in enumerate(tasks):
            results[i] = fn(*args)
            if progress:
                progress(stage, i + 1, len(tasks))
        return results
    # spawn: the parent may hold threads (numba, BLAS); forking them is unsafe.
    with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(fn, *args): i for i, (fn, args) in enumerate(tasks)}
        for done, fut in enumerate(cf.as_completed(futures), 1):
            results[futures[fut]] = fut.result()
            if progress:
                progress(stage, done, len(tasks))
    return results


def build_orientation_map(robot: Robot, settings: OrientationMapSettings = OrientationMapSettings(), *,
                          workers: int | None = None,
                          progress: Callable[[str, int, int], None] | None = None,
                          scratch_dir=None) -> OrientationMap:
    """Alg. 1 over (x, y, φ) for ``robot`` with its redundancy r.

    Parameters
    ----------
    robot : the robot (its r decides Q_r's dimension).
    settings : :class:`OrientationMapSettings`.
    workers : processes (default: all cores); 1 runs everything in this process.
    progress : ``progress(stage, done, total)`` for the stages 'criterion' and 'radius' (slices) and
        'cover' (domain points covered).
    scratch_dir : where the temporary criterion memory map goes (about nφ·nx·ny·N_q·8 bytes).

    Returns
    -------
    OrientationMap
    """
    workers = max(1, os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise ValueError("build_orientation_map: workers must be >= 1")
    box = robot.config.workspace if settings.workspace is None else np.asarray(settings.workspace)
    x = grid_axis(box[0][0], box[0][1], settings.delta)
    y = grid_axis(box[1][0], box[1][1], settings.delta)
    phi = phi_axis(settings.phi0, settings.phi_range, settings.phi_step)
    q = sample_actuators(robot, settings.samples, np.random.default_rng(settings.seed))
    h = robot.config.characteristic_length * settings.phi_step
    shape = (phi.size, x.size, y.size)
    with tempfile.TemporaryDirectory(prefix="prrr_orientation_map_", dir=scratch_dir) as tmp:
        f_path, d_path = str(Path(tmp) / "f.npy"), str(Path(tmp) / "domain.npy")
        np.lib.format.open_memmap(f_path, mode="w+", dtype=np.float64, shape=shape + (len(q),)).flush()
        np.lib.format.open_memmap(d_path, mode="w+", dtype=bool, shape=shape).flush()
        _run([(_criterion_task, (robot, x, y, float(phi[k]), q, f_path, d_path, shape, k)) for k in range(phi.size)],
             workers, progress, "criterion")
        results = _run([(_radius_task, (f_path, d_path, settings.delta, h, settings.epsilon, settings.max_radius,
                                        k)) for k in range(phi.size)], workers, progress, "radius")
        domain = np.array(np.lib.format.open_memmap(d_path, mode="r"))
    radius = np.stack([r for _, r in results])
    report = None if progress is None else (lambda done, total: progress("cover", done, total))
    cover = orientation_cover(radius, domain, settings.delta, h, progress=report)
    return OrientationMap(x, y, phi, radius, domain, cover, orientation_meta(robot, settings, phi))


def orientation_meta(robot: Robot, settings: OrientationMapSettings, phi: np.ndarray) -> dict:
    """Provenance recorded in an orientation map file."""
    return {
        "kind": KIND, "geometry_hash": robot.geometry_hash(), "redundancy": robot.redundancy,
        "free_actuators": [i + 1 for i in robot.free_actuators],
        "epsilon": settings.epsilon, "delta": settings.delta, "samples": int(settings.samples),
        "seed": int(settings.seed), "phi0": settings.phi0, "phi_step": settings.phi_step,
        "phi_range": settings.phi_range, "phi_min": float(phi[0]), "phi_max": float(phi[-1]),
        "max_radius": settings.max_radius, "working_mode": robot.config.working_mode,
        "characteristic_length": robot.config.characteristic_length,
        "criterion": CRITERION, "criterion_version": CRITERION_VERSION,
    }
