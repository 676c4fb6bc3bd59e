"""The workspace grid of the radius map and the rings of grid offsets that discs grow by."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Ring:
    """Grid offsets (a, b) at one distance δ√(a² + b²) from the centre."""

    radius: float                 # m
    offsets: np.ndarray = field(repr=False)   # (n, 2) int


def grid_axis(lo: float, hi: float, delta: float) -> np.ndarray:
    """lo, lo + δ, ... up to hi (inclusive within rounding), m."""
    n = int(np.floor((hi - lo) / delta + 1e-9)) + 1
    return lo + delta * np.arange(n)


def rings(delta: float, max_radius: float) -> list[Ring]:
    """The distinct grid distances δ√(a² + b²) ≤ max_radius in increasing order, with offsets."""
    n = int(np.floor(max_radius / delta + 1e-9))
    a, b = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    k = (a * a + b * b).ravel()
    offsets = np.column_stack([a.ravel(), b.ravel()])
    keep = (k > 0) & (k <= (max_radius / delta) ** 2 + 1e-9)
    out = []
    for kk in np.unique(k[keep]):
        out.append(Ring(delta * float(np.sqrt(kk)), offsets[k == kk]))
    return out
