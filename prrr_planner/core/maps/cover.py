"""Greedy set covers by discs: Alg. 2 (workspace cover) and the path cover of Sec. III-B.

Both are the same greedy set cover, always taking the disc that covers most still-uncovered
elements. The lazy update is the paper's: after a choice only the discs that share a newly covered
element are recounted (the paper's |o - o_max| ≤ ρ_o + ρ_omax test, made exact), and discs that
cover nothing new are never picked again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .. import jit
from ..jit import jit as compiled_function
from .grid import rings


@dataclass(frozen=True)
class Cover:
    """Result of a greedy cover.

    Attributes
    ----------
    chosen : (K,) int, the chosen sets (discs) in the order they were taken.
    covered_by : (n_elements,) int, for each element the chosen set that first covered it
        (-1 if no set contains it).
    """

    chosen: np.ndarray
    covered_by: np.ndarray


def disc_incidence(radius: np.ndarray, domain: np.ndarray, delta: float) -> sp.csr_matrix:
    """Grid discs C(o, ρ_o) as a sparse (nx·ny, nx·ny) bool matrix: row o holds the disc of o.

    Rows of points outside the domain are empty; a domain point's disc always holds itself.
    """
    nx, ny = domain.shape
    ix, iy = np.nonzero(domain)
    rows, cols = [ix * ny + iy], [ix * ny + iy]
    rho = radius[ix, iy]
    for ring in rings(delta, max(float(radius.max(initial=0.0)), delta)):
        reach = rho >= ring.radius - 1e-12
        if not reach.any():
            break
        cx, cy = ix[reach], iy[reach]
        for a, b in ring.offsets.tolist():
            jx, jy = cx + a, cy + b
            inside = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
            rows.append(cx[inside] * ny + cy[inside])
            cols.append(jx[inside] * ny + jy[inside])
    r, c = np.concatenate(rows), np.concatenate(cols)
    return sp.csr_matrix((np.ones(r.size, dtype=bool), (r, c)), shape=(nx * ny, nx * ny))


def greedy_cover(incidence, *, progress: Callable[[int, int], None] | None = None,
                 priority: np.ndarray | None = None, compiled: bool | None = None) -> Cover:
    """Greedy set cover with the lazy gain update; ties go to the lowest set index.

    Parameters
    ----------
    incidence : (n_sets, n_elements) bool, row j = the elements set j covers; a sparse matrix
        (workspace covers, long paths) or a dense ndarray (short path covers, where it is faster).
    progress : called as ``progress(covered, coverable)`` after each choice.
    priority : (n_sets,) non-negative ints: among sets of equal gain take the highest priority,
        then the lowest index.
    compiled : for a dense incidence, run the compiled greedy (core/kernels.py; the same cover, all
        integers); None: when numba is available. (Neither dense greedy calls ``progress``.)
    """
    if isinstance(incidence, np.ndarray):
        inc = incidence.astype(bool, copy=False)
        if _compiled(compiled):
            rank, scale = _keys(np.zeros(inc.shape[0], dtype=np.int64), priority)
            chosen, covered_by = greedy_cover_dense(inc, None if priority is None else rank, scale)
            return Cover(chosen, covered_by)
        return _greedy_cover_dense(inc, priority)
    inc = sp.csr_matrix(incidence, dtype=bool)
    inc.sum_duplicates()
    by_element = inc.T.tocsr()
    gains, scale = _keys(np.diff(inc.indptr), priority)
    covered = np.zeros(inc.shape[1], dtype=bool)
    covered_by = np.full(inc.shape[1], -1, dtype=np.int64)
    coverable = int(np.count_nonzero(np.diff(by_element.indptr)))
    chosen, n_covered = [], 0
    while gains.size:
        j = int(np.argmax(gains))
        if gains[j] < scale:                # gain 0: nothing left to cover
            break
        members = inc.indices[inc.indptr[j]:inc.indptr[j + 1]]
        new = members[~covered[members]]
        covered[new] = True
        covered_by[new] = j
        chosen.append(j)
        n_covered += new.size
        # Only the sets that contain a newly covered element lose gain.
        touched = by_element[new].indices
        np.add.at(gains, touched, -scale)
        if progress is not None:
            progress(n_covered, coverable)
    return Cover(np.asarray(chosen, dtype=np.int64), covered_by)


def _compiled(requested: bool | None) -> bool:
    """Whether to run the compiled greedy: as requested, or (None) whenever numba is available."""
    if requested is False:
        return False
    return jit.use_compiled(True) if requested else jit.available()


def _keys(counts: np.ndarray, priority: np.ndarray | None) -> tuple[np.ndarray, int]:
    """Integer keys gain·R + rank of the priority, and R.

    Decrements by multiples of R keep them exact, so one argmax picks the largest gain, then the
    highest priority, then the lowest index. int64 throughout: gain·R passes int32 for long paths.
    """
    scale, rank = 1, 0
    if priority is not None:
        rank = np.asarray(priority, dtype=np.int64)
        if rank.size and rank.min() < 0:
            raise ValueError("priority must be non-negative integers")
        if rank.shape != counts.shape:
            raise ValueError(f"priority must have one entry per set ({counts.size}); got shape {rank.shape}")
        scale = int(rank.max(initial=0)) + 1
    return np.asarray(counts, dtype=np.int64) * scale + rank, scale


def _greedy_cover_dense(inc: np.ndarray, priority: np.ndarray | None = None) -> Cover:
    """:func:`greedy_cover` for a dense incidence: the same choices, by row sums of its transpose."""
    # (n_elements, n_sets) as uint8: summing a few rows is then a fast contiguous reduction.
    by_element = np.ascontiguousarray(inc.T).view(np.uint8)
    gains, scale = _keys(by_element.sum(axis=0, dtype=np.int32), priority)   # int32 sums: 2x faster
    uncovered = np.ones(inc.shape[1], dtype=np.uint8)
    covered_by = np.full(inc.shape[1], -1, dtype=np.int64)
    chosen = []
    # Few numpy calls per pick: a path cover makes 20-30 picks, each only microseconds of work.
    while gains.size:
        j = int(gains.argmax())
        if gains[j] < scale:                # gain 0: nothing left to cover
            break
        new = np.flatnonzero(by_element[:, j] & uncovered)
        uncovered[new] = 0
        covered_by[new] = j
        chosen.append(j)
        step = by_element[new].sum(axis=0, dtype=np.int32)
        gains -= np.multiply(step, scale, dtype=np.int64) if scale > 1 else step
    return Cover(np.asarray(chosen, dtype=np.int64), covered_by)


def greedy_cover_plain(incidence, priority: np.ndarray | None = None) -> Cover:
    """Reference greedy cover that recounts every set at every step (slow; for tests)."""
    inc = sp.csr_matrix(incidence, dtype=bool).astype(np.int64)
    covered = np.zeros(inc.shape[1], dtype=bool)
    covered_by = np.full(inc.shape[1], -1, dtype=np.int64)
    chosen = []
    while True:
        gains = inc @ (~covered).astype(np.int64)
        j = int(np.argmax(gains)) if gains.size else 0
        if not gains.size or gains[j] <= 0:
            break
        if priority is not None:
            j = int(np.argmax(np.where(gains == gains[j], priority, -np.inf)))
        members = inc.indices[inc.indptr[j]:inc.indptr[j + 1]]
        new = members[~covered[members]]
        covered[new] = True
        covered_by[new] = j
        chosen.append(j)
    return Cover(np.asarray(chosen, dtype=np.int64), covered_by)


# -- the greedy cover ----------------------------------------------------------------------------
@compiled_function
def _greedy_dense_kernel(by_element, rank, scale):
    """Greedy set cover of a dense (n_elements, n_sets) incidence; keys gain·scale + rank (see cover._keys)."""
    n_elements, n_sets = by_element.shape
    gains = np.zeros(n_sets, dtype=np.int64)
    for e in range(n_elements):               # branch-free row sweeps: LLVM vectorizes them
        row = by_element[e]
        for j in range(n_sets):
            gains[j] += np.int64(row[j])
    for j in range(n_sets):
        gains[j] = gains[j] * scale + rank[j]
    uncovered = np.ones(n_elements, dtype=np.bool_)
    covered_by = np.full(n_elements, -1, dtype=np.int64)
    chosen = np.empty(n_sets, dtype=np.int64)
    picks = 0
    while n_sets > 0:
        j = 0
        for c in range(1, n_sets):
            if gains[c] > gains[j]:
                j = c
        if gains[j] < scale:                  # gain 0: nothing left to cover
            break
        for e in range(n_elements):
            if uncovered[e] and by_element[e, j]:
                uncovered[e] = False
                covered_by[e] = j
                row = by_element[e]
                for c in range(n_sets):       # every set holding e loses one
                    gains[c] -= scale * np.int64(row[c])
        chosen[picks] = j
        picks += 1
    return chosen[:picks].copy(), covered_by


def greedy_cover_dense(incidence: np.ndarray, rank: np.ndarray | None, scale: int) -> tuple[np.ndarray, np.ndarray]:
    """Compiled dense greedy: (chosen (K,), covered_by (n_elements,)) for an (n_sets, n_elements) bool array.

    ``rank`` and ``scale`` are the tie-break keys of ``cover._keys`` (None: no priority).
    """
    by_element = np.ascontiguousarray(np.asarray(incidence, dtype=np.bool_).T)    # a view for path covers
    r = np.zeros(by_element.shape[1], dtype=np.int64) if rank is None else np.ascontiguousarray(rank, np.int64)
    return _greedy_dense_kernel(by_element, r, int(scale))
