"""The compiled twin of :meth:`.path_cover.PathCoverer.cover_numpy` (numba), for both map kinds.

The same pair search, compaction and greedy, one scalar at a time, with the same choices and
tie-breaks (all integers and the same float comparisons), so it returns the same cover as the numpy
reference. A 2-D map is one slice (``phi_step`` 0: points within ``phi_tolerance`` of it are eligible)
and a metric length L of 0 (discs); an orientation map has slices every Δφ and balls in (x, y, L·φ).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from .cover import greedy_kernel


@jit
def _wrap(phi, center):
    """:meth:`PathCoverer.wrap` of one angle."""
    d = phi - center
    return center + math.atan2(math.sin(d), math.cos(d))


@jit
def _nearest_cells(X, x, y, phi, delta, phi_step, center, phi_tolerance, radius2):
    """The nearest grid point (k, i, j) of each eligible trajectory point and its wrapped φ.

    Returns (eligible (M,) bool, cell (M, 3) int64, wrapped (M,) float64). A point is eligible when its
    nearest grid point is on the grid and in the domain and, on a 2-D map (``phi_step`` 0), its φ is
    within ``phi_tolerance`` of the one slice.
    """
    M = X.shape[0]
    n_phi, nx, ny = phi.size, x.size, y.size
    cell = np.zeros((M, 3), dtype=np.int64)
    eligible = np.zeros(M, dtype=np.bool_)
    wrapped = np.zeros(M)
    for e in range(M):
        if phi_step > 0:
            w = _wrap(X[e, 2], center)
            fk = np.rint((w - phi[0]) / phi_step)
        else:
            d = X[e, 2] - phi[0]
            if not abs(math.atan2(math.sin(d), math.cos(d))) <= phi_tolerance:
                continue
            w = _wrap(X[e, 2], center)
            fk = 0.0
        fi = np.rint((X[e, 0] - x[0]) / delta)
        fj = np.rint((X[e, 1] - y[0]) / delta)
        if not (fk >= 0 and fk < n_phi and fi >= 0 and fi < nx and fj >= 0 and fj < ny):   # NaN: outside
            continue
        k, i, j = np.int64(fk), np.int64(fi), np.int64(fj)
        if radius2[(k * nx + i) * ny + j] < 0:
            continue
        cell[e, 0], cell[e, 1], cell[e, 2] = k, i, j
        wrapped[e] = w
        eligible[e] = True
    return eligible, cell, wrapped


@jit
def _pairs(X, x, y, phi, L, radius2, sc, sa, sb, sx, sy, sphi, prefix, slot, eligible, cell, wrapped):
    """(trajectory point, candidate) hits in path order; candidates named by first appearance.

    Returns (pair_point, pair_cand, point_start (M + 1,), cand_key, cand_last, n_pairs, n_cand): the
    pairs of point e are ``point_start[e]:point_start[e + 1]``; ``cand_key`` is each candidate's flat
    grid index and ``cand_last`` the last point it covers along the path. ``slot`` is left all -1.
    """
    M = X.shape[0]
    nx, ny = x.size, y.size
    n_phi = phi.size
    total = 0
    for e in range(M):
        if eligible[e]:
            total += prefix[(cell[e, 0] * nx + cell[e, 1]) * ny + cell[e, 2]]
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
        gk, gi, gj = cell[e, 0], cell[e, 1], cell[e, 2]
        offx = x[gi] - X[e, 0]
        offy = y[gj] - X[e, 1]
        offp = L * (phi[gk] - wrapped[e])          # 0 on a 2-D map
        for c in range(prefix[(gk * nx + gi) * ny + gj]):
            kk, ii, jj = gk + sc[c], gi + sa[c], gj + sb[c]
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
                cand_last[u] = e
                pair_point[n_pairs] = e
                pair_cand[n_pairs] = u
                n_pairs += 1
    point_start[M] = n_pairs
    for u in range(n_cand):
        slot[cand_key[u]] = -1
    return pair_point, pair_cand, point_start, cand_key, cand_last, n_pairs, n_cand


@jit
def _sets(M, n_cand, n_pairs, cand_key, cand_last, pair_point, pair_cand):
    """The candidates as sets in grid order, for :func:`.cover.greedy_kernel`.

    Rewrites ``pair_cand`` to ranks in grid order of ``cand_key`` (ties go to the lowest grid index, as
    in the reference's compaction). Returns (order of the candidates by key, set_start, members, keys,
    scale) with the keys gain·scale + (M - last covered point) of ``cover._keys``.
    """
    order = np.argsort(cand_key[:n_cand])
    rank_of = np.empty(n_cand, dtype=np.int64)
    for r in range(n_cand):
        rank_of[order[r]] = r
    count = np.zeros(n_cand, dtype=np.int64)
    for p in range(n_pairs):
        pair_cand[p] = rank_of[pair_cand[p]]
        count[pair_cand[p]] += 1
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
    keys = np.empty(n_cand, dtype=np.int64)
    for r in range(n_cand):
        keys[r] = count[r] * scale + priority[r]
    return order, set_start, members, keys, scale


@jit
def cover_kernel(X, x, y, phi, delta, phi_step, center, phi_tolerance, L, radius2, sc, sa, sb, sx, sy, sphi,
                 prefix, slot):
    """:meth:`PathCoverer.cover_numpy` one scalar at a time; returns (points, covered_by, from_map).

    Parameters
    ----------
    X : (M, 3) trajectory points, m and rad.
    x, y, phi : the map's grid axes (m, m, rad); one slice for a 2-D map.
    delta, phi_step : their spacings (m, rad); ``phi_step`` 0 for a 2-D map.
    center, phi_tolerance : the centre of the slices and, on a 2-D map, the tolerance on φ, rad.
    L : the metric's characteristic length, m (0 for a 2-D map: discs).
    radius2 : (cells,) squared radii over the (nφ, nx, ny) grid, -1 off the domain.
    sc, sa, sb, sx, sy, sphi : (S,) stencil offsets (φ, x, y) and their metric components, by distance.
    prefix : (cells,) how much of the stencil can reach a point nearest each cell.
    slot : (cells,) int64 scratch, all -1 on entry and on return.
    """
    M = X.shape[0]
    nx, ny = x.size, y.size
    eligible, cell, wrapped = _nearest_cells(X, x, y, phi, delta, phi_step, center, phi_tolerance, radius2)
    pair_point, pair_cand, point_start, cand_key, cand_last, n_pairs, n_cand = _pairs(
        X, x, y, phi, L, radius2, sc, sa, sb, sx, sy, sphi, prefix, slot, eligible, cell, wrapped)
    order, set_start, members, keys, scale = _sets(M, n_cand, n_pairs, cand_key, cand_last, pair_point, pair_cand)
    chosen, covered_by = greedy_kernel(set_start, members, point_start, pair_cand[:n_pairs], keys, scale)
    picks = chosen.size
    pick_of = np.full(n_cand, -1, dtype=np.int64)
    for k in range(picks):
        pick_of[chosen[k]] = k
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
        points[k, 0] = x[rest // ny]
        points[k, 1] = y[rest - (rest // ny) * ny]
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
        else:
            covered_by[e] = pick_of[covered_by[e]]
    return points, covered_by, from_map
