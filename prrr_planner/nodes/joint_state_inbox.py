"""The robot's joint states as the planner reads them: taken and decoded only when it plans or confirms.

A controller publishes joint states at 100 Hz or more; the planner needs them only when a path comes
(where is the robot, is it at rest) and while it confirms a take-over. So no callback runs for them:
the messages wait in the subscription's history (KEEP_LAST, deep enough for the rest window) and
:class:`JointStateInbox` takes them, as CDR bytes with their arrival time, when it is asked (and, a
few at a time, every ``IDLE_REFRESH_S`` while the planner waits for a path); it decodes
only the ones it needs, each once, at the offsets of the robot's earlier ones
(:class:`~prrr_planner.nodes.cdr.joint_state.JointStateDecoder`). It also estimates the clock offset:
the smallest gap between a joint state's stamp (the controller's clock) and its arrival (the planner's
clock) over the recent ones is the offset plus the shortest delivery time.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from prrr_planner.core.execution.tracker import JointReading
from prrr_planner.nodes.cdr.joint_state import JointStateDecoder
from prrr_planner.nodes.conversions import MessageError
from prrr_planner.nodes.protocol import ShutDown

KEPT = 128                    # joint states kept (1.28 s at 100 Hz; the subscription's depth too)
OFFSET_SAMPLES = 32           # the clock offset is estimated over this many of the newest
POLL_S = 0.002                # while waiting for a joint state, look this often
KNOWN_NAMES = 16              # joint name lists whose order is remembered
IDLE_REFRESH_S = 0.1          # how often a waiting planner takes and decodes the joint states ahead (refresh)


@dataclass
class _Entry:
    data: bytes
    received_ns: int           # arrival, on the planner's clock (ns)
    reading: JointReading | None = None
    decoded: bool = False


class JointStateInbox:
    """The newest joint states of one robot (bytes), decoded on demand into :class:`JointReading`.

    Parameters
    ----------
    joint_names : the robot's six joint names, in the order readings are given.
    clock : the planner's ROS time, ns.
    take : returns the next message waiting in the subscription as (CDR bytes, arrival ns on the planner's
        clock), or None when none waits; None: messages come only through :meth:`put`.
    running : whether the node still runs; a wait for joint states ends with :class:`~.protocol.ShutDown`
        once it does not (none come after a shutdown). None: always.
    """

    def __init__(self, joint_names, clock, take: Callable[[], tuple[bytes, int] | None] | None = None,
                 running: Callable[[], bool] | None = None):
        self.joint_names = tuple(joint_names)
        self._clock = clock
        self._take = take
        self._running = running
        self._entries: deque[_Entry] = deque(maxlen=KEPT)
        self.cond = threading.Condition()
        self.foreign = 0              # joint states decoded that were not this robot's or unreadable
        self._decode_bytes = JointStateDecoder()
        self._orders: dict[tuple[str, ...], list[int] | None] = {}   # by a message's names: this robot's joints
        # Appends until no entry arrived before the one kept ahead of it (0: the arrival times increase).
        self._unsorted = 0

    def put(self, data: bytes, received_ns: int | None = None) -> None:
        """Keep a joint state's bytes and its arrival time (now if not given); nothing else."""
        entry = _Entry(data, self._clock() if received_ns is None else int(received_ns))
        with self.cond:
            if self._entries and entry.received_ns < self._entries[-1].received_ns:
                self._unsorted = KEPT             # until this one leaves the deque
            elif self._unsorted:
                self._unsorted -= 1
            self._entries.append(entry)
            self.cond.notify_all()

    def _pull(self) -> None:
        """Take every message waiting in the subscription (oldest first; any thread)."""
        if self._take is None:
            return
        with self.cond:                           # reentrant: put() takes it again
            while (taken := self._take()) is not None:
                self.put(*taken)

    def refresh(self, newest: int = OFFSET_SAMPLES) -> None:
        """Take what waits in the subscription and decode the ``newest`` entries (each once).

        The work a plan would otherwise begin with, done ahead while the planner waits (it calls this every
        ``IDLE_REFRESH_S``): a path then finds a few messages waiting, not a history's depth of them.
        """
        self._newest(newest)

    def _newest(self, n: int) -> list[tuple[_Entry, JointReading | None]]:
        """The ``n`` newest entries, newest first, each with its reading (decoded once), after taking what waits."""
        self._pull()
        with self.cond:
            entries = list(itertools.islice(reversed(self._entries), n))
        return [(e, self._decode(e)) for e in entries]

    def _wait(self, predicate, timeout: float) -> None:
        """Until ``predicate()`` (after taking what waits) or ``timeout`` s: poll the subscription, or wait on put."""
        deadline = time.monotonic() + timeout
        while True:
            if self._running is not None and not self._running():
                raise ShutDown(ShutDown.GENERIC)
            self._pull()
            with self.cond:
                if predicate():
                    return
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return
                self.cond.wait(min(left, POLL_S) if self._take is not None else left)

    def _decode(self, entry: _Entry) -> JointReading | None:
        if not entry.decoded:
            # The 1 Hz status decodes on the executor's thread, the worker on its own: both may decode an
            # entry (the same reading), but only the first to finish sets it and counts a foreign one.
            reading = self._reading(entry.data)
            with self.cond:
                if not entry.decoded:
                    entry.reading = reading
                    entry.decoded = True
                    if reading is None:
                        self.foreign += 1
        return entry.reading

    def _reading(self, data: bytes) -> JointReading | None:
        """This robot's joints of a joint state (non-finite velocities count as absent); None if not its own."""
        try:
            msg = self._decode_bytes.numbers(data)   # at the offsets of the last one: the names are not parsed again
        except MessageError:
            return None
        names = msg.names
        order = self._order(names)
        if order is None or len(msg.position) != len(names):
            return None                          # someone else's joints
        # Six floats each: picked and checked in Python, one array made (numpy's per-call cost is the most here).
        position = msg.position
        pos = [position[i] for i in order]
        if not all(map(math.isfinite, pos)):
            return None
        vel = None
        if len(msg.velocity) == len(names):
            velocity = msg.velocity
            vel = [velocity[i] for i in order]
            # no velocity state interface: NaN, as joint_state_broadcaster (counts as absent)
            vel = np.array(vel, dtype=np.float64) if all(map(math.isfinite, vel)) else None
        return JointReading(msg.stamp_ns, np.array(pos, dtype=np.float64), vel)

    def _order(self, names: tuple[str, ...]) -> list[int] | None:
        """Where this robot's joints are among a message's ``names`` (None if some are not), remembered."""
        order = self._orders.get(names, False)
        if order is False:
            if len(self._orders) >= KNOWN_NAMES:   # a stream of ever new names: forget, stay bounded
                self._orders.clear()
            order = [names.index(n) for n in self.joint_names] if set(self.joint_names) <= set(names) else None
            self._orders[names] = order
        return order

    def readings(self, max_age: float, window: float | None = None) -> list[JointReading]:
        """This robot's joint states received in the last ``max_age`` s, oldest first (empty if none).

        Waits up to ``max_age`` s for a fresh one. ``window``: only those received within this many s
        before the newest (only they are decoded).
        """
        self._wait(lambda: self._fresh(max_age), max_age)
        with self.cond:
            now = self._clock()
            newest = self._entries[-1].received_ns if self._entries else now
            span = max_age if window is None else min(max_age, window)
            # now - received <= max_age and newest - received <= span, in integer ns (the differences are ints).
            oldest = max(now - math.floor(max_age * 1e9), newest - math.floor(span * 1e9))
            if self._unsorted:
                entries = [e for e in self._entries if e.received_ns >= oldest]
            else:                                 # in arrival order: from the newest back to the first too old
                entries = list(itertools.takewhile(lambda e: e.received_ns >= oldest, reversed(self._entries)))
                entries.reverse()
        return [r for r in map(self._decode, entries) if r is not None]

    def fresh(self, max_age: float) -> bool:
        """Whether a joint state received in the last ``max_age`` s is at hand already (taken: no wait)."""
        with self.cond:
            return self._fresh(max_age)

    def _fresh(self, max_age: float) -> bool:
        return bool(self._entries) and self._clock() - self._entries[-1].received_ns <= max_age * 1e9

    def reading_at_or_after(self, stamp_ns: int, timeout: float) -> JointReading | None:
        """The first of this robot's joint states stamped at or after ``stamp_ns`` (waits up to ``timeout`` s)."""
        found: list[JointReading] = []

        def arrived() -> bool:
            for entry in self._entries:          # decoded once each (cached), so a rescan is cheap
                reading = self._decode(entry)
                if reading is not None and reading.stamp_ns >= stamp_ns:
                    found.append(reading)
                    return True
            return False

        self._wait(arrived, timeout)
        return found[0] if found else None

    def newest(self, before_ns: int | None = None) -> JointReading | None:
        """The newest of this robot's joint states (stamped before ``before_ns`` if given; None if none)."""
        self._pull()
        with self.cond:
            entries = list(self._entries)
        for entry in reversed(entries):
            reading = self._decode(entry)
            if reading is not None and (before_ns is None or reading.stamp_ns < before_ns):
                return reading
        return None

    def clock_offset_ns(self) -> int | None:
        """Smallest (arrival on the planner's clock - stamp) over the newest joint states, ns; None if none.

        Positive: the stamps are behind the planner's clock (offset plus the shortest delivery time);
        negative: the controller's clock is ahead by at least that much.
        """
        gaps = [e.received_ns - r.stamp_ns for e, r in self._newest(OFFSET_SAMPLES) if r is not None]
        return min(gaps) if gaps else None


def clock_problem(offset_ns: int | None, max_offset_ns: int) -> str:
    """'' if the clock offset (:meth:`JointStateInbox.clock_offset_ns`) is within ``max_offset_ns``, else what it is."""
    if offset_ns is None or abs(offset_ns) <= max_offset_ns:
        return ""
    side = "behind" if offset_ns > 0 else "ahead of"
    return f"the joint_states stamps are {abs(offset_ns) / 1e6:.1f} ms {side} the planner's clock"
