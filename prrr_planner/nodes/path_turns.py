"""Whose turn a path is: one path in hand at a time, on the thread that received it or on the worker.

A path that finds the planner idle is started at once on the thread that received it (the executor's:
it is awake; waking another thread costs 0.5-1 ms on a shared machine) up to its trajectory published,
and the worker thread then finishes it (waits for its confirmation and answers it). A path that comes
while another is in hand is queued; the worker takes the queue when the path in hand is finished,
answers all but the newest as superseded, and starts and finishes the newest itself. While no path
comes, the worker does the idle work (joint states taken ahead, the execution watched) every
``idle_period()`` seconds, never while a path is in hand. No ROS here: the node gives the steps.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class PathJob:
    """A received path: its sequence number, its CDR bytes, and when it arrived (perf_counter, s)."""

    seq: int
    data: bytes
    received: float


@dataclass(frozen=True)
class Steps:
    """What the node does with a path, in turns (``snapshot`` and ``idle_period`` under the lock, the rest not).

    Attributes
    ----------
    ready : () -> bool: whether a path can start at once, without waiting for anything (else the worker
        starts it: the receiving thread must not block).
    snapshot : () -> context: what a path is planned with (planner and settings), taken under the lock so
        that a change between paths never lands during one.
    start : (job, context) -> started (with its ``job``) or None: up to the trajectory published; None once
        answered (refused).
    finish : (started) -> None: confirmation and the one outcome.
    supersede : (older jobs, newest seq) -> None: their outcomes.
    idle : () -> None: the work while no path comes.
    failed : (job or None, exception) -> None: an unexpected error of a step (job None: of the idle work).
    idle_period : () -> s: how long the worker waits for a path before the idle work.
    """

    ready: Callable
    snapshot: Callable
    start: Callable
    finish: Callable
    supersede: Callable
    idle: Callable
    failed: Callable
    idle_period: Callable


class PathTurns:
    """The queue of received paths and the worker thread (see the module docstring)."""

    def __init__(self, steps: Steps, name: str = "prrr_planner_worker"):
        self.steps = steps
        self.lock = threading.Condition()        # also held by the node to swap its planner between paths
        self.received = 0                        # paths received
        self.answered = 0                        # paths answered (the node counts them in its steps)
        self._pending: list[PathJob] = []        # not yet started, oldest first
        self._busy = False                       # a path in hand (started, published or finishing)
        self._idle_work = False                  # the worker does the idle work
        self._started = None                     # started on the receiving thread, for the worker to finish
        self._in_hand: PathJob | None = None     # the path the worker has in hand (for stop)
        self._running = True
        self._worker = threading.Thread(target=self._work, name=name, daemon=True)
        self._worker.start()

    @property
    def planning(self) -> bool:
        """Whether a path is in hand or waits (call with :attr:`lock` held)."""
        return self._busy or bool(self._pending)

    def receive(self, data: bytes) -> None:
        """A path received: started here if nothing is in hand and it need not wait, else queued for the worker."""
        ready = self.steps.ready()
        with self.lock:
            self.received += 1
            job = PathJob(self.received, data, time.perf_counter())
            if self._busy or self._pending or self._idle_work or not (ready and self._running):
                self._pending.append(job)
                self.lock.notify()
                return
            self._busy = True
            context = self.steps.snapshot()
        started = None
        try:
            started = self.steps.start(job, context)
        except Exception as exc:                 # never let one path take the node down
            self._failed(job, exc)
        finally:                                 # whatever happened, the turn goes on (or ends) here
            with self.lock:
                self._busy = started is not None     # else answered already: the turn is over
                self._started = started
                self.lock.notify()

    def stop(self, timeout: float = 2.0) -> PathJob | None:
        """End the worker after what it has in hand (a started path is still finished).

        Returns the path the worker still has in hand after ``timeout`` s (it is a daemon: the process
        may end without it), else None.
        """
        with self.lock:
            self._running = False
            self.lock.notify()
        self._worker.join(timeout=timeout)
        return self._in_hand if self._worker.is_alive() else None

    def _next(self):
        """(started path to finish, jobs to start, context), or None to end; with the lock held."""
        while True:
            if self._started is not None:       # started on the receiving thread: finish it
                started, self._started = self._started, None
                return started, [], None
            if not self._running:
                if not self._busy:              # else a path being started: it comes here to be finished
                    return None
            elif self._pending and not self._busy:
                batch, self._pending, self._busy = self._pending, [], True
                return None, batch, self.steps.snapshot()
            if (not self.lock.wait(timeout=self.steps.idle_period()) and self._running
                    and not (self._busy or self._pending)):
                self._idle_work = True
                return None, [], None

    def _work(self) -> None:
        while True:
            with self.lock:
                turn = self._next()
            if turn is None:
                return
            started, batch, context = turn
            job = None
            try:
                if started is not None:
                    job = self._in_hand = started.job
                    self.steps.finish(started)
                elif batch:
                    job = self._in_hand = batch[-1]
                    if len(batch) > 1:
                        self.steps.supersede(batch[:-1], job.seq)
                    started = self.steps.start(job, context)
                    if started is not None:
                        self.steps.finish(started)
                else:
                    self.steps.idle()
            except Exception as exc:             # never let one path take the node down
                self._failed(job, exc)
            finally:
                with self.lock:
                    self._busy = self._idle_work = False
                    self._in_hand = None

    def _failed(self, job: PathJob | None, exc: Exception) -> None:
        try:
            self.steps.failed(job, exc)
        except Exception as inner:               # not even reported: one line where it can still go
            print(f"prrr_planner: path {getattr(job, 'seq', '-')}: {type(exc).__name__}: {exc}; reporting it failed: "
                  f"{type(inner).__name__}: {inner}", file=sys.stderr)
