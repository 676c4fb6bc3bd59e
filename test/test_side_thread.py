"""The side thread that runs one half of a compiled step while the caller runs the other (no ROS)."""

from __future__ import annotations

import threading

import pytest

from prrr_planner.core.execution import side_thread


def test_both_returns_in_order_and_runs_the_second_elsewhere():
    here = threading.get_ident()
    first, second = side_thread.both(lambda: ("a", threading.get_ident()), lambda: ("b", threading.get_ident()))
    assert first == ("a", here)
    assert second[0] == "b" and second[1] != here


def test_an_exception_of_either_half_is_raised_after_both_finished():
    ran = []

    def boom():
        raise ValueError("second half")

    with pytest.raises(ValueError, match="second half"):
        side_thread.both(lambda: ran.append("first"), boom)
    assert ran == ["first"]
    with pytest.raises(KeyError):
        side_thread.both(lambda: {}["missing"], lambda: ran.append("second"))
    assert ran == ["first", "second"]                  # the second half still ran, and was collected
    assert side_thread.both(lambda: 1, lambda: 2) == (1, 2)   # the next call gets its own results


def test_a_call_while_the_thread_is_busy_runs_both_halves_here():
    here = threading.get_ident()
    inner = side_thread.both(lambda: side_thread.both(threading.get_ident, threading.get_ident), lambda: None)[0]
    assert inner == (here, here)
