"""What the robot did with the trajectories the planner sent, read from its joint states (no ROS here).

"ok" means executed: after publishing a path's trajectory the planner waits for joint states stamped
after its take-over and asks the :class:`~prrr_planner.core.execution.tracker.Tracker` what they show
(:meth:`ExecutionWatch.confirm`). The controller's own answer, if it gives one, is evidence only: a
status on /diagnostics that claims to be the controller's never makes a path ok unless the joint
states agree. Afterwards :meth:`ExecutionWatch.look` follows the path taken over until it is done or
deviates, and a path given up on (no joint states) until they show whether it runs after all. Every
finding is reported once, through the ``report`` callback, as a :class:`~prrr_planner.nodes.protocol.Execution`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from prrr_planner.core.execution.handover import HandOver
from prrr_planner.core.execution.tracker import JointReading, Tracker, Verdict
from prrr_planner.nodes.protocol import Execution

SETTLE_NS = 250_000_000       # joint states that agree with both motions this long after the take-over settle it
GAP_NS = 30_000_000           # a joint state this long after the one before follows a stalled controller cycle
LATE = "late"                 # confirm(): taken over, but only after the controller stalled across the take-over


@dataclass(frozen=True)
class Watched:
    """A path whose trajectory was sent: its sequence number, its trajectory's stamp key and end (ns)."""

    seq: int
    stamp_key: str
    end_ns: int


class ExecutionWatch:
    """Confirms take-overs from joint states and follows the executions; one planning thread uses it.

    Parameters
    ----------
    tracker : the planner's tracker (what it sent).
    inbox : the joint states (``reading_at_or_after(stamp_ns, timeout_s)``, ``newest()``).
    report : ``report(seq, execution, message, stamp_key)``, called once per finding.
    """

    def __init__(self, tracker: Tracker, inbox, report: Callable[[int, Execution, str, str], None]):
        self.tracker, self.inbox, self.report = tracker, inbox, report
        self.running: Watched | None = None       # taken over, until done or deviated
        self.unconfirmed: Watched | None = None   # given up on, until the joint states show it run or not

    @property
    def active(self) -> bool:
        return self.running is not None or self.unconfirmed is not None

    def confirm(self, sent: Watched, handover: HandOver, wait_s: float,
                heard_refusal: Callable[[], bool], after_stall_s: float = 0.0) -> Verdict | None:
        """Wait (up to ``wait_s``) for joint states that tell what became of ``handover``; judge the tracker's sent one.

        Returns the verdict (None: no joint states told within the wait), or :data:`LATE`: taken over
        after the controller stalled across the take-over (it entered the trajectory mid-way).
        ``heard_refusal()`` says whether the controller said it refused the trajectory: then joint states
        that agree with both motions settle nothing before the new motion's end. After a stall across the
        take-over the wait lasts at least ``after_stall_s`` from the first joint state after it: a trajectory
        sent while the controller stood still reaches it only when DDS repairs the missed sample (at the
        writer's next heartbeat, up to seconds after the resume), and until then the robot stays on the old
        motion.
        """
        self.running = None
        lag = self.tracker.check.lag_ns
        judged_from = handover.takeover_ns + lag
        deadline = time.monotonic() + wait_s
        before = self.inbox.newest(before_ns=judged_from)
        previous = None if before is None else before.stamp_ns
        stamp = judged_from if previous is None else previous + 1      # every joint state from there, in order
        trusted_from, spanned = 0, None
        while True:
            reading = self.inbox.reading_at_or_after(stamp, max(deadline - time.monotonic(), 0.0))
            if reading is None:
                verdict = None
                break
            # After a stalled cycle the hardware still holds the old command and the trajectory may not have
            # reached the controller yet: such joint states (and those within the lag after) tell nothing.
            if previous is not None and reading.stamp_ns - previous > GAP_NS:
                trusted_from = reading.stamp_ns + lag
                if spanned is None and previous < handover.takeover_ns <= reading.stamp_ns:
                    spanned = (previous, reading.stamp_ns)
                    deadline = max(deadline, time.monotonic() + after_stall_s)
            previous = reading.stamp_ns
            stamp = reading.stamp_ns + 1
            if reading.stamp_ns < max(trusted_from, judged_from):
                continue
            refused = heard_refusal()
            settle = None if refused else handover.takeover_ns + SETTLE_NS + lag
            verdict = self.tracker.verdict(reading, settle, refused)
            if verdict is not None:
                break
        if verdict is Verdict.TAKEN_OVER and spanned is not None and self.tracker.parted_between(*spanned):
            # The controller stood still across the take-over, so it entered the trajectory mid-way at its
            # own clock, after the new motion had parted from the old: it runs, but not as checked from its
            # start. An error, reported as executing. (A late cycle before they part is no jump: ok.)
            self.tracker.commit()
            self.running, self.unconfirmed = sent, None
            self.report(sent.seq, Execution.TAKEN_OVER_LATE, "the controller stalled across its take-over and "
                        "entered it mid-way; it runs", sent.stamp_key)
            return LATE
        self._conclude(sent, verdict)
        return verdict

    def _conclude(self, sent: Watched, verdict: Verdict | None) -> None:
        if verdict is Verdict.TAKEN_OVER:
            self.tracker.commit()
            self.running, self.unconfirmed = sent, None
            self.report(sent.seq, Execution.TAKEN_OVER, "the joint states follow its motion after the take-over",
                        sent.stamp_key)
        elif verdict is Verdict.NOT_EXECUTED:
            self.tracker.roll_back()
            self.report(sent.seq, Execution.NOT_EXECUTED, "the joint states follow the motion before it",
                        sent.stamp_key)
        else:                                 # deviated, or not seen: whichever timeline they follow next
            self.tracker.roll_back(unanswered=True)
            self.unconfirmed = sent
            if verdict is Verdict.DEVIATED:
                self.report(sent.seq, Execution.DEVIATED, "after the take-over the joint states follow neither its "
                            "motion nor the one before it (beyond state_tolerance)", sent.stamp_key)
            else:
                self.report(sent.seq, Execution.UNCONFIRMED, "no joint states after its take-over", sent.stamp_key)

    def look(self, reading: JointReading | None = None) -> None:
        """Check the newest joint state (or ``reading``) against the path running and the one given up on."""
        reading = self.inbox.newest() if reading is None else reading
        if reading is None:
            return
        tracker = self.tracker
        if self.unconfirmed is not None:
            if tracker.unconfirmed_runs(reading):
                w, self.unconfirmed = self.unconfirmed, None
                self.report(w.seq, Execution.RUNS_AFTER_ALL, "reported as an error, its trajectory runs after all "
                            "(the joint states follow it)", w.stamp_key)
            elif reading.stamp_ns > self.unconfirmed.end_ns + tracker.check.lag_ns:
                self.unconfirmed = None       # it would have ended: the joint states never followed it
        w = self.running
        if w is None:
            return
        if not tracker.agrees(tracker.timeline, reading):
            self.running = None
            self.report(w.seq, Execution.DEVIATED, "the joint states left its motion beyond state_tolerance",
                        w.stamp_key)
        elif reading.stamp_ns >= w.end_ns + tracker.check.lag_ns:
            self.running = None
            self.report(w.seq, Execution.DONE, "the joint states reached its end", w.stamp_key)

    def replaced(self) -> None:
        """A new trajectory is being sent: the one running is no longer watched (it ends where the new one starts)."""
        self.running = None



def refusal_reason(verdict, controller_refusal: str | None, confirm_timeout_s: float) -> str:
    """The error text of a path whose trajectory was not seen taken over as sent (``verdict`` from :meth:`confirm`)."""
    if verdict == LATE:
        return ("the controller stalled across the trajectory's take-over (no joint states) and entered it mid-way: "
                "it runs, but not as checked from its start (reported as taken_over_late)")
    said = f"; the controller said it refused it: {controller_refusal}" if controller_refusal else ""
    if verdict is Verdict.NOT_EXECUTED:
        return f"the robot did not take the trajectory over (its joint states follow the motion before it){said}"
    if verdict is Verdict.DEVIATED:
        return ("after the take-over the joint states follow neither the new motion nor the one before it "
                f"(beyond state_tolerance){said}")
    return (f"no joint states told within confirm_timeout_s ({confirm_timeout_s:g} s) whether the trajectory was "
            f"taken over (is the controller running?); withdrawn: the motion before it was sent again{said}")
