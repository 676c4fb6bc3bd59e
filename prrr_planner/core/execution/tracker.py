"""What a planner knows of the motion its robot executes: the trajectories it sent, checked against joint states.

A planner that sends a trajectory to a joint_trajectory_controller does not get the robot's future
state back; it keeps the :class:`~prrr_planner.core.execution.timeline.Timeline` of what it sent (the
controller executes the same timeline, sampled by the same code) and trusts it only while the
controller's joint states agree with it. The :class:`Tracker` holds that timeline and answers

- :meth:`Tracker.follow`: which timeline the robot follows, given its latest joint state;
- :meth:`Tracker.state_at`: the robot's state on it at a take-over time (pose by forward kinematics);
- :meth:`Tracker.send`, :meth:`Tracker.commit`, :meth:`Tracker.roll_back`: a trajectory sent, then
  accepted (at the controller's take-over time), refused, or never answered.

A robot that moves on a motion the tracker did not send is never guessed at: its state is unknown
until it comes to rest. Times are integer nanoseconds (ROS time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.robot import Robot
from .state import RobotState
from .timeline import Timeline
from .trajectory import JointTrajectory

MATCH_TOLERANCE = 1e-6       # m / rad: joint states against the timeline of the trajectories sent
REST_SPEED = 1e-9            # m/s / rad/s: a robot slower than this is at rest


class StateUnknown(ValueError):  # noqa: N818 - reads as the condition it reports
    """The robot's state cannot be known from what the tracker holds; the text says why."""


@dataclass(frozen=True)
class JointReading:
    """A joint state the controller reported.

    Attributes
    ----------
    stamp_ns : the time it holds at, ns (ROS time).
    positions, velocities : (6,) in ``RobotConfig.joint_names`` order (m, rad; m/s, rad/s).
    pose : (3,) the last platform pose the controller reported, or None if it reports none.
    """

    stamp_ns: int
    positions: np.ndarray
    velocities: np.ndarray
    pose: np.ndarray | None = None


@dataclass(frozen=True)
class _Sent:
    """A trajectory sent and not yet answered: the timeline before it, and where it takes over."""

    before: Timeline
    start_ns: int
    trajectory: JointTrajectory


class Tracker:
    """The timeline of the trajectories a planner sent, matched against its robot's joint states.

    Parameters
    ----------
    robot : the robot model (forward kinematics of the states sampled).

    Notes
    -----
    Not thread-safe: one planning thread uses it.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        self._timeline: Timeline | None = None        # what the robot follows, as far as the joint states tell
        self._unconfirmed: Timeline | None = None     # the timeline with a trajectory the controller never answered
        self._hold_pose = robot.config.home_pose.copy()   # platform pose of the timeline's held state
        self._sent: _Sent | None = None

    @property
    def timeline(self) -> Timeline | None:
        """The timeline the robot follows since the last :meth:`follow` (None before the first)."""
        return self._timeline

    def follow(self, reading: JointReading) -> Timeline:
        """The timeline the robot follows, checked against its latest joint state ``reading``.

        The timeline of the trajectories sent, if the joint state agrees with it (if the controller never
        answered the last trajectory: whichever of the two timelines, without it or with it, the joint
        state follows); else the joint state held, if the robot is at rest there.

        Raises
        ------
        StateUnknown
            The robot moves on a motion this tracker did not send, or its joint state does not assemble.
        """
        for candidate in (self._timeline, self._unconfirmed):
            if candidate is not None and np.abs(candidate.sample(reading.stamp_ns).positions
                                                - reading.positions).max() <= MATCH_TOLERANCE:
                self._timeline, self._unconfirmed = candidate, None
                return candidate
        if np.abs(reading.velocities).max() > REST_SPEED:
            raise StateUnknown("the robot is moving on a motion this planner did not send (its joint states differ "
                               "from the trajectories sent); send the path again once it is at rest")
        pos = reading.positions
        fk = self.robot.forward_kinematics(pos[3:], pos[:3], self._hold_pose if reading.pose is None else reading.pose)
        if not fk.converged:
            raise StateUnknown("the robot's joint state cannot be assembled by forward kinematics")
        self._timeline, self._unconfirmed = Timeline(pos), None     # at rest: it stays there until commanded
        self._hold_pose = fk.pose
        return self._timeline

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
        fk = self.robot.forward_kinematics(sample.positions[3:], sample.positions[:3],
                                           self._hold_pose if near is None else near[0])
        if not fk.converged:
            raise StateUnknown("the robot's joint state cannot be assembled by forward kinematics")
        running = None if sample.segment is None or sample.finished else sample.segment.trajectory
        return RobotState(fk.pose, sample.positions, sample.velocities, sample.accelerations, running, sample.t)

    def send(self, start_ns: int, trajectory: JointTrajectory, forget_before_ns: int) -> None:
        """Record ``trajectory``, sent to take over at ``start_ns``, until it is committed or rolled back.

        Segments that stopped running before ``forget_before_ns`` are dropped first (no joint state
        that old is ever matched).
        """
        if self._timeline is None:
            raise StateUnknown("the robot's state is not known yet (no joint state matched)")
        self._timeline.prune(forget_before_ns)
        self._sent = _Sent(self._timeline.copy(), int(start_ns), trajectory)
        self._timeline.switch(start_ns, trajectory)

    def commit(self, takes_over_ns: int | None = None) -> None:
        """The controller accepted the sent trajectory; it takes over at ``takes_over_ns`` (None: as sent).

        A controller at rest may start it later than stamped (at once on receipt): then the timeline
        follows the controller's clock.
        """
        sent, self._sent = self._pending(), None
        if takes_over_ns is not None and takes_over_ns != sent.start_ns:
            self._timeline = sent.before.copy()
            self._timeline.switch(takes_over_ns, sent.trajectory)

    def roll_back(self, unanswered: bool = False) -> None:
        """The controller refused the sent trajectory, or (``unanswered``) never answered it.

        Unanswered, it may still run: the next :meth:`follow` picks whichever timeline, with it or
        without it, the joint states follow.
        """
        sent, self._sent = self._pending(), None
        self._timeline, self._unconfirmed = sent.before, (self._timeline if unanswered else None)

    def _pending(self) -> _Sent:
        if self._sent is None:
            raise RuntimeError("no trajectory was sent since the last commit or roll back")
        return self._sent
