"""Sec. III-B: resample a path (X_D) and pick its optimization points by a greedy disc cover.

Candidates are the map's domain grid points o whose disc C(o, ρ_o) reaches a trajectory point;
the greedy cover of the trajectory points by those discs gives the optimization points O. A
trajectory point that no disc covers (outside the map's domain, or turned more than a tolerance away
from the map's orientation φ₀) becomes an optimization point itself, so F over O still bounds F over
the whole path wherever the map gives no guarantee.

:meth:`PathCoverer.cover` runs a compiled kernel (:func:`_cover_kernel`, numba) when numba is
available: the same pair search, compaction and greedy, one scalar at a time, with the same
choices and tie-breaks (all integers and the same float comparisons), so it returns the same
cover as the numpy reference :meth:`PathCoverer.cover_numpy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from ..jit import available as numba_available
from ..jit import jit
from .cover import greedy_cover
from .radius_map import RadiusMap

# Largest dense (trajectory point x candidate disc) incidence, in cells (= bytes). Above it the
# greedy works on a sparse matrix, whose memory and time grow with the (disc, point) pairs only: a
# 221-point circle covers in 1.2 ms dense / 2.2 ms sparse, a 2,913-point path in 32 / 17 ms (r = 1).
DENSE_LIMIT = 2_000_000


@dataclass(frozen=True)
class PathCover:
    """Optimization points of one path.

    Attributes
    ----------
    optimization_points : (K, 3) poses (x, y, φ), m and rad; map points carry φ₀.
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


class PathCoverer:
    """Disc queries against one radius map.

    The map's grid is regular, so the grid points within ρ_max of a trajectory point are a fixed
    stencil of offsets around its nearest grid point: one vectorised pass finds every (grid point,
    trajectory point) pair with |x - o| ≤ ρ_o; each point walks only the prefix of the distance-sorted
    stencil that the largest radius around it can reach. (A cKDTree over the domain needed 2.3 ms for
    the same pairs of a 257-point circle; the full stencil about 0.8 ms. For a 221-point circle the
    whole cover takes 1.1 / 0.9 / 0.9 ms for r = 1 / 2 / 3, against 1.9 / 1.0 / 0.9 ms with the full
    stencil; the greedy is then about half of it. Per-cell lists of the discs that can reach each grid
    cell were tried too: no faster.)

    Parameters
    ----------
    radius_map : the map.
    phi_tolerance : trajectory points whose |φ - φ₀| exceeds this (rad) are not covered by discs.
    """

    def __init__(self, radius_map: RadiusMap, phi_tolerance: float = 1e-3):
        self.map = radius_map
        self.phi_tolerance = float(phi_tolerance)
        delta = radius_map.delta
        rho_max = float(radius_map.radius.max(initial=0.0))
        # A trajectory point lies within δ/√2 of its nearest grid point.
        slack = delta / np.sqrt(2.0)
        reach = int(np.ceil((rho_max + slack) / delta - 1e-9))
        a, b = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1), indexing="ij")
        near = delta * np.hypot(a, b) <= rho_max + slack + 1e-12
        self._pad = reach
        nx, ny = radius_map.domain.shape
        self._shape = (nx + 2 * reach, ny + 2 * reach)
        # ρ on a padded grid, -1 off the domain, so one comparison also rejects non-domain points.
        radius = np.full(self._shape, -1.0)
        radius[reach:reach + nx, reach:reach + ny] = np.where(radius_map.domain, radius_map.radius, -1.0)
        self._radius = radius.ravel()
        self._radius2 = np.where(self._radius >= 0, (self._radius + 1e-12) ** 2, -1.0)
        # The stencil in order of distance, so that a prefix of it holds every disc that can reach a
        # point: around grid point g only offsets within (largest ρ in the stencil around g) + δ/√2
        # can hit, typically a third to a half of the full stencil.
        dist = delta * np.hypot(a[near], b[near])
        order = np.argsort(dist, kind="stable")
        self._stencil = (a[near] * self._shape[1] + b[near]).astype(np.int64)[order]      # flat offsets
        self._stencil_x, self._stencil_y = delta * a[near][order], delta * b[near][order]
        local_max = ndimage.maximum_filter(np.maximum(radius, 0.0), footprint=near, mode="constant", cval=0.0)
        self._prefix = np.searchsorted(dist[order], local_max.ravel() + slack + 1e-12, side="right")
        self._lookup = np.zeros(self._radius.size, dtype=np.int64)             # scratch, see cover()
        self._slot = np.full(self._radius.size, -1, dtype=np.int64)            # scratch of the kernel
        self._compiled = _compiled_available()
        if self._compiled:                    # compile or load the kernel now, not on the first path
            self.cover(np.zeros((0, 3)))

    def nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest grid point of each (x, y): flat padded index, (x, y) in m, and whether in the domain."""
        m = self.map
        i = np.rint((xy[:, 0] - m.x[0]) / m.delta).astype(np.int64)
        j = np.rint((xy[:, 1] - m.y[0]) / m.delta).astype(np.int64)
        inside = (i >= 0) & (i < m.x.size) & (j >= 0) & (j < m.y.size)
        flat = np.where(inside, (i + self._pad) * self._shape[1] + (j + self._pad), 0)
        grid_xy = np.column_stack([m.x[0] + i * m.delta, m.y[0] + j * m.delta])
        return flat, grid_xy, inside & (self._radius[flat] >= 0)

    def in_domain(self, xy: np.ndarray) -> np.ndarray:
        """Whether the grid point nearest each (x, y) is in the map's domain, (M,) bool."""
        return self.nearest(np.asarray(xy, dtype=np.float64).reshape(-1, 2))[2]

    def radius_at(self, xy: np.ndarray) -> np.ndarray:
        """ρ of the grid point nearest each (x, y), m; 0 off the domain."""
        flat, _, in_domain = self.nearest(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        return np.where(in_domain, self._radius[flat], 0.0)

    def cover(self, trajectory: np.ndarray) -> PathCover:
        """Optimization points for trajectory points X_D (M, 3), m and rad.

        The compiled kernel when numba is available (about 0.1 ms for a 221-point circle), else
        :meth:`cover_numpy`; both give the same cover. Not thread-safe: both use scratch arrays of
        this coverer (give each thread its own coverer).
        """
        if not self._compiled:
            return self.cover_numpy(trajectory)
        m = self.map
        X = np.ascontiguousarray(np.asarray(trajectory, dtype=np.float64).reshape(-1, 3))
        points, covered_by, from_map = _cover_kernel(
            X, float(m.x[0]), float(m.y[0]), float(m.delta), m.x.size, m.y.size, self._pad, self._shape[1],
            self._radius2, self._stencil, self._stencil_x, self._stencil_y, self._prefix, float(m.phi0),
            self.phi_tolerance, self._slot)
        return PathCover(points, covered_by, from_map)

    def cover_numpy(self, trajectory: np.ndarray) -> PathCover:
        """:meth:`cover` in numpy: the readable reference of the compiled kernel."""
        m = self.map
        X = np.asarray(trajectory, dtype=np.float64).reshape(-1, 3)
        M = len(X)
        flat, grid_xy, in_domain = self.nearest(X[:, :2])
        phi_ok = np.abs(np.angle(np.exp(1j * (X[:, 2] - m.phi0)))) <= self.phi_tolerance
        eligible = np.flatnonzero(phi_ok & in_domain)
        covered_by = np.full(M, -1, dtype=np.int64)
        chosen_xy = np.zeros((0, 2))
        if eligible.size:
            # (trajectory point, stencil offset) pairs, point by point in path order: each point's prefix.
            count = self._prefix[flat[eligible]]
            row = np.repeat(np.arange(eligible.size), count)
            col = np.arange(row.size) - np.repeat(np.cumsum(count) - count, count)
            point = eligible[row]
            keys = flat[point] + self._stencil[col]                               # candidate grid points
            off = grid_xy[eligible] - X[eligible, :2]                             # nearest grid point - x
            dist2 = off[:, 0][row] + self._stencil_x[col]                         # 1-D gathers: fastest
            dist2 *= dist2
            dy = off[:, 1][row] + self._stencil_y[col]
            dy *= dy
            dist2 += dy
            hit = dist2 <= self._radius2[keys]        # -1 off the domain: never a hit
            cand = keys[hit]
            traj = point[hit]
            # Compact the candidate names without sorting: the last write to a lookup table marks
            # one representative per grid point (only entries written here are read back).
            lookup = self._lookup
            order = np.arange(cand.size)
            lookup[cand] = order
            first = np.flatnonzero(lookup[cand] == order)
            first = first[np.argsort(cand[first], kind="stable")]   # grid order: ties go to the lowest index
            lookup[cand[first]] = np.arange(first.size)
            if M * first.size <= DENSE_LIMIT:
                incidence = np.zeros((M, first.size), dtype=bool)     # trajectory point x candidate
                incidence[traj, lookup[cand]] = True
                incidence = incidence.T
            else:                              # long paths: memory in proportion to the pairs
                incidence = sp.csr_matrix((np.ones(cand.size, dtype=bool), (lookup[cand], traj)),
                                          shape=(first.size, M))
            # Ties go to the disc whose last covered point comes earliest along the path, so the cover
            # sweeps along the path (3-4 % fewer points on random circles than grid-order ties).
            result = greedy_cover(incidence, priority=M - traj[first])
            gi, gj = np.divmod(cand[first[result.chosen]], self._shape[1])
            chosen_xy = np.column_stack([m.x[0] + (gi - self._pad) * m.delta, m.y[0] + (gj - self._pad) * m.delta])
            rank = np.full(first.size, -1, dtype=np.int64)
            rank[result.chosen] = np.arange(result.chosen.size)
            covered = result.covered_by >= 0
            covered_by[covered] = rank[result.covered_by[covered]]
        own = np.flatnonzero(covered_by < 0)
        covered_by[own] = len(chosen_xy) + np.arange(own.size)
        map_points = np.column_stack([chosen_xy, np.full(len(chosen_xy), m.phi0)])
        points = np.vstack([map_points, X[own]])
        from_map = np.r_[np.ones(len(chosen_xy), dtype=bool), np.zeros(own.size, dtype=bool)]
        return PathCover(points, covered_by, from_map)


def _compiled_available() -> bool:
    return numba_available()


@jit(inline=False)
def greedy_over_pairs(M, n_cand, n_pairs, cand_key, cand_last, pair_point, pair_cand, point_start):
    """Sec. III-B's greedy over candidate sets given as (point, candidate) pairs; compiled, shared by the covers.

    ``pair_cand`` is rewritten to ranks in grid order of ``cand_key`` (ties go to the lowest grid index, as
    in the numpy reference), and among equal gains the set whose last covered point comes earliest along
    the path wins (``cand_last``). Returns (order of the candidates by key, chosen ranks, number chosen,
    covered_by (M,): the pick covering each point, -1 where none).
    """
    # Sets in grid order (ties go to the lowest grid index), as the reference's compaction.
    order = np.argsort(cand_key[:n_cand])
    rank_of = np.empty(n_cand, dtype=np.int64)
    for r in range(n_cand):
        rank_of[order[r]] = r
    count = np.zeros(n_cand, dtype=np.int64)
    for p in range(n_pairs):
        pair_cand[p] = rank_of[pair_cand[p]]
        count[pair_cand[p]] += 1
    # The members of each set (CSR), and the keys gain·scale + priority of cover._keys.
    set_start = np.zeros(n_cand + 1, dtype=np.int64)
    for r in range(n_cand):
        set_start[r + 1] = set_start[r] + count[r]
    fill = set_start[:n_cand].copy()
    members = np.empty(n_pairs, dtype=np.int64)
    for p in range(n_pairs):
        r = pair_cand[p]
        members[fill[r]] = pair_point[p]
        fill[r] += 1
    priority = np.empty(n_cand, dtype=np.int64)
    scale = 1
    for r in range(n_cand):
        priority[r] = M - cand_last[order[r]]
        scale = max(scale, priority[r] + 1)
    gains = np.empty(n_cand, dtype=np.int64)
    for r in range(n_cand):
        gains[r] = count[r] * scale + priority[r]
    covered_by = np.full(M, -1, dtype=np.int64)
    chosen = np.empty(n_cand, dtype=np.int64)
    picks = 0
    while n_cand > 0:
        j = 0
        for c in range(1, n_cand):
            if gains[c] > gains[j]:
                j = c
        if gains[j] < scale:                  # gain 0: nothing left to cover
            break
        for k in range(set_start[j], set_start[j + 1]):
            e = members[k]
            if covered_by[e] < 0:
                covered_by[e] = picks
                for p in range(point_start[e], point_start[e + 1]):
                    gains[pair_cand[p]] -= scale  # every set holding e loses one
        chosen[picks] = j
        picks += 1
    return order, chosen, picks, covered_by


@jit
def _cover_kernel(X, x0, y0, delta, nx, ny, pad, ncols, radius2, stencil, stencil_x, stencil_y, prefix, phi0,
                  phi_tolerance, slot):
    """:meth:`PathCoverer.cover_numpy` one scalar at a time; returns (points, covered_by, from_map).

    Parameters
    ----------
    X : (M, 3) trajectory points, m and rad.
    x0, y0, delta, nx, ny : the map's grid (first point [m], spacing [m], sizes).
    pad, ncols : the padding of the padded grid and its row length.
    radius2 : (cells,) squared disc radii on the padded grid, -1 off the domain.
    stencil, stencil_x, stencil_y : (S,) flat offsets and their (x, y) in m, by distance.
    prefix : (cells,) how much of the stencil can reach a point nearest each cell.
    phi0, phi_tolerance : the map's orientation and the tolerance, rad.
    slot : (cells,) int64 scratch, all -1 on entry and on return.
    """
    M = X.shape[0]
    flat = np.zeros(M, dtype=np.int64)
    gx = np.zeros(M)
    gy = np.zeros(M)
    eligible = np.zeros(M, dtype=np.bool_)
    total = 0
    for e in range(M):
        fi = np.rint((X[e, 0] - x0) / delta)
        fj = np.rint((X[e, 1] - y0) / delta)
        if not (fi >= 0 and fi < nx and fj >= 0 and fj < ny):      # NaN: outside
            continue
        i, j = np.int64(fi), np.int64(fj)
        f = (i + pad) * ncols + (j + pad)
        if radius2[f] < 0:
            continue
        d = X[e, 2] - phi0
        if not abs(math.atan2(math.sin(d), math.cos(d))) <= phi_tolerance:
            continue
        flat[e] = f
        gx[e] = x0 + i * delta
        gy[e] = y0 + j * delta
        eligible[e] = True
        total += prefix[f]
    # (trajectory point, candidate) hits in path order; candidates named by first appearance.
    pair_point = np.empty(total, dtype=np.int64)
    pair_cand = np.empty(total, dtype=np.int64)
    point_start = np.zeros(M + 1, dtype=np.int64)
    cand_key = np.empty(total, dtype=np.int64)
    cand_last = np.empty(total, dtype=np.int64)
    n_pairs = 0
    n_cand = 0
    for e in range(M):
        point_start[e] = n_pairs
        if not eligible[e]:
            continue
        f = flat[e]
        offx = gx[e] - X[e, 0]
        offy = gy[e] - X[e, 1]
        for c in range(prefix[f]):
            key = f + stencil[c]
            dist2 = offx + stencil_x[c]
            dist2 *= dist2
            dy = offy + stencil_y[c]
            dy *= dy
            dist2 += dy
            if dist2 <= radius2[key]:
                u = slot[key]
                if u < 0:
                    u = n_cand
                    slot[key] = u
                    cand_key[u] = key
                    n_cand += 1
                cand_last[u] = e                  # the last point it covers along the path
                pair_point[n_pairs] = e
                pair_cand[n_pairs] = u
                n_pairs += 1
    point_start[M] = n_pairs
    for u in range(n_cand):
        slot[cand_key[u]] = -1
    order, chosen, picks, covered_by = greedy_over_pairs(M, n_cand, n_pairs, cand_key, cand_last, pair_point,
                                                         pair_cand, point_start)
    n_own = 0
    for e in range(M):
        if covered_by[e] < 0:
            n_own += 1
    points = np.empty((picks + n_own, 3))
    from_map = np.zeros(picks + n_own, dtype=np.bool_)
    for k in range(picks):
        key = cand_key[order[chosen[k]]]
        gi = key // ncols
        gj = key - gi * ncols
        points[k, 0] = x0 + (gi - pad) * delta
        points[k, 1] = y0 + (gj - pad) * delta
        points[k, 2] = phi0
        from_map[k] = True
    k = picks
    for e in range(M):
        if covered_by[e] < 0:
            covered_by[e] = k
            points[k, 0] = X[e, 0]
            points[k, 1] = X[e, 1]
            points[k, 2] = X[e, 2]
            k += 1
    return points, covered_by, from_map
