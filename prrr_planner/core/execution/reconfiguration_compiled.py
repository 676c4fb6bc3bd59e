"""The compiled edge check of the reconfiguration search (numba): the safety of segments and of the two ends.

The numpy reference is ``reconfiguration._Edges.safe`` (configurations checked in a batch); these kernels walk
one configuration at a time with the compiled criterion (:func:`~prrr_planner.core.kinematics.compiled.objective`)
and stop at the first unsafe one.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit as compiled_function
from ..kinematics.compiled import objective, platform_joint, singularity_side
from ..kinematics.geometry import as_geometry, warm_up_geometry


@compiled_function
def segment_prefix(a, b, n, geometry, side, floor):
    """Leading samples a + (b - a)·k/n, k = 0..n, of a segment in (x, y, φ, λ₁, λ₂, λ₃) that are safe.

    Safe: feasible, on the side ``side`` of det A (when not 0) and criterion ≥ ``floor`` and > 0, as
    :meth:`reconfiguration._Edges.safe`. Returns the count of safe samples before the first unsafe one (n + 1: all).
    """
    geo = as_geometry(geometry)
    inv = 1.0 / n
    for k in range(n + 1):
        t = k * inv
        f = _criterion(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]),
                       (a[3] + t * (b[3] - a[3]), a[4] + t * (b[4] - a[4]), a[5] + t * (b[5] - a[5])), geo, side)
        if not (f >= floor and f > 0.0):
            return k
    return n + 1


@compiled_function(inline=True)
def _criterion(x, y, phi, lam, geo, side):
    """The penalised criterion (kinematics.compiled.objective) of the configuration (x, y, φ, λ 3-tuple)."""
    ch = geo.chains
    c, s = math.cos(phi), math.sin(phi)
    pt = (platform_joint(ch[0], x, y, c, s), platform_joint(ch[1], x, y, c, s), platform_joint(ch[2], x, y, c, s))
    return objective(lam, pt, geo, side)


@compiled_function
def ends_kernel(a, b, geometry, floor):
    """(side, start safe, goal safe) of configurations a, b (6,), as ``reconfiguration._ends``.

    The side is ±1 where the criterion at a is > 0 on that side of det A, else 0.
    """
    geo = as_geometry(geometry)
    side = singularity_side(a[0], a[1], a[2], (a[3], a[4], a[5]), geometry)
    fa = _criterion(a[0], a[1], a[2], (a[3], a[4], a[5]), geo, side)
    fb = _criterion(b[0], b[1], b[2], (b[3], b[4], b[5]), geo, side)
    return side, fa >= floor and fa > 0.0, fb >= floor and fb > 0.0


def warm_up() -> None:
    """Compile (first start) or load from the cache the edge check's kernel."""
    geo = warm_up_geometry()
    segment_prefix(np.zeros(6), np.ones(6), 2, geo, 0.0, 0.0)
    ends_kernel(np.zeros(6), np.ones(6), geo, 0.0)
