"""Sec. III-B over (x, y, φ): optimization points of a rotating path from an orientation map.

The path cover of :mod:`.path_cover` with balls C(o, ρ_o) of an :class:`~.orientation_map.OrientationMap`
in the metric (x, y, L·φ) instead of discs at one φ₀: candidates are the map's domain grid points whose
ball reaches a trajectory point, the greedy cover of the trajectory points by those balls gives the
optimization points (each with its slice's φ). A trajectory point whose nearest grid point is off the
map (outside its φ range or (x, y) box) or off its domain becomes an optimization point itself.

Orientations are compared modulo 2π (f depends on φ only through the rotation R(φ)), so an unwrapped
path that has turned a full turn still finds its slices.

:meth:`OrientationCoverer.cover` runs a compiled kernel (:func:`_cover_kernel`, numba) when numba is
available, else :meth:`OrientationCoverer.cover_numpy`, the readable reference; both give the same cover.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from ..jit import available as numba_available
from ..jit import jit
from .cover import greedy_cover
from .orientation_map import OrientationMap
from .path_cover import DENSE_LIMIT, PathCover, greedy_over_pairs


class OrientationCoverer:
    """Ball queries against one orientation map; ``cover(X) -> PathCover`` like ``PathCoverer``.

    The grid is regular, so the grid points within ρ_max of a trajectory point are a fixed stencil of
    (φ, x, y) offsets around its nearest grid point, sorted by distance; each point walks only the
    prefix that the largest radius in a box around it can reach.

    Parameters
    ----------
    orientation_map : the map.
    phi_tolerance : kept for the planner's coverer contract (``RedundancyPlanner`` compares it with its
        setting); the orientation map covers every φ within its slices, so it is not used here.
    """

    def __init__(self, orientation_map: OrientationMap, phi_tolerance: float = 1e-3):
        m = self.map = orientation_map
        self.phi_tolerance = float(phi_tolerance)
        self._L = m.characteristic_length
        delta, h = m.delta, m.characteristic_length * m.phi_step
        self._h = h
        n_phi, nx, ny = m.domain.shape
        self._shape = (n_phi, nx, ny)
        self._center = 0.5 * (float(m.phi[0]) + float(m.phi[-1]))
        rho_max = float(m.radius.max(initial=0.0))
        # A trajectory point lies within half a cell diagonal of its nearest grid point.
        self._slack = slack = 0.5 * np.sqrt(2 * delta ** 2 + h ** 2)
        reach = rho_max + slack + 1e-12
        na, nc = int(np.ceil(reach / delta)), int(np.ceil(reach / h))
        c, a, b = np.meshgrid(np.arange(-nc, nc + 1), np.arange(-na, na + 1), np.arange(-na, na + 1), indexing="ij")
        c, a, b = c.ravel(), a.ravel(), b.ravel()
        dist = np.sqrt(delta ** 2 * (a * a + b * b) + h ** 2 * (c * c))
        near = dist <= reach
        order = np.argsort(dist[near], kind="stable")
        self._dist = dist[near][order]
        self._sc, self._sa, self._sb = c[near][order], a[near][order], b[near][order]
        self._sx, self._sy, self._sphi = delta * self._sa, delta * self._sb, h * self._sc     # metric, m
        r = np.where(m.domain, m.radius, -1.0)
        self._radius = r.ravel()
        self._radius2 = np.where(self._radius >= 0, (self._radius + 1e-12) ** 2, -1.0)
        # A box around each cell holds its ball, so its maximum bounds the radii that can reach it.
        local_max = ndimage.maximum_filter(np.maximum(r, 0.0), size=(2 * nc + 1, 2 * na + 1, 2 * na + 1),
                                           mode="constant", cval=0.0)
        self._prefix = np.searchsorted(self._dist, local_max.ravel() + slack + 1e-12, side="right")
        self._lookup = np.zeros(self._radius.size, dtype=np.int64)          # scratch, see cover_numpy()
        self._slot = np.full(self._radius.size, -1, dtype=np.int64)         # scratch of the kernel
        self._axes = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (m.x, m.y, m.phi))
        self._offsets = tuple(np.ascontiguousarray(a) for a in (self._sc, self._sa, self._sb,
                                                                 self._sx, self._sy, self._sphi))
        self._compiled = _compiled_available()
        if self._compiled:                    # compile or load the kernel now, not on the first path
            self.cover(np.zeros((0, 3)))

    def wrap(self, phi: np.ndarray) -> np.ndarray:
        """φ moved by whole turns into (centre - π, centre + π] of the map's slices, rad."""
        phi = np.asarray(phi, dtype=np.float64)
        return self._center + np.angle(np.exp(1j * (phi - self._center)))

    def nearest(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest grid point of each pose (M, 3): flat index, its pose (M, 3), and whether in the domain."""
        m = self.map
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        phi = self.wrap(poses[:, 2])
        with np.errstate(invalid="ignore"):
            k = np.rint((phi - m.phi[0]) / m.phi_step)
            i = np.rint((poses[:, 0] - m.x[0]) / m.delta)
            j = np.rint((poses[:, 1] - m.y[0]) / m.delta)
        n_phi, nx, ny = self._shape
        inside = (k >= 0) & (k < n_phi) & (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        k, i, j = (np.where(inside, v, 0).astype(np.int64) for v in (k, i, j))
        flat = (k * nx + i) * ny + j
        grid = np.column_stack([m.x[i], m.y[j], m.phi[k]])
        return flat, grid, inside & (self._radius[flat] >= 0)

    def in_domain(self, poses: np.ndarray) -> np.ndarray:
        """Whether the grid point nearest each pose (M, 3) is in the map's domain, (M,) bool."""
        return self.nearest(poses)[2]

    def radius_at(self, poses: np.ndarray) -> np.ndarray:
        """ρ of the grid point nearest each pose (M, 3), m; 0 off the domain."""
        flat, _, ok = self.nearest(poses)
        return np.where(ok, self._radius[flat], 0.0)

    def cover(self, trajectory: np.ndarray) -> PathCover:
        """Optimization points for trajectory points X_D (M, 3), m and rad.

        Returns a :class:`~.path_cover.PathCover`: map points carry their slice's (x, y, φ); every
        trajectory point lies within ρ_o of its optimization point o in (x, y, L·φ). The compiled
        kernel when numba is available, else :meth:`cover_numpy`; both give the same cover. Not
        thread-safe (scratch arrays of this coverer; give each thread its own coverer).
        """
        if not self._compiled:
            return self.cover_numpy(trajectory)
        m = self.map
        X = np.ascontiguousarray(np.asarray(trajectory, dtype=np.float64).reshape(-1, 3))
        x, y, phi = self._axes
        points, covered_by, from_map = _cover_kernel(
            X, x, y, phi, float(m.delta), float(m.phi_step), self._center, self._L, self._radius2,
            *self._offsets, self._prefix, self._slot)
        return PathCover(points, covered_by, from_map)

    def cover_numpy(self, trajectory: np.ndarray) -> PathCover:
        """:meth:`cover` in numpy: the readable reference of the compiled kernel."""
        m = self.map
        X = np.asarray(trajectory, dtype=np.float64).reshape(-1, 3)
        M = len(X)
        flat, grid, ok = self.nearest(X)
        eligible = np.flatnonzero(ok)
        covered_by = np.full(M, -1, dtype=np.int64)
        chosen = np.zeros((0, 3))
        if eligible.size:
            n_phi, nx, ny = self._shape
            count = self._prefix[flat[eligible]]
            row = np.repeat(np.arange(eligible.size), count)
            col = np.arange(row.size) - np.repeat(np.cumsum(count) - count, count)
            point = eligible[row]
            g = flat[point]
            gk, rest = np.divmod(g, nx * ny)
            gi, gj = np.divmod(rest, ny)
            kk, ii, jj = gk + self._sc[col], gi + self._sa[col], gj + self._sb[col]
            inside = (kk >= 0) & (kk < n_phi) & (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny)
            keys = np.where(inside, (kk * nx + ii) * ny + jj, 0)
            off = grid[eligible] - np.column_stack([X[eligible, :2], self.wrap(X[eligible, 2])])
            dist2 = (off[:, 0][row] + self._sx[col]) ** 2 + (off[:, 1][row] + self._sy[col]) ** 2
            dist2 += (self._L * off[:, 2][row] + self._sphi[col]) ** 2
            hit = inside & (dist2 <= self._radius2[keys])
            cand, traj = keys[hit], point[hit]
            # One representative per grid point (the last write: its last covered trajectory point).
            lookup = self._lookup
            order = np.arange(cand.size)
            lookup[cand] = order
            first = np.flatnonzero(lookup[cand] == order)
            first = first[np.argsort(cand[first], kind="stable")]   # grid order: ties to the lowest index
            lookup[cand[first]] = np.arange(first.size)
            if M * first.size <= DENSE_LIMIT:
                incidence = np.zeros((M, first.size), dtype=bool)
                incidence[traj, lookup[cand]] = True
                incidence = incidence.T
            else:
                incidence = sp.csr_matrix((np.ones(cand.size, dtype=bool), (lookup[cand], traj)),
                                          shape=(first.size, M))
            # As in PathCoverer: ties to the ball whose last covered point comes earliest along the path.
            result = greedy_cover(incidence, priority=M - traj[first])
            ck, rest = np.divmod(cand[first[result.chosen]], nx * ny)
            ci, cj = np.divmod(rest, ny)
            chosen = np.column_stack([m.x[ci], m.y[cj], m.phi[ck]])
            rank = np.full(first.size, -1, dtype=np.int64)
            rank[result.chosen] = np.arange(result.chosen.size)
            covered = result.covered_by >= 0
            covered_by[covered] = rank[result.covered_by[covered]]
        own = np.flatnonzero(covered_by < 0)
        covered_by[own] = len(chosen) + np.arange(own.size)
        points = np.vstack([chosen, X[own]])
        from_map = np.r_[np.ones(len(chosen), dtype=bool), np.zeros(own.size, dtype=bool)]
        return PathCover(points, covered_by, from_map)


def _compiled_available() -> bool:
    return numba_available()


@jit
def _wrap(phi, center):
    """:meth:`OrientationCoverer.wrap` of one angle."""
    d = phi - center
    return center + math.atan2(math.sin(d), math.cos(d))


@jit
def _cover_kernel(X, x, y, phi, delta, phi_step, center, L, radius2, sc, sa, sb, sx, sy, sphi, prefix, slot):
    """:meth:`OrientationCoverer.cover_numpy` one scalar at a time; returns (points, covered_by, from_map).

    Parameters
    ----------
    X : (M, 3) trajectory points, m and rad.
    x, y, phi : the map's grid axes (m, m, rad); delta, phi_step their spacings.
    center, L : the centre of the slices (rad) and the characteristic length (m).
    radius2 : (cells,) squared ball radii over the (nφ, nx, ny) grid, -1 off the domain.
    sc, sa, sb, sx, sy, sphi : (S,) stencil offsets (φ, x, y) and their metric components, by distance.
    prefix : (cells,) how much of the stencil can reach a point nearest each cell.
    slot : (cells,) int64 scratch, all -1 on entry and on return.
    """
    M = X.shape[0]
    n_phi, nx, ny = phi.size, x.size, y.size
    flat = np.zeros(M, dtype=np.int64)
    gk = np.zeros(M, dtype=np.int64)
    gi = np.zeros(M, dtype=np.int64)
    gj = np.zeros(M, dtype=np.int64)
    eligible = np.zeros(M, dtype=np.bool_)
    wrapped = np.zeros(M)
    total = 0
    for e in range(M):
        w = _wrap(X[e, 2], center)
        fk = np.rint((w - phi[0]) / phi_step)
        fi = np.rint((X[e, 0] - x[0]) / delta)
        fj = np.rint((X[e, 1] - y[0]) / delta)
        if not (fk >= 0 and fk < n_phi and fi >= 0 and fi < nx and fj >= 0 and fj < ny):   # NaN: outside
            continue
        k, i, j = np.int64(fk), np.int64(fi), np.int64(fj)
        f = (k * nx + i) * ny + j
        if radius2[f] < 0:
            continue
        flat[e] = f
        gk[e], gi[e], gj[e] = k, i, j
        wrapped[e] = w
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
        offx = x[gi[e]] - X[e, 0]
        offy = y[gj[e]] - X[e, 1]
        offp = L * (phi[gk[e]] - wrapped[e])
        for c in range(prefix[f]):
            kk = gk[e] + sc[c]
            ii = gi[e] + sa[c]
            jj = gj[e] + sb[c]
            if not (kk >= 0 and kk < n_phi and ii >= 0 and ii < nx and jj >= 0 and jj < ny):
                continue
            key = (kk * nx + ii) * ny + jj
            dx = offx + sx[c]
            dy = offy + sy[c]
            dp = offp + sphi[c]
            dist2 = dx * dx + dy * dy
            dist2 += dp * dp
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
        ck = key // (nx * ny)
        rest = key - ck * (nx * ny)
        ci = rest // ny
        cj = rest - ci * ny
        points[k, 0] = x[ci]
        points[k, 1] = y[cj]
        points[k, 2] = phi[ck]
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
