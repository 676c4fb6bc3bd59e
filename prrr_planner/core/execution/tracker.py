"""What a planner knows of the motion its robot executes: the trajectories it sent, checked against joint states.

A planner that sends a trajectory to a joint_trajectory_controller does not get the robot's future
state back; it keeps the :class:`~prrr_planner.core.execution.timeline.Timeline` of what it sent and
plans from it, and uses the controller's joint states as a plausibility check of it
(:mod:`~prrr_planner.core.execution.state_check`: within a tolerance, allowing for lag). The
:class:`Tracker` holds that timeline and answers

- :meth:`Tracker.follow`: which timeline the robot follows, given its recent joint states;
- :meth:`Tracker.state_at`: the robot's state on it at a take-over time (pose by forward kinematics);
- :meth:`Tracker.send`, then :meth:`Tracker.verdict` (from the joint states after the take-over),
  :meth:`Tracker.commit` or :meth:`Tracker.roll_back`: a trajectory sent, then seen executed, not
  executed, or never seen either way.

A robot that moves on a motion the tracker did not send is never guessed at: its state is unknown
until its positions come to rest. Times are integer nanoseconds (ROS time).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from ..jit import use_compiled
from ..kinematics.geometry import kernel_geometry
from ..kinematics.robot import Robot
from . import timeline_compiled
from .state import RobotState
from .state_check import JointReading, StateCheck, deviation, rest_evidence
from .timeline import Timeline
from .trajectory import JointTrajectory

PARTING_SAMPLES = 2000        # samples of parted_between over a long stall (every ms over a short one)

__all__ = ["JointReading", "RestNotYetKnown", "StateCheck", "StateUnknown", "Tracker", "Verdict"]


class StateUnknown(ValueError):  # noqa: N818 - reads as the condition it reports
    """The robot's state cannot be known from what the tracker holds; the text says why."""


class RestNotYetKnown(StateUnknown):  # noqa: N818 - reads as the condition it reports
    """Still joint states, but too few or over too short a time to tell rest: more of them may tell."""


class Verdict(Enum):
    """What the joint states after a take-over say of the trajectory sent."""

    TAKEN_OVER = "taken over"          # they follow the new motion (and not the one without it)
    NOT_EXECUTED = "not executed"      # they follow the motion without it
    DEVIATED = "deviated"              # they follow neither


@dataclass(frozen=True)
class _Sent:
    """A trajectory sent and not yet judged: the timeline before it, its stamp and take-over."""

    before: Timeline
    stamp_ns: int
    takeover_ns: int
    trajectory: JointTrajectory

    @property
    def end_ns(self) -> int:
        return self.stamp_ns + round(self.trajectory.duration * 1e9)


class Tracker:
    """The timeline of the trajectories a planner sent, checked against its robot's joint states.

    Parameters
    ----------
    robot : the robot model (forward kinematics of the states sampled).
    check : how far joint states may be from the commanded motion, and how rest is told.
    compiled : sample the timeline and assemble its states by the compiled kernels (None: when numba is
        available; False: the numpy reference, which they equal bit for bit).

    Notes
    -----
    Not thread-safe: one planning thread uses it.
    """

    def __init__(self, robot: Robot, check: StateCheck | None = None, compiled: bool | None = None):
        self.robot = robot
        self.check = StateCheck() if check is None else check
        self.compiled = use_compiled(compiled)
        self._geometry = kernel_geometry(robot) if self.compiled else None
        if self.compiled:
            timeline_compiled.warm_up()                # here, not at the first path
        self._timeline: Timeline | None = None        # what the robot follows, as far as the joint states tell
        self._unconfirmed: Timeline | None = None     # with a trajectory never seen executed or not
        self._unconfirmed_end_ns = 0
        self._hold_pose = robot.config.home_pose.copy()   # platform pose of the timeline's held state
        self._sent: _Sent | None = None

    @property
    def timeline(self) -> Timeline | None:
        """The timeline the robot follows since the last :meth:`follow` (None before the first)."""
        return self._timeline

    def agrees(self, timeline: Timeline | None, reading: JointReading, check: StateCheck | None = None) -> bool:
        """Whether ``reading`` lies on ``timeline`` within the check's tolerance (allowing for lag).

        ``check``: the one a caller read once for a whole decision (a node may swap ``self.check`` meanwhile).
        """
        check = self.check if check is None else check
        return timeline is not None and deviation(timeline, reading, check.lag_ns) <= check.tolerance

    def follow(self, readings) -> Timeline:
        """The timeline the robot follows, checked against its recent joint states ``readings`` (oldest first).

        The timeline of the trajectories sent, if the newest reading agrees with it (for a trajectory
        never seen executed or not: whichever of the two timelines, without it or with it, it follows);
        else the newest positions held, if the readings show the robot at rest there.

        Raises
        ------
        StateUnknown
            The robot moves on a motion this tracker did not send, or its joint state does not assemble.
        """
        reading, check = readings[-1], self.check
        for candidate in (self._timeline, self._unconfirmed):
            if self.agrees(candidate, reading, check):
                self._timeline, self._unconfirmed = candidate, None
                return candidate
        evidence = rest_evidence(readings, check)
        if evidence == "moving":
            raise StateUnknown("the robot is moving on a motion this planner did not send (its joint states differ "
                               "from the trajectories sent beyond state_tolerance); send the path again once it is "
                               "at rest")
        if evidence:
            recent = [r for r in readings if reading.stamp_ns - r.stamp_ns <= check.rest_window_ns]
            span_ms = (reading.stamp_ns - recent[0].stamp_ns) / 1e6
            raise RestNotYetKnown(f"not enough joint states yet to tell that the robot is at rest (it takes "
                                  f"{check.rest_window_ns / 1e9:g} s of them; {len(recent)} over "
                                  f"{span_ms:.0f} ms)")
        pos = reading.positions
        pose = self._assemble(pos, self._hold_pose if reading.pose is None else reading.pose)
        self._timeline, self._unconfirmed = Timeline(pos, self.compiled), None   # at rest: held until commanded
        self._hold_pose = pose
        return self._timeline

    def unconfirmed_runs(self, reading: JointReading) -> bool:
        """Whether ``reading`` shows the robot executing a trajectory never seen executed (and not the other)."""
        return (self._unconfirmed is not None and reading.stamp_ns <= self._unconfirmed_end_ns
                and self.agrees(self._unconfirmed, reading) and not self.agrees(self._timeline, reading))

    def state_at(self, at_ns: int) -> RobotState:
        """The robot's state at ``at_ns`` on the timeline it follows (pose by FK near its waypoint poses).

        Raises
        ------
        StateUnknown
            Before the first :meth:`follow`, or if the state does not assemble.
        """
        if self._timeline is None:
            raise StateUnknown("the robot's state is not known yet (no joint state matched)")
        sample = self._timeline.sample(at_ns)
        near = sample.between_waypoints(self.robot.config.characteristic_length)
        pose = self._assemble(sample.positions, self._hold_pose if near is None else near[0])
        running = None if sample.segment is None or sample.finished else sample.segment.trajectory
        return RobotState(pose, sample.positions, sample.velocities, sample.accelerations, running, sample.t)

    def _assemble(self, joints: np.ndarray, guess) -> np.ndarray:
        """(3,) platform pose of ``joints`` (6,) by forward kinematics from ``guess`` (3,); StateUnknown if it fails."""
        if self.compiled:
            converged, x, y, phi = timeline_compiled.assemble(np.ascontiguousarray(joints, dtype=np.float64),
                                                              float(guess[0]), float(guess[1]), float(guess[2]),
                                                              self._geometry)
            pose = np.array([x, y, phi])
        else:
            fk = self.robot.forward_kinematics(joints[3:], joints[:3], guess)
            converged, pose = fk.converged, fk.pose
        if not converged:
            raise StateUnknown("the robot's joint state cannot be assembled by forward kinematics")
        return pose

    def send(self, stamp_ns: int, takeover_ns: int, trajectory: JointTrajectory, forget_before_ns: int) -> None:
        """Record ``trajectory`` (time 0 at ``stamp_ns``; new from ``takeover_ns``) until it is judged.

        Segments that stopped running before ``forget_before_ns`` are dropped first (no joint state
        that old is ever matched).
        """
        if self._timeline is None:
            raise StateUnknown("the robot's state is not known yet (no joint state matched)")
        self._timeline.prune(forget_before_ns)
        self._sent = _Sent(self._timeline.copy(), int(stamp_ns), int(takeover_ns), trajectory)
        self._timeline.switch(stamp_ns, trajectory)

    def verdict(self, reading: JointReading, settle_ns: int | None = None, refused: bool = False) -> Verdict | None:
        """What ``reading`` says of the trajectory sent, or None while it cannot tell yet.

        Only a reading at least the lag after the take-over counts. One that agrees with both motions
        (they have not parted yet) tells nothing, unless it is stamped at or after ``settle_ns`` (or the
        lag after the new motion's end): then the robot has done what it was sent, within the
        tolerance, so far. One on the motion without it proves it not executed only if the controller
        ``refused`` it or its end has passed: until then it may still arrive late and run (a controller
        enters a late trajectory mid-way).
        """
        sent, check = self._pending(), self.check
        if reading.stamp_ns < sent.takeover_ns + check.lag_ns:
            return None
        new, old = self.agrees(self._timeline, reading, check), self.agrees(sent.before, reading, check)
        if new and not old:
            return Verdict.TAKEN_OVER
        end = sent.end_ns + check.lag_ns
        if old and not new:
            return Verdict.NOT_EXECUTED if refused or reading.stamp_ns >= end else None
        if not new:
            return Verdict.DEVIATED
        settle = end if settle_ns is None else min(settle_ns, end)
        return Verdict.TAKEN_OVER if reading.stamp_ns >= settle else None

    def parted_between(self, from_ns: int, to_ns: int) -> bool:
        """Whether the trajectory sent and the motion before it differ beyond the tolerance in [from_ns, to_ns].

        Sampled every millisecond (at most ``PARTING_SAMPLES`` samples, both ends included). A controller that
        stalled across the take-over enters the trajectory mid-way: a jump only if the two parted meanwhile.
        """
        sent = self._pending()
        step = max(1_000_000, (int(to_ns) - int(from_ns)) // PARTING_SAMPLES)
        at = np.unique(np.r_[np.arange(int(from_ns), int(to_ns), step, dtype=np.int64), np.int64(to_ns)])
        gap = np.abs(self._timeline.positions_many(at) - sent.before.positions_many(at)).max()
        return not gap <= self.check.tolerance             # NaN: parted

    def commit(self) -> None:
        """The joint states show the sent trajectory executed: the timeline keeps it."""
        self._pending()
        self._sent = None

    def roll_back(self, unanswered: bool = False) -> None:
        """The joint states show the sent trajectory not executed, or (``unanswered``) never told either way.

        Unanswered, it may still run: the next :meth:`follow` picks whichever timeline, with it or
        without it, the joint states follow (and :meth:`unconfirmed_runs` tells when it runs).
        """
        sent, self._sent = self._pending(), None
        self._timeline, self._unconfirmed = sent.before, (self._timeline if unanswered else None)
        self._unconfirmed_end_ns = sent.end_ns if unanswered else 0

    @property
    def hold_pose(self) -> np.ndarray:
        """(3,) platform pose of the timeline's initial (held) state."""
        return self._hold_pose.copy()

    @property
    def sent(self) -> _Sent | None:
        """The trajectory sent and not yet judged (None if none)."""
        return self._sent

    def _pending(self) -> _Sent:
        if self._sent is None:
            raise RuntimeError("no trajectory was sent since the last commit or roll back")
        return self._sent
