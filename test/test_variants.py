"""The variants table (no ROS): the single source of what each variant switches on."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from prrr_planner.core.optimize.variants import VARIANTS, Variant, get_variant
from prrr_planner.core.planner import VARIANTS as PLANNER_VARIANTS
from prrr_planner.core.planner import PlannerSettings

PACKAGE = Path(__file__).resolve().parent.parent / "prrr_planner"


def test_table_is_the_papers_four_variants_in_order():
    assert list(VARIANTS) == ["u/s", "c/s", "u/m", "c/m"]
    assert {(v.reduced_points, v.early_termination) for v in VARIANTS.values()} == \
        {(False, False), (False, True), (True, False), (True, True)}
    assert VARIANTS["c/m"] == Variant("c/m", reduced_points=True, early_termination=True)
    assert "early-terminating" in VARIANTS["c/s"].description and "all trajectory" in VARIANTS["c/s"].description
    assert PLANNER_VARIANTS is VARIANTS
    with pytest.raises(TypeError):
        VARIANTS["x/y"] = Variant("x/y", True, True)              # read-only


def test_unknown_names_are_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"one of \('u/s', 'c/s', 'u/m', 'c/m'\), got 'c/x'"):
        get_variant("c/x")
    with pytest.raises(ValueError, match=r"variant must be one of \('u/s'"):
        PlannerSettings(variant="m/c")
    assert get_variant("u/m").reduced_points and not get_variant("u/m").early_termination


def test_no_code_parses_variant_names():
    pattern = re.compile(r"""(endswith|startswith)\(\s*["'](/[sm]|[uc]/)["']""")
    offenders = [f"{p.relative_to(PACKAGE)}:{i}" for p in PACKAGE.rglob("*.py")
                 for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert offenders == []
