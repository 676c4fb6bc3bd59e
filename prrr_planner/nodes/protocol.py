"""The nodes' protocol on /diagnostics: status names, value keys, stamp keys and outcomes, written once.

The planner reports one status ``<planner>: path`` per path it received (its outcome) and a 1 Hz
``<planner>: node``, and ``<planner>: execution`` with what the joint states show the robot did with each
trajectory it sent (:class:`Execution`); the controller reports ``<controller>: execution``, among them its
answer to each trajectory (accepted, with the time it takes over, or refused). Stamps travel as ``sec.nanosec`` text
(nanoseconds zero-padded to 9 digits), so a value compares equal exactly when the stamps do.

/diagnostics is shared by every node of a system, so what this module reads may come from anyone:
:func:`parse_answer` never raises; a status it cannot read is returned as :class:`Unreadable` (the
reader ignores it with a rate-limited warning). Pure Python: no ROS import, so it is tested without ROS.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from enum import Enum

NS_PER_S = 1_000_000_000

# Status names (each is prefixed by the node's fully qualified name: ``<node>: <what>``).
PATH_STATUS = "path"
NODE_STATUS = "node"
EXECUTION_STATUS = "execution"

# Keys of the planner's outcome of a path.
PATH_SEQ, PATH_STAMP, OUTCOME, REASON = "path_seq", "path_stamp", "status", "reason"
# Keys of the planner's report of what the robot did with a path's trajectory (``<planner>: execution``).
EXECUTION = "execution"

# Keys of the controller's answer to a trajectory.
ACCEPTED, REFUSED, TRAJECTORY_STAMP, TAKES_OVER_AT, STARTS_IN = (
    "accepted", "refused", "trajectory_stamp", "takes_over_at", "starts_in_s")
TRUE = "true"


class Outcome(Enum):
    """The planner's outcome of one path (the value of ``status`` in ``<planner>: path``)."""

    OK = "ok"
    ERROR = "error"
    SUPERSEDED = "superseded"
    REFUSED = "refused"           # a parameter change refused (reported on the path status)

    @property
    def level(self) -> str:
        """The diagnostic level the outcome is reported with."""
        return {"ok": "ok", "error": "error"}.get(self.value, "warn")


class Execution(Enum):
    """What the robot did with a path's trajectory, as the planner reads it from the joint states."""

    TAKEN_OVER = "taken_over"            # they follow its motion after the take-over (the path is ok)
    DONE = "done"                        # they reached its end
    DEVIATED = "deviated"                # they left it beyond state_tolerance
    NOT_EXECUTED = "not_executed"        # they follow the motion before it
    UNCONFIRMED = "unconfirmed"          # no joint states after its take-over within confirm_timeout_s
    RUNS_AFTER_ALL = "runs_after_all"    # one reported as an error that the joint states now show running
    TAKEN_OVER_LATE = "taken_over_late"  # the controller stalled across its take-over and entered it mid-way

    @property
    def level(self) -> str:
        return {"taken_over": "ok", "done": "ok", "runs_after_all": "warn",
                "taken_over_late": "warn"}.get(self.value, "error")


def status_name(node: str, what: str) -> str:
    """The name of a status: ``<fully qualified node name>: <what>``."""
    return f"{node}: {what}"


def stamp_key(sec: int, nanosec: int) -> str:
    """A stamp as its protocol text ``sec.nanosec``."""
    return f"{int(sec)}.{int(nanosec):09d}"


def ns_key(ns: int) -> str:
    """An absolute time in ns as its protocol text ``sec.nanosec``."""
    return stamp_key(ns // NS_PER_S, ns % NS_PER_S)


def parse_stamp_key(text) -> int | None:
    """The time in ns of a ``sec.nanosec`` text, or None if it is not one (never raises)."""
    if not isinstance(text, str):
        return None
    sec, dot, nanosec = text.partition(".")
    if not (dot and sec.isdigit() and nanosec.isdigit() and sec.isascii() and nanosec.isascii()
            and len(nanosec) == 9):
        return None
    return int(sec) * NS_PER_S + int(nanosec)


def values_of(status) -> dict[str, str]:
    """The key/value pairs of a diagnostic_msgs/DiagnosticStatus as a dict (the last of a repeated key)."""
    return {kv.key: kv.value for kv in status.values}


def outcome_values(seq: int, path_stamp: str, outcome: Outcome, reason: str) -> dict:
    """The values that name a path's outcome (the planner adds its figures)."""
    return {PATH_SEQ: seq, PATH_STAMP: path_stamp, OUTCOME: outcome.value, REASON: reason}


def accepted_values(trajectory_stamp: str, takes_over_ns: int, now_ns: int) -> dict:
    """The values of the controller's answer that it accepted a trajectory, read by :func:`parse_answer`."""
    return {ACCEPTED: TRUE, TRAJECTORY_STAMP: trajectory_stamp, TAKES_OVER_AT: ns_key(takes_over_ns),
            STARTS_IN: f"{(takes_over_ns - now_ns) * 1e-9:.4f}"}


def refused_values(trajectory_stamp: str) -> dict:
    """The values of the controller's answer that it refused a trajectory, read by :func:`parse_answer`."""
    return {REFUSED: TRUE, TRAJECTORY_STAMP: trajectory_stamp}


@dataclass(frozen=True)
class Answer:
    """The controller's answer to the trajectory stamped ``trajectory_stamp`` (a ``sec.nanosec`` key).

    ``takes_over_ns`` is when it takes over (None if refused); ``message`` the status message.
    """

    trajectory_stamp: str
    accepted: bool
    takes_over_ns: int | None
    message: str


class Answers:
    """The controller's latest answers by trajectory stamp key, at most ``keep`` (thread-safe)."""

    def __init__(self, keep: int = 256):
        self._keep, self._lock, self._by_key = keep, threading.Lock(), {}

    def put(self, answer: Answer) -> None:
        with self._lock:
            self._by_key[answer.trajectory_stamp] = answer
            while len(self._by_key) > self._keep:
                self._by_key.pop(next(iter(self._by_key)))

    def refusal(self, key: str) -> str | None:
        """The controller's refusal of the trajectory stamped ``key``, if it said one (evidence only)."""
        with self._lock:
            answer = self._by_key.get(key)
        return None if answer is None or answer.accepted else answer.message


@dataclass(frozen=True)
class Unreadable:
    """A status named like an answer that cannot be one; ``why`` for the warning."""

    why: str


def parse_answer(values: dict, message: str) -> Answer | Unreadable | None:
    """Read an execution status's values as the controller's answer to a trajectory.

    Returns
    -------
    Answer, or None for a status that answers no trajectory (the 1 Hz status, "trajectory done"), or
    :class:`Unreadable` for one that claims to answer and is malformed. Never raises.
    """
    try:
        accepted, refused = values.get(ACCEPTED) == TRUE, values.get(REFUSED) == TRUE
        key = values.get(TRAJECTORY_STAMP)
        if not (accepted or refused):
            return None
        if accepted and refused:
            return Unreadable("it says both accepted and refused")
        if not isinstance(key, str) or (key and parse_stamp_key(key) is None):
            return Unreadable(f"{TRAJECTORY_STAMP} {key!r} is not a sec.nanosec stamp")
        if not key:
            return None                       # answers a trajectory with a garbled header: not ours
        if refused:
            return Answer(key, False, None, str(message))
        takes_over = parse_stamp_key(values.get(TAKES_OVER_AT))
        if takes_over is None:
            return Unreadable(f"{TAKES_OVER_AT} {values.get(TAKES_OVER_AT)!r} is not a sec.nanosec stamp")
        return Answer(key, True, takes_over, str(message))
    except Exception as exc:                  # values of any type from any node: never let one through
        return Unreadable(f"{type(exc).__name__}: {exc}")


class ShutDown(Exception):  # noqa: N818 - reads as the condition it reports
    """The node's context is shut down (SIGINT, SIGTERM): nothing more goes out, not even to /rosout.

    Its text, if not :attr:`GENERIC`, says what became of the path in hand (what was not published).
    """

    GENERIC = "the node is shutting down"
