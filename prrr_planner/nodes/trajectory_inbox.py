"""The controller node's trajectory inbox: JTC's topic callback, off the control cycle.

Jazzy's joint_trajectory_controller validates a message in its topic callback and hands it to the
realtime update through a buffer; the update only swaps it in. Here the executor thread queues the
CDR bytes, a decoder thread decodes, reorders (``JointTrajectoryController.prepare``) and validates each
message at its receipt time, and the tick thread takes the messages that are due under a lock. A
message the controller no longer runs (replaced, refused, ended by JTC's hold) is freed back on the
decoder thread, a slice of points at a time: a 25,000-point message freed at once holds the GIL for
~50 ms, and the joint states with it.
"""

from __future__ import annotations

import collections
import gc
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from rclpy.logging import LoggingSeverity

from prrr_planner.core.execution.jtc import JointTrajectoryController, validate
from prrr_planner.nodes.common import stamp_key_of
from prrr_planner.nodes.conversions import MessageError
from prrr_planner.nodes.jtc_messages import decode_jtc_message

LONG_MESSAGE = 1000     # points: a decoded message this long leaves the garbage collector's generations


def _points_of(*messages) -> list:
    """The points of the messages (None skipped) as one list: holding them lets the messages go cheaply."""
    return [p for m in messages if m is not None for p in m.points]


def _free_in_slices(points: list, size: int = 1000) -> None:
    """Drop ``points`` ``size`` at a time, letting other threads run in between.

    A 25,000-point message freed at once holds the GIL for ~50 ms (its ~100,000 arrays go in one call),
    and a control cycle waiting for the GIL with it; a slice of 1,000 takes ~1 ms.
    """
    while points:
        del points[-size:]
        time.sleep(0)                           # releases the GIL: a thread waiting for it runs now


@dataclass(frozen=True, eq=False)
class Received:
    """A decoded trajectory waiting for the controller.

    When it reaches it (controller clock, ns), its stamp key, its points in the controller's joint order
    (``JointTrajectoryController.prepare``, or None) and JTC's validation of it at ``receipt_ns``.
    """

    receipt_ns: int
    msg: object
    key: str
    prepared: object = None
    validation: object = None


class TrajectoryInbox:
    """Decode thread and hand-over of trajectories to the control cycle.

    Parameters
    ----------
    jtc : the controller the messages are prepared and validated for.
    max_waypoints, delay_ns : read per message (runtime parameters): the longest accepted message, and the
        receipt delay added to the arrival time (ns).
    refuse : called with (stamp key, reason) for a message that cannot be decoded (on the decoder thread).
    logger : the node's logger (each message at debug level).
    """

    def __init__(self, jtc: JointTrajectoryController, max_waypoints: Callable[[], int],
                 delay_ns: Callable[[], int], refuse: Callable[[str, str], None], logger):
        self._jtc, self._max_waypoints, self._delay_ns, self._refuse = jtc, max_waypoints, delay_ns, refuse
        self._logger = logger
        self._lock = threading.Lock()
        self._waiting: collections.deque[Received] = collections.deque()
        self._queue: queue.Queue = queue.Queue()
        self._retired: list[Received] = []
        self._thread = threading.Thread(target=self._loop, name="prrr_controller_decoder", daemon=True)
        self._thread.start()

    def put(self, arrival_ns: int, data: bytes) -> None:
        """The topic callback: the message's CDR bytes and its arrival time (controller clock, ns)."""
        self._queue.put((arrival_ns, data))

    def due(self, now_ns: int) -> list[Received]:
        """The messages that have reached the controller by ``now_ns``, in arrival order (tick thread).

        First hands the messages retired in the last tick to the decoder thread: that tick's locals are gone,
        so the decoder holds their last reference.
        """
        while self._retired:
            self._queue.put(self._retired.pop())
        if not self._waiting:                  # the usual tick: nothing handed over (a later one waits a tick)
            return []
        with self._lock:
            due = [r for r in self._waiting if r.receipt_ns <= now_ns]
            if due:
                self._waiting = collections.deque(r for r in self._waiting if r.receipt_ns > now_ns)
        return due

    def retire(self, received: Iterable[Received | None]) -> None:
        """Messages the controller no longer holds (tick thread); freed on the decoder thread after this tick."""
        self._retired += [r for r in received if r is not None]

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=2.0)

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if isinstance(item, Received):
                points = _points_of(item.msg, item.prepared[1] if item.prepared is not None else None)
                item = None                             # the messages go; their points are freed a slice at a time
                _free_in_slices(points)
                continue
            arrival_ns, data = item
            receipt_ns = arrival_ns + self._delay_ns()
            key = stamp_key_of(data)
            began = time.perf_counter()
            try:
                msg = decode_jtc_message(data, self._max_waypoints())
                prepared = self._jtc.prepare(msg)       # reordered and validated here, not in the control cycle
                validation = validate(msg, self._jtc.params, receipt_ns)
                if len(msg.points) >= LONG_MESSAGE:
                    gc.freeze()     # a full collection would walk its points (~30 ms for 25,000, holding the GIL)
            except MessageError as exc:
                self._refuse(key, str(exc))
                continue
            except Exception as exc:            # never let one message take the controller down
                self._refuse(key, f"internal error {type(exc).__name__}: {exc}")
                continue
            with self._lock:
                self._waiting.append(Received(receipt_ns, msg, key, prepared, validation))
            if self._logger.is_enabled_for(LoggingSeverity.DEBUG):
                self._logger.debug(f"trajectory {key}: {len(msg.points)} points decoded, reordered and validated in "
                                   f"{(time.perf_counter() - began) * 1e3:.2f} ms: "
                                   f"{'valid' if validation.ok else validation.reason}")
            msg = prepared = None                       # held by the tick thread now, and retired from there
