"""Behaviour unchanged, bitwise: the planner and the motion against the golden corpus (test/golden/corpus.py).

The corpus was recorded from the code before the core was restructured (issue 14); a deliberate change
of behaviour re-records it (``python test/golden/corpus.py record``) and says so in its commit.
"""

import numpy as np
import pytest
from golden import corpus


@pytest.fixture(scope="module")
def recorded():
    with np.load(corpus.CORPUS, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal dtype, shape and bytes (NaN equals the same NaN; -0.0 differs from 0.0)."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _compare(recorded, cases, prefix):
    new = corpus.flatten(cases)
    old = {k: v for k, v in recorded.items() if k.startswith(prefix)}
    assert old, f"the corpus has no {prefix} cases"
    assert sorted(new) == sorted(old), sorted(set(new) ^ set(old))[:10]
    different = [k for k in old if not _same_bits(old[k], new[k])]
    assert not different, f"{len(different)} of {len(old)} values differ, e.g. {different[:8]}"


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_plans_are_bitwise_those_of_the_corpus(recorded, compiled):
    _compare(recorded, corpus.plan_cases(compiled), f"plan/{'jit' if compiled else 'ref'}/")


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_motions_and_hand_overs_are_bitwise_those_of_the_corpus(recorded, compiled):
    _compare(recorded, corpus.motion_cases(compiled, recorded), f"motion/{'jit' if compiled else 'ref'}/")


def test_the_corpus_holds_refusals_and_hand_overs(recorded):
    ok = {k: bool(v) for k, v in recorded.items() if k.endswith("/success")}
    assert any(k.startswith("motion/jit/moving/") and v for k, v in ok.items())
    assert any(k.startswith("motion/jit/wild/") and not v for k, v in ok.items())
    assert any(k.startswith("plan/jit/demanding/") and not v for k, v in ok.items())
