"""Sec. III-B: resample a path (X_D) and pick its optimization points by a greedy cover, for both map kinds.

Candidates are the map's domain grid points o whose neighbourhood C(o, ρ_o) reaches a trajectory
point; the greedy cover of the trajectory points by them gives the optimization points O. A
trajectory point that none covers becomes an optimization point itself, so F over O still bounds F
over the whole path wherever the map gives no guarantee.

One coverer serves both map kinds; they differ only in the data of :class:`CoverGrid`:

- a 2-D :class:`~.radius_map.RadiusMap` is one slice at φ₀ with discs in (x, y); a trajectory point
  is covered by discs only if it is turned at most ``phi_tolerance`` from φ₀;
- an :class:`~.orientation_map.OrientationMap` has slices every Δφ with balls in (x, y, L·φ); a
  trajectory point finds its nearest slice, orientations compared modulo 2π (f depends on φ only
  through R(φ)), so an unwrapped path that has turned a full turn still finds its slices.

:meth:`PathCoverer.cover` runs the compiled twin (:func:`.path_cover_compiled.cover_kernel`) when
asked to: the same pair search, compaction and greedy, one scalar at a time, with the same choices and
tie-breaks (all integers and the same float comparisons), so it returns the same cover as the numpy
reference :meth:`PathCoverer.cover_numpy`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from .. import jit
from ..kinematics.angles import wrap_angle
from .cover import greedy_cover
from .orientation_map import OrientationMap
from .path_cover_compiled import cover_kernel
from .radius_map import RadiusMap


@dataclass(frozen=True)
class PathCover:
    """Optimization points of one path.

    Attributes
    ----------
    optimization_points : (K, 3) poses (x, y, φ), m and rad; map points carry their slice's φ.
    covered_by : (M,) int, index into ``optimization_points`` of the point covering each trajectory point.
    from_map : (K,) bool, True for map grid points, False for trajectory points taken as they are.
    """

    optimization_points: np.ndarray
    covered_by: np.ndarray
    from_map: np.ndarray


def unwrap_yaw(poses) -> np.ndarray:
    """Poses (N, 3) with φ made continuous: each step turns the short way (|Δφ| ≤ π).

    A path may still turn several times in total; only the step between consecutive poses is
    taken modulo 2π, as a user giving yaw angles in (-π, π] means it.
    """
    p = np.array(poses, dtype=np.float64).reshape(-1, 3)
    if len(p):
        p[:, 2] = np.unwrap(p[:, 2])
    return p


def resample_path(poses: np.ndarray, spacing: float, characteristic_length: float) -> np.ndarray:
    """Resample so consecutive points are at most ``spacing`` apart in the pose metric (x, y, L·φ).

    φ is first unwrapped (:func:`unwrap_yaw`), so every step turns the short way and by at most
    ``spacing / L`` rad: an in-place rotation is split like a translation, and the joint-space
    interpolation between trajectory points stays on the pose's branch of the forward kinematics.
    Keeps every vertex (consecutive duplicates are dropped); x, y and φ are interpolated linearly
    along each segment. Returns X_D of shape (M, 3).

    Parameters
    ----------
    poses : (N, 3) x [m], y [m], φ [rad].
    spacing : largest step, m (rotation counted as L·|Δφ|).
    characteristic_length : L, m (the platform circumradius of J_h's scaling).
    """
    p = unwrap_yaw(poses)
    if len(p) > 1:
        step = np.abs(np.diff(p, axis=0)).max(axis=1)
        p = p[np.r_[True, step > 0]]
    if len(p) < 2:
        return p.copy()
    d = np.diff(p, axis=0)
    seg = np.maximum(np.hypot(d[:, 0], d[:, 1]), characteristic_length * np.abs(d[:, 2]))
    pieces = np.maximum(np.ceil(seg / spacing - 1e-9).astype(np.int64), 1)
    # Point j of segment i sits at t = j / pieces_i; vertices are t = 0 and the final pose.
    seg_index = np.repeat(np.arange(len(seg)), pieces)
    t = (np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[seg_index]
    out = p[seg_index] + t[:, None] * d[seg_index]
    return np.vstack([out, p[-1:]])



@dataclass(frozen=True, eq=False)
class CoverGrid:
    """What the path cover reads of a map: the same fields for both map kinds.

    Attributes
    ----------
    x : (nx,) grid x, m.    y : (ny,) grid y, m.
    phi : (nφ,) slice orientations, rad; one slice at φ₀ for a 2-D map.
    radius : (nφ, nx, ny) ρ_o, m; -1 off the domain, so one comparison also rejects non-domain points.
    delta : δ, m.
    phi_step : Δφ, rad; 0 for a 2-D map, whose one slice takes the poses within ``phi_tolerance`` of φ₀.
    length : L of the metric (x, y, L·φ), m; 0 for a 2-D map, whose neighbourhoods are discs in (x, y).
    """

    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    radius: np.ndarray
    delta: float
    phi_step: float
    length: float


def cover_grid(radius_map: RadiusMap | OrientationMap) -> CoverGrid:
    """The :class:`CoverGrid` of either map kind."""
    m = radius_map
    radius = np.where(m.domain, m.radius, -1.0)
    if isinstance(m, OrientationMap):
        return CoverGrid(m.x, m.y, m.phi, radius, m.delta, m.phi_step, m.characteristic_length)
    return CoverGrid(m.x, m.y, np.array([m.phi0]), radius[None], m.delta, 0.0, 0.0)


class PathCoverer:
    """Neighbourhood queries against one map of either kind; ``cover(X)`` gives the optimization points.

    The grid is regular, so the grid points within ρ_max of a trajectory point are a fixed stencil of
    (φ, x, y) offsets around its nearest grid point, sorted by distance; each point walks only the
    prefix that the largest radius in a box around it can reach (a pair search by stencil beats a
    k-d tree over the domain; see docs/benchmark.md, notes from the restructuring).

    Parameters
    ----------
    radius_map : a :class:`~.radius_map.RadiusMap` or an :class:`~.orientation_map.OrientationMap`.
    phi_tolerance : on a 2-D map, trajectory points whose |φ - φ₀| exceeds this (rad) are not covered by
        discs; an orientation map covers every φ within its slices and does not read it.
    compiled : run the compiled twin (resolved by the caller; default: whenever numba is available).
    """

    def __init__(self, radius_map: RadiusMap | OrientationMap, phi_tolerance: float = 1e-3, *,
                 compiled: bool = jit.available()):
        self.map = radius_map
        self.phi_tolerance = float(phi_tolerance)
        self.compiled = bool(compiled)
        g = self.grid = cover_grid(radius_map)
        self._shape = n_phi, nx, ny = g.radius.shape
        self._center = 0.5 * (float(g.phi[0]) + float(g.phi[-1]))
        h = g.length * g.phi_step
        # A trajectory point lies within half a cell diagonal of its nearest grid point.
        slack = 0.5 * np.sqrt(2 * g.delta ** 2 + h ** 2)
        reach = float(g.radius.max(initial=0.0)) + slack + 1e-12
        na, nc = int(np.ceil(reach / g.delta)), (int(np.ceil(reach / h)) if h > 0 else 0)
        c, a, b = (v.ravel() for v in np.meshgrid(np.arange(-nc, nc + 1), np.arange(-na, na + 1),
                                                  np.arange(-na, na + 1), indexing="ij"))
        dist = np.sqrt(g.delta ** 2 * (a * a + b * b) + h ** 2 * (c * c))
        near = dist <= reach
        order = np.argsort(dist[near], kind="stable")
        dist = dist[near][order]
        self._sc, self._sa, self._sb = c[near][order], a[near][order], b[near][order]
        self._sx, self._sy, self._sphi = g.delta * self._sa, g.delta * self._sb, h * self._sc     # metric, m
        self._radius = g.radius.ravel()
        self._radius2 = np.where(self._radius >= 0, (self._radius + 1e-12) ** 2, -1.0)
        # The largest radius around each cell bounds the stencil prefix that can reach a point nearest it:
        # over the stencil itself on one slice, over its bounding box (a separable filter, far faster on
        # millions of cells) across slices.
        window = {"footprint": near.reshape(1, 2 * na + 1, 2 * na + 1)} if nc == 0 else \
            {"size": (2 * nc + 1, 2 * na + 1, 2 * na + 1)}
        local_max = ndimage.maximum_filter(np.maximum(g.radius, 0.0), mode="constant", cval=0.0, **window)
        self._prefix = np.searchsorted(dist, local_max.ravel() + slack + 1e-12, side="right")
        self._lookup = np.zeros(self._radius.size, dtype=np.int64)          # scratch of cover_numpy()
        self._slot = np.full(self._radius.size, -1, dtype=np.int64)         # scratch of the kernel
        self._axes = tuple(np.ascontiguousarray(v, dtype=np.float64) for v in (g.x, g.y, g.phi))
        self._offsets = tuple(np.ascontiguousarray(v) for v in (self._sc, self._sa, self._sb,
                                                                 self._sx, self._sy, self._sphi))
        if self.compiled:                     # compile or load the kernel now, not on the first path
            self.cover(np.zeros((0, 3)))

    def wrap(self, phi: np.ndarray) -> np.ndarray:
        """φ moved by whole turns into (centre - π, centre + π] of the map's slices, rad."""
        phi = np.asarray(phi, dtype=np.float64)
        return self._center + wrap_angle(phi - self._center)

    def nearest(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest grid point of each pose: flat index, its pose (M, 3), and whether it is in the domain.

        ``poses`` is (M, 3) (x [m], y [m], φ [rad]); on a 2-D map also (M, 2) (x, y): its one slice
        is nearest to every φ (the tolerance on φ is the cover's, see :meth:`cover_numpy`).
        """
        g = self.grid
        poses = np.asarray(poses, dtype=np.float64)
        poses = poses.reshape(-1, 2 if poses.ndim == 2 and poses.shape[1] == 2 else 3)
        if poses.shape[1] == 2 and g.phi_step > 0:
            raise ValueError("an orientation map needs poses (M, 3) = (x, y, phi)")
        with np.errstate(invalid="ignore"):
            i = np.rint((poses[:, 0] - g.x[0]) / g.delta)
            j = np.rint((poses[:, 1] - g.y[0]) / g.delta)
            k = (np.rint((self.wrap(poses[:, 2]) - g.phi[0]) / g.phi_step) if g.phi_step > 0
                 else np.zeros(len(poses)))
        n_phi, nx, ny = self._shape
        inside = (k >= 0) & (k < n_phi) & (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        k, i, j = (np.where(inside, v, 0).astype(np.int64) for v in (k, i, j))
        flat = (k * nx + i) * ny + j
        grid = np.column_stack([g.x[i], g.y[j], g.phi[k]])
        return flat, grid, inside & (self._radius[flat] >= 0)

    def in_domain(self, poses: np.ndarray) -> np.ndarray:
        """Whether the grid point nearest each pose (see :meth:`nearest`) is in the map's domain, (M,) bool."""
        return self.nearest(poses)[2]

    def radius_at(self, poses: np.ndarray) -> np.ndarray:
        """ρ of the grid point nearest each pose (see :meth:`nearest`), m; 0 off the domain."""
        flat, _, ok = self.nearest(poses)
        return np.where(ok, self._radius[flat], 0.0)

    def cover(self, trajectory: np.ndarray) -> PathCover:
        """Optimization points for trajectory points X_D (M, 3), m and rad.

        Map points carry their slice's (x, y, φ); every covered trajectory point lies within ρ_o of its
        optimization point o (in (x, y) on a 2-D map, in (x, y, L·φ) on an orientation map). The
        compiled twin when ``compiled``, else :meth:`cover_numpy`; both give the same cover. Not
        thread-safe: both use scratch arrays of this coverer (give each thread its own coverer).
        """
        if not self.compiled:
            return self.cover_numpy(trajectory)
        g = self.grid
        X = np.ascontiguousarray(np.asarray(trajectory, dtype=np.float64).reshape(-1, 3))
        points, covered_by, from_map = cover_kernel(
            X, *self._axes, float(g.delta), float(g.phi_step), self._center, self.phi_tolerance, float(g.length),
            self._radius2, *self._offsets, self._prefix, self._slot)
        return PathCover(points, covered_by, from_map)

    def cover_numpy(self, trajectory: np.ndarray) -> PathCover:
        """:meth:`cover` in numpy: the readable reference of the compiled twin."""
        X = np.asarray(trajectory, dtype=np.float64).reshape(-1, 3)
        M = len(X)
        flat, grid, ok = self.nearest(X)
        if self.grid.phi_step == 0:           # a 2-D map: discs only for points turned at most the tolerance
            ok &= np.abs(wrap_angle(X[:, 2] - self.grid.phi[0])) <= self.phi_tolerance
        eligible = np.flatnonzero(ok)
        covered_by = np.full(M, -1, dtype=np.int64)
        chosen = np.zeros((0, 3))
        if eligible.size:
            cand, traj = self._hits(X, eligible, flat, grid)
            keys, covered_by = self._greedy(cand, traj, M)
            ck, rest = np.divmod(keys, self._shape[1] * self._shape[2])
            ci, cj = np.divmod(rest, self._shape[2])
            chosen = np.column_stack([self.grid.x[ci], self.grid.y[cj], self.grid.phi[ck]])
        own = np.flatnonzero(covered_by < 0)
        covered_by[own] = len(chosen) + np.arange(own.size)
        points = np.vstack([chosen, X[own]])
        from_map = np.r_[np.ones(len(chosen), dtype=bool), np.zeros(own.size, dtype=bool)]
        return PathCover(points, covered_by, from_map)

    def _hits(self, X, eligible, flat, grid) -> tuple[np.ndarray, np.ndarray]:
        """Every (grid point, trajectory point) pair within the grid point's radius, in path order."""
        count = self._prefix[flat[eligible]]          # each point walks its prefix of the stencil
        row = np.repeat(np.arange(eligible.size), count)
        col = np.arange(row.size) - np.repeat(np.cumsum(count) - count, count)
        point = eligible[row]
        n_phi, nx, ny = self._shape
        gk, rest = np.divmod(flat[point], nx * ny)
        gi, gj = np.divmod(rest, ny)
        kk, ii, jj = gk + self._sc[col], gi + self._sa[col], gj + self._sb[col]
        inside = (kk >= 0) & (kk < n_phi) & (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny)
        keys = np.where(inside, (kk * nx + ii) * ny + jj, 0)
        off = grid[eligible] - np.column_stack([X[eligible, :2], self.wrap(X[eligible, 2])])
        dist2 = (off[:, 0][row] + self._sx[col]) ** 2 + (off[:, 1][row] + self._sy[col]) ** 2
        dist2 += (self.grid.length * off[:, 2][row] + self._sphi[col]) ** 2    # 0 on a 2-D map
        hit = inside & (dist2 <= self._radius2[keys])     # -1 off the domain: never a hit
        return keys[hit], point[hit]

    def _greedy(self, cand: np.ndarray, traj: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray]:
        """The greedy cover of the M trajectory points by the hit grid points; (chosen keys, covered_by (M,))."""
        # Compact the candidate names without sorting: the last write to a lookup table marks one
        # representative per grid point, its last covered trajectory point (only entries written here
        # are read back).
        lookup = self._lookup
        order = np.arange(cand.size)
        lookup[cand] = order
        first = np.flatnonzero(lookup[cand] == order)
        first = first[np.argsort(cand[first], kind="stable")]     # grid order: ties to the lowest index
        lookup[cand[first]] = np.arange(first.size)
        incidence = sp.csr_matrix((np.ones(cand.size, dtype=bool), (lookup[cand], traj)), shape=(first.size, M))
        # Ties go to the neighbourhood whose last covered point comes earliest along the path, so the
        # cover sweeps along the path (fewer points than grid-order ties).
        result = greedy_cover(incidence, priority=M - traj[first], compiled=False)
        rank = np.full(first.size, -1, dtype=np.int64)
        rank[result.chosen] = np.arange(result.chosen.size)
        covered_by = np.full(M, -1, dtype=np.int64)
        covered = result.covered_by >= 0
        covered_by[covered] = rank[result.covered_by[covered]]
        return cand[first[result.chosen]], covered_by


def warm_up() -> None:
    """Compile (or load from the cache) the compiled path cover with the argument types of real covers."""
    m = RadiusMap(np.arange(3.0), np.arange(3.0), np.ones((3, 3)), np.ones((3, 3), dtype=bool),
                  np.zeros((0, 2), dtype=np.int64), {"delta": 1.0, "phi0": 0.0})
    PathCoverer(m, compiled=True).cover(np.zeros((1, 3)))
