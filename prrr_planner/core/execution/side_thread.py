"""A second thread for independent compiled kernels: two halves of one step on two cores.

The motion's compiled kernels release the GIL (numba ``nogil``), so two of them that share no data
run at once on a machine with two cores: :func:`both` runs one on a long-lived daemon thread while
the caller runs the other, and returns both results. The work and its results are the same as one
after the other (the halves are independent and combined in a fixed order), so this changes the
wall time only. A call made while the thread is busy with another caller's work, or with
``PRRR_SIDE_THREAD=0`` in the environment, runs both halves on the caller's thread; so does one whose
second half the thread has not begun by the time the first is done (on a loaded machine the thread
may wait longer for a core than the half takes).
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable

_ENABLED = os.environ.get("PRRR_SIDE_THREAD", "1") != "0"


class _Half:
    """A second half handed to the thread, with its own result; whichever thread claims it first runs it.

    Each call waits on its own half only, so a caller interrupted while it waits (Ctrl-C) leaves nothing
    behind that a later call could take for its own result.
    """

    __slots__ = ("fn", "claimed", "lock", "done", "ok", "value")

    def __init__(self, fn: Callable[[], object]):
        self.fn, self.claimed, self.lock = fn, False, threading.Lock()
        self.done = threading.Event()
        self.ok, self.value = False, None

    def claim(self) -> bool:
        with self.lock:
            mine, self.claimed = not self.claimed, True
        return mine

    def run(self) -> None:
        try:
            self.ok, self.value = True, self.fn()
        except BaseException as exc:          # handed to the caller, raised there (after the first's, if any)
            self.ok, self.value = False, exc
        finally:
            self.done.set()


class _SideThread:
    """One daemon thread that runs the second halves handed to it, one at a time."""

    def __init__(self):
        self._work: queue.SimpleQueue = queue.SimpleQueue()
        self.lock = threading.Lock()          # one caller at a time owns the thread
        self._thread = threading.Thread(target=self._serve, name="prrr_side_thread", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            half = self._work.get()
            if half.claim():                  # else the caller ran it itself
                half.run()

    def both(self, first: Callable[[], object], second: Callable[[], object]) -> tuple[object, object]:
        half = _Half(second)
        self._work.put(half)
        try:
            a = first()
        finally:
            if half.claim():                  # not begun there: run it here rather than wait for the thread
                half.run()
            else:
                half.done.wait()
        if not half.ok:
            raise half.value
        return a, half.value


_side: _SideThread | None = None
_start = threading.Lock()


def _forget() -> None:
    """In a forked child the thread is gone: start another on first use."""
    global _side, _start
    _side, _start = None, threading.Lock()


os.register_at_fork(after_in_child=_forget)


def both(first: Callable[[], object], second: Callable[[], object]) -> tuple[object, object]:
    """``(first(), second())``, with ``second`` on the side thread while ``first`` runs here.

    Both should spend their time in ``nogil`` kernels; an exception of either is raised here (the
    first's before the second's), after both have finished.
    """
    global _side
    if not _ENABLED:
        return first(), second()
    if _side is None:
        with _start:
            if _side is None:
                _side = _SideThread()
    if not _side.lock.acquire(blocking=False):        # another caller's halves run there now
        return first(), second()
    try:
        return _side.both(first, second)
    finally:
        _side.lock.release()
