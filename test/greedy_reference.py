"""The plain greedy set cover, recounting every set at every step: the tests' reference for the lazy greedy."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from prrr_planner.core.maps.cover import Cover


def greedy_cover_plain(incidence, priority: np.ndarray | None = None) -> Cover:
    """Greedy cover by the rows of ``incidence``; ties to the highest priority, then the lowest index."""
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
