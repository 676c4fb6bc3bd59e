"""Demo and benchmark paths (pose sequences), shape (N, 3) = (x [m], y [m], φ [rad])."""

from __future__ import annotations

import numpy as np


def circle(center, radius: float, n: int, *, phi: float = 0.0, closed: bool = True) -> np.ndarray:
    """``n`` poses on a circle, counter-clockwise from angle 0; ``closed`` repeats the first pose.

    >>> circle((0.6, 0.45), 0.1, 4, closed=False)[:, :2].round(3).tolist()
    [[0.7, 0.45], [0.6, 0.55], [0.5, 0.45], [0.6, 0.35]]
    """
    t = np.linspace(0.0, 2.0 * np.pi, n + 1 if closed else n, endpoint=closed)
    return np.column_stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t),
                            np.full(t.shape, phi)])


def figure_eight(center, size: float, n: int, *, phi: float = 0.0) -> np.ndarray:
    """Lemniscate of Gerono of half-width ``size`` m, ``n + 1`` poses, closed."""
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.column_stack([center[0] + size * np.sin(t), center[1] + size * np.sin(t) * np.cos(t),
                            np.full(t.shape, phi)])
