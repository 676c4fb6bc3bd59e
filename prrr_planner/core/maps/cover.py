"""The greedy set cover of Alg. 2 (workspace cover) and of the path cover (Sec. III-B).

Always take the disc (or ball) that covers most still-uncovered elements. The lazy update is the
paper's: after a choice only the discs that share a newly covered element are recounted (the paper's
|o - o_max| ≤ ρ_o + ρ_omax test, made exact), and discs that cover nothing new are never picked again.

:func:`greedy_cover` is the numpy reference on a sparse incidence (a map build's incidence is far beyond
a dense matrix: n² cells for n domain points); :func:`greedy_kernel` is its compiled twin on the same
compressed rows, called by :func:`greedy_cover` and by the compiled path cover.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .. import jit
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
                 priority: np.ndarray | None = None, compiled: bool = jit.available()) -> Cover:
    """Greedy set cover with the lazy gain update; ties go to the highest priority, then the lowest set index.

    Parameters
    ----------
    incidence : (n_sets, n_elements) bool, row j = the elements set j covers; a scipy sparse matrix or
        anything ``scipy.sparse.csr_matrix`` accepts (a dense array).
    progress : called as ``progress(covered, coverable)`` after each choice (numpy reference only).
    priority : (n_sets,) non-negative ints: among sets of equal gain take the highest priority,
        then the lowest index.
    compiled : run :func:`greedy_kernel` (the same cover, all integers; it calls no ``progress``) instead
        of the numpy reference, as the caller decided (default: whenever numba is available).
    """
    inc = sp.csr_matrix(incidence, dtype=bool)
    inc.sum_duplicates()
    by_element = inc.T.tocsr()
    gains, scale = _keys(np.diff(inc.indptr), priority)
    if compiled:
        chosen, covered_by = greedy_kernel(inc.indptr.astype(np.int64), inc.indices.astype(np.int64),
                                           by_element.indptr.astype(np.int64),
                                           by_element.indices.astype(np.int64), gains, scale)
        return Cover(chosen, covered_by)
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
        np.subtract.at(gains, _rows(by_element, new), scale)
        if progress is not None:
            progress(n_covered, coverable)
    return Cover(np.asarray(chosen, dtype=np.int64), covered_by)


def _rows(matrix: sp.csr_matrix, rows: np.ndarray) -> np.ndarray:
    """The column indices of the given rows of a CSR matrix, concatenated (``matrix[rows].indices``, faster)."""
    start = matrix.indptr[rows]
    count = matrix.indptr[rows + 1] - start
    return matrix.indices[np.repeat(start - np.cumsum(count) + count, count) + np.arange(count.sum())]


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


@jit.jit
def greedy_kernel(set_start, set_elements, element_start, element_sets, keys, scale):
    """:func:`greedy_cover` one scalar at a time on compressed rows; returns (chosen (K,), covered_by).

    Parameters
    ----------
    set_start, set_elements : the elements of set j are ``set_elements[set_start[j]:set_start[j + 1]]``.
    element_start, element_sets : the sets holding element e, likewise (the transpose).
    keys : (n_sets,) int64 gain·scale + priority rank (see ``_keys``); overwritten.
    scale : int, the R of ``_keys``.
    """
    n_sets = set_start.size - 1
    n_elements = element_start.size - 1
    covered_by = np.full(n_elements, -1, dtype=np.int64)
    chosen = np.empty(n_sets, dtype=np.int64)
    picks = 0
    while n_sets > 0:
        j = 0
        for c in range(1, n_sets):
            if keys[c] > keys[j]:
                j = c
        if keys[j] < scale:                   # gain 0: nothing left to cover
            break
        for k in range(set_start[j], set_start[j + 1]):
            e = set_elements[k]
            if covered_by[e] < 0:
                covered_by[e] = j
                for p in range(element_start[e], element_start[e + 1]):
                    keys[element_sets[p]] -= scale    # every set holding e loses one
        chosen[picks] = j
        picks += 1
    return chosen[:picks].copy(), covered_by


def warm_up() -> None:
    """Compile (or load from the cache) :func:`greedy_kernel` with the argument types real covers use."""
    greedy_cover(np.eye(3, dtype=bool), compiled=True)
