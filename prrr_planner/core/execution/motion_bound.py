"""The dexterity between the samples of the motion check: where it may fall below the minimum, bisect.

:func:`~prrr_planner.core.execution.motion_check.check_motion` samples the continuous motion ``substeps``
times per waypoint segment. Between two samples a and b, h apart in time, a dexterity that changes by at
most K per second stays above ``(f_a + f_b - K·h) / 2`` (Lipschitz; the lowest value a K-Lipschitz
function through both samples can reach). The dexterity (the inverse condition number of J_h) is
Lipschitz in J_h (Weyl's inequality bounds the change of every singular value by that of the matrix),
and J_h changes smoothly along the motion away from singularities, which the minimum keeps the motion
from; so its slope varies slowly on the scale of a sample step. K is estimated from the samples:
``SAFETY`` times the steepest slope of the interval and of its two neighbours (and of every interval it
was bisected from), i.e. a slope may double within three sample steps.

An interval whose bound is below ``min_dexterity`` is bisected: its midpoint is sampled (and checked
like every sample), both halves get the bound again, and so on, at most ``DEPTH`` times, down to
1/(substeps·2^DEPTH) of a segment. An interval that is still not proven safe at that step is refused:
the motion is accepted only where the bound holds, so a motion that dips below ``min_dexterity``
between samples is refused, and one whose true minimum is above it by less than K·h_min/2 may be too
(the stated tolerance of the bound). Far from the minimum no interval is bisected: no extra samples.

This module is the numpy reference of the intervals (which to bisect, their halves); the compiled
twin in :mod:`~prrr_planner.core.execution.motion_bound_compiled` repeats its operations in its order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SAFETY = 2.0      # the slope between samples may be up to twice the steepest one measured around them
DEPTH = 8         # bisections at most: the smallest step is 1/(substeps·256) of a segment


@dataclass(frozen=True)
class Intervals:
    """Intervals between samples of the motion, in the order of the motion.

    Attributes
    ----------
    seg : (m,) int, the waypoint segment of each interval.
    lo, hi : (m,) its ends as fractions of the segment.
    f_lo, f_hi : (m,) the dexterity sampled at the ends.
    slope : (m,) the estimated bound K on the dexterity's rate of change, 1/s.
    """

    seg: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    f_lo: np.ndarray
    f_hi: np.ndarray
    slope: np.ndarray

    def __len__(self) -> int:
        return len(self.seg)

    def select(self, keep: np.ndarray) -> Intervals:
        """The intervals where ``keep`` (m,) bool holds, in order."""
        return Intervals(self.seg[keep], self.lo[keep], self.hi[keep], self.f_lo[keep], self.f_hi[keep],
                         self.slope[keep])


def durations(times: np.ndarray, iv: Intervals) -> np.ndarray:
    """(m,) length of each interval, s."""
    return (iv.hi - iv.lo) * (times[iv.seg + 1] - times[iv.seg])


def lower_bound(times: np.ndarray, iv: Intervals) -> np.ndarray:
    """(m,) the lowest dexterity each interval can reach under its slope bound: (f_lo + f_hi - K·h) / 2."""
    return 0.5 * (iv.f_lo + iv.f_hi - iv.slope * durations(times, iv))


def first_intervals(times: np.ndarray, dexterity: np.ndarray, substeps: int) -> Intervals:
    """The intervals between the check's regular samples (``substeps`` per segment, then the last waypoint).

    Parameters
    ----------
    times : (T,) waypoint times, s, T ≥ 2.
    dexterity : ((T - 1)·substeps + 1,) the dexterity of every regular sample, in order.
    substeps : samples per segment.
    """
    n = int(substeps)
    k = np.arange(len(dexterity) - 1)
    seg, step = k // n, k % n
    iv = Intervals(seg, step / n, (step + 1) / n, dexterity[:-1], dexterity[1:], np.zeros(len(k)))
    own = np.abs(iv.f_hi - iv.f_lo) / durations(times, iv)
    steepest = own.copy()
    steepest[1:] = np.maximum(steepest[1:], own[:-1])
    steepest[:-1] = np.maximum(steepest[:-1], own[1:])
    return Intervals(iv.seg, iv.lo, iv.hi, iv.f_lo, iv.f_hi, SAFETY * steepest)


def midpoints(iv: Intervals) -> np.ndarray:
    """(m,) the fraction of the segment at each interval's middle (the next samples)."""
    return 0.5 * (iv.lo + iv.hi)


def halves(times: np.ndarray, iv: Intervals, mid: np.ndarray, f_mid: np.ndarray) -> Intervals:
    """Both halves of every interval (2m,), in order, each with the slope bound of its parent or its own."""
    seg = np.repeat(iv.seg, 2)
    lo = np.column_stack([iv.lo, mid]).ravel()
    hi = np.column_stack([mid, iv.hi]).ravel()
    f_lo = np.column_stack([iv.f_lo, f_mid]).ravel()
    f_hi = np.column_stack([f_mid, iv.f_hi]).ravel()
    out = Intervals(seg, lo, hi, f_lo, f_hi, np.repeat(iv.slope, 2))
    own = SAFETY * (np.abs(f_hi - f_lo) / durations(times, out))
    return Intervals(seg, lo, hi, f_lo, f_hi, np.maximum(out.slope, own))
