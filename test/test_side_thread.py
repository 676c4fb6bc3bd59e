"""The side thread that runs one half of a compiled step while the caller runs the other (no ROS)."""

from __future__ import annotations

import signal
import threading
import time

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
    hold_up = side_thread._Half(lambda: release.wait(10.0))
    side._work.put(hold_up)                                            # the thread is held up elsewhere
    here = threading.get_ident()
    assert side.both(lambda: "a", threading.get_ident) == ("a", here)
    with pytest.raises(ZeroDivisionError):                             # a failing half run here is raised here
        side.both(lambda: None, lambda: 1 / 0)
    with pytest.raises(KeyError):                                      # the first's error wins over the second's
        side.both(lambda: {}["first"], lambda: exec("raise SystemExit"))
    release.set()
    assert hold_up.done.wait(10.0) and hold_up.value is True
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


def test_a_caller_interrupted_while_it_waits_leaves_no_result_for_the_next_call():
    side = side_thread._SideThread()
    begun = threading.Event()

    def slow_second():
        begun.set()
        time.sleep(0.3)
        return "old second"

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.1)                      # Ctrl-C while waiting for the thread
        with pytest.raises(KeyboardInterrupt):
            side.both(lambda: begun.wait(10.0), slow_second)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    time.sleep(0.4)                                                    # the interrupted half is done meanwhile
    begun.clear()
    assert side.both(lambda: begun.wait(10.0) and "new first", lambda: begun.set() or "new second") == \
        ("new first", "new second")
