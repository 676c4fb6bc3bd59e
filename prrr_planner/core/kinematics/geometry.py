"""The robot's geometry as compiled code reads it: one named record of floats, built once per robot.

Every compiled kernel (the criterion, the optimizer, the motion check, the reconfiguration's segment check)
takes the geometry as an argument, never a global, so that a cached kernel cannot go stale when the robot's
constants change. The values are those the numpy reference computes (``link1 ** 2`` and so on), so that the
kernels round as it does. Python passes them as one float64 array (:func:`kernel_geometry`, cheap for numba
to type at each call); a kernel reads them as a :class:`KernelGeometry` (:func:`as_geometry`): named tuples
of floats, passed by value, field access by name, no reference counting per call.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np

from ..jit import array_or_record, jit
from .forward import FK_MAX_ITERATIONS, fk_tolerance
from .robot import MIN_DISTANCE, MIN_PENALTY, Robot


class ChainConstants(NamedTuple):
    """Constants of one chain G_i-M_i-P_i: rail G_i(λ) = (g0x, g0y) + λ (ux, uy), links, strokes, m (m²)."""

    g0x: float
    g0y: float
    ux: float
    uy: float
    l1: float                   # l_i1
    l1sq: float                 # l_i1²
    l2sq: float                 # l_i2²
    l1sq_minus_l2sq: float      # l_i1² - l_i2²
    ppx: float                  # p_i in the platform frame
    ppy: float
    stroke_min: float
    stroke_max: float
    reach_max: float            # l_i1 + l_i2
    reach_min: float            # |l_i1 - l_i2|


class KernelGeometry(NamedTuple):
    """Everything the compiled kinematics of one robot reads.

    Attributes
    ----------
    chains : the three :class:`ChainConstants`.
    min_d2 : |P - G|² below which a chain is degenerate, m².
    min_penalty : the smallest penalty of an infeasible (or wrong-side) configuration.
    length : the characteristic length L, m.       inv_length : 1/L, 1/m.
    negative_mode : the working mode has σ = -1 (elbow left).
    fk_tolerance : convergence bound of the forward kinematics on |‖P_i - M_i‖² - l_i2²|, m².
    fk_max_iterations : Newton steps of the forward kinematics at most.
    """

    chains: tuple[ChainConstants, ChainConstants, ChainConstants]
    min_d2: float
    min_penalty: float
    length: float
    inv_length: float
    negative_mode: bool
    fk_tolerance: float
    fk_max_iterations: int


_CHAIN_SIZE = len(ChainConstants._fields)
GEOMETRY_SIZE = 3 * _CHAIN_SIZE + len(KernelGeometry._fields) - 1    # the array of kernel_geometry: 49 floats

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _as_array(geometry: KernelGeometry) -> np.ndarray:
    """``geometry`` as the (GEOMETRY_SIZE,) float64 array the kernels take: the chains' fields, then the rest."""
    values = [v for chain in geometry.chains for v in chain] + [float(v) for v in geometry[1:]]
    out = np.array(values, dtype=np.float64)
    out.flags.writeable = False
    return out


def geometry_record(robot: Robot) -> KernelGeometry:
    """The :class:`KernelGeometry` of ``robot``: its chains' constants, the criterion's and the FK's."""
    cfg = robot.config
    u = cfg.rail_directions
    l1sq, l2sq = cfg.link1 ** 2, cfg.link2 ** 2
    rows = (cfg.base_joints[:, 0], cfg.base_joints[:, 1], u[:, 0], u[:, 1], cfg.link1, l1sq, l2sq,
            l1sq - l2sq, cfg.platform_joints[:, 0], cfg.platform_joints[:, 1], cfg.stroke_min, cfg.stroke_max,
            cfg.link1 + cfg.link2, abs(cfg.link1 - cfg.link2))
    chains = tuple(ChainConstants(*(float(row[i]) for row in rows)) for i in range(3))
    length = float(cfg.characteristic_length)
    return KernelGeometry(chains, MIN_DISTANCE ** 2, MIN_PENALTY, length, 1.0 / length,
                          bool(cfg.mode_sign < 0), fk_tolerance(cfg), FK_MAX_ITERATIONS)


def kernel_geometry(robot: Robot) -> np.ndarray:
    """(GEOMETRY_SIZE,) float64, read-only: ``robot``'s :class:`KernelGeometry` as kernels take it from Python.

    Built once per robot, then cached.
    """
    if robot not in _CACHE:
        _CACHE[robot] = _as_array(geometry_record(robot))
    return _CACHE[robot]


def warm_up_geometry() -> np.ndarray:
    """A geometry of the real types (unit links, no offsets), as :func:`kernel_geometry`: what warm-ups compile with."""
    chain = ChainConstants(0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 2.0, 0.0)
    return _as_array(KernelGeometry((chain, chain, chain), MIN_DISTANCE ** 2, MIN_PENALTY, 1.0, 1.0, False,
                                    2e-12, FK_MAX_ITERATIONS))


@jit
def _chain_from(a, o):
    return ChainConstants(a[o], a[o + 1], a[o + 2], a[o + 3], a[o + 4], a[o + 5], a[o + 6], a[o + 7], a[o + 8],
                          a[o + 9], a[o + 10], a[o + 11], a[o + 12], a[o + 13])


@jit
def _record_from(a):
    """The :class:`KernelGeometry` of an array of :func:`kernel_geometry` (the same float64 values)."""
    o = 3 * _CHAIN_SIZE
    return KernelGeometry((_chain_from(a, 0), _chain_from(a, _CHAIN_SIZE), _chain_from(a, 2 * _CHAIN_SIZE)),
                          a[o], a[o + 1], a[o + 2], a[o + 3], a[o + 4] != 0.0, a[o + 5], int(a[o + 6]))


as_geometry = array_or_record(_record_from)
"""In a kernel: the :class:`KernelGeometry` of its geometry argument, the array of :func:`kernel_geometry`
(from Python) or the record itself (from another kernel)."""


def check_side(side) -> float:
    """``side`` as the criterion reads it: 1.0, -1.0 or 0.0 (either side), or ValueError."""
    value = float(side)
    if value not in (-1.0, 0.0, 1.0):
        raise ValueError(f"side must be +1, -1 (the sign of det A to accept) or 0 (either); got {side!r}")
    return value
