"""Compiled twin of :mod:`~prrr_planner.core.execution.motion_bound` (numba): the same operations, in its order.

The intervals are rows of a float array, columns ``SEG, LO, HI, F_LO, F_HI, SLOPE`` (the fields of
:class:`~prrr_planner.core.execution.motion_bound.Intervals`; a segment index is exact in a float). Each
function fills the rows of the intervals not yet proven safe (bound below the minimum), in the order of
the motion, and returns how many: the reference's ``select(lower_bound(...) < min_dexterity)``.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from .motion_bound import SAFETY

SEG, LO, HI, F_LO, F_HI, SLOPE = range(6)


@jit(inline=True)
def _duration(times, seg, lo, hi):
    """motion_bound.durations of one interval, s."""
    return (hi - lo) * (times[seg + 1] - times[seg])


@jit(inline=True)
def lower_bound(times, row):
    """motion_bound.lower_bound of one row: (f_lo + f_hi - K·h) / 2."""
    return 0.5 * (row[F_LO] + row[F_HI] - row[SLOPE] * _duration(times, int(row[SEG]), row[LO], row[HI]))


@jit
def first_intervals(times, dexterity, n, min_dexterity, out):
    """motion_bound.first_intervals of the regular samples, the unproven ones into ``out`` (m, 6); their count."""
    m = dexterity.shape[0] - 1
    own = np.empty(m)
    for k in range(m):
        seg, step = k // n, k % n
        own[k] = abs(dexterity[k + 1] - dexterity[k]) / _duration(times, seg, step / n, (step + 1) / n)
    count = 0
    for k in range(m):
        steepest = own[k]
        if k > 0:
            steepest = max(steepest, own[k - 1])
        if k + 1 < m:
            steepest = max(steepest, own[k + 1])
        row = out[count]
        row[SEG], row[LO], row[HI] = k // n, (k % n) / n, (k % n + 1) / n
        row[F_LO], row[F_HI], row[SLOPE] = dexterity[k], dexterity[k + 1], SAFETY * steepest
        if lower_bound(times, row) < min_dexterity:
            count += 1
    return count


@jit
def halves(times, rows, count, mid, f_mid, min_dexterity, out):
    """motion_bound.halves of the first ``count`` rows at ``mid`` (their midpoints, dexterity ``f_mid``).

    The unproven halves go into ``out`` (2·count, 6), in order; returns their count.
    """
    kept = 0
    for i in range(count):
        for half in range(2):
            row = out[kept]
            row[SEG] = rows[i, SEG]
            row[LO] = rows[i, LO] if half == 0 else mid[i]
            row[HI] = mid[i] if half == 0 else rows[i, HI]
            row[F_LO] = rows[i, F_LO] if half == 0 else f_mid[i]
            row[F_HI] = f_mid[i] if half == 0 else rows[i, F_HI]
            own = SAFETY * (abs(row[F_HI] - row[F_LO]) / _duration(times, int(row[SEG]), row[LO], row[HI]))
            row[SLOPE] = max(rows[i, SLOPE], own)
            if lower_bound(times, row) < min_dexterity:
                kept += 1
    return kept
