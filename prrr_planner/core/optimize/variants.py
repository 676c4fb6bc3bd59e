"""The four variants of the paper (Sec. IV-B, Table II) as data: name -> what each one switches on.

u/s: unchanged fitness over all trajectory points · c/s: early-terminating fitness (Sec. III-C) over all
trajectory points · u/m: unchanged fitness over the optimization points of the radius map (Sec. III-B) ·
c/m: both, the paper's method and the online default. The planner, the node and the benchmarks read
this table; nobody parses the names.

>>> VARIANTS["c/m"].reduced_points, VARIANTS["c/m"].early_termination
(True, True)
>>> [name for name, v in VARIANTS.items() if not v.reduced_points]
['u/s', 'c/s']
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class Variant:
    """One planner variant.

    Attributes
    ----------
    name : 'u/s', 'c/s', 'u/m' or 'c/m'.
    reduced_points : optimize over the map's optimization points O (m) instead of all trajectory
        points X_D (s).
    early_termination : stop evaluating a particle once it cannot beat its personal best (c)
        instead of evaluating every point (u).
    """

    name: str
    reduced_points: bool
    early_termination: bool

    @property
    def description(self) -> str:
        """One line for parameter descriptions and reports."""
        fitness = "early-terminating" if self.early_termination else "unchanged"
        points = "the optimization points" if self.reduced_points else "all trajectory points"
        return f"{self.name}: {fitness} fitness over {points}"


#: name -> :class:`Variant`, in the paper's column order (read-only).
VARIANTS = MappingProxyType({v.name: v for v in (
    Variant("u/s", reduced_points=False, early_termination=False),
    Variant("c/s", reduced_points=False, early_termination=True),
    Variant("u/m", reduced_points=True, early_termination=False),
    Variant("c/m", reduced_points=True, early_termination=True),
)})


def get_variant(name: str) -> Variant:
    """The :class:`Variant` called ``name``; ValueError naming the valid names otherwise."""
    try:
        return VARIANTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"variant must be one of {tuple(VARIANTS)}, got {name!r}") from None
