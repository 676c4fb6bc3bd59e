"""The side thread that runs one half of a compiled step while the caller runs the other (no ROS)."""

from __future__ import annotations

import threading

import pytest

from prrr_planner.core.execution import side_thread


def test_both_returns_in_order_and_runs_the_second_elsewhere():
    here = threading.get_ident()
    begun = threading.Event()

    def first():                       # still running when the thread begins the second half
        assert begun.wait(10.0)
        return "a", threading.get_ident()

    def second():
        begun.set()
        return "b", threading.get_ident()

    a, b = side_thread.both(first, second)
    assert a == ("a", here)
    assert b[0] == "b" and b[1] != here


def test_a_second_half_not_begun_when_the_first_is_done_runs_here():
    side = side_thread._SideThread()
    release = threading.Event()
    side._work.put(side_thread._Half(lambda: release.wait(10.0)))     # the thread is held up elsewhere
    here = threading.get_ident()
    assert side.both(lambda: "a", threading.get_ident) == ("a", here)
    with pytest.raises(ZeroDivisionError):                             # a failing half run here is raised here
        side.both(lambda: None, lambda: 1 / 0)
    release.set()
    assert side._done.get(timeout=10.0) == (True, True)                # the hold-up's own result, nothing else
    begun = threading.Event()
    a, b = side.both(lambda: begun.wait(10.0) and "a", lambda: begun.set() or threading.get_ident())
    assert a == "a" and b != here                                      # the skipped halves left no result behind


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
