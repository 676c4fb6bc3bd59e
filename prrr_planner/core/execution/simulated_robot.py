"""A simulated 3(P)RRR under a joint_trajectory_controller: the take-over rule and one execution step.

The controller node wires this to topics; everything it decides lives here, in one module, so that a
model of a real controller can take its place. The robot executes a
:class:`~prrr_planner.core.execution.timeline.Timeline`:

- :meth:`SimulatedRobot.accept` is the take-over rule of joint_trajectory_controller: a trajectory
  stamped in the future takes over at its stamp, stamp 0 takes over now (a little ahead for a moving
  robot), a stamp in the past only for a robot at rest. Its first point must be the state at that time
  (else that point is reached from there), and the continuous motion as it will be executed must
  assemble without crossing a singularity (:func:`~prrr_planner.core.execution.motion_check.check_motion`).
- :meth:`SimulatedRobot.step` moves to the timeline's state at a time: the platform follows by forward
  kinematics started between the waypoint poses the validation assembled; a jump beyond the step
  (another assembly) or a failed FK holds the last assembled state, from which the next valid
  trajectory is accepted. It tracks the distance of the platform to the validated poses.

Every method takes the robot's lock for the short moments it reads or changes the state; the motion
check of :meth:`accept` runs outside it, so a tick never waits for a validation.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ..kinematics.robot import Robot
from .limit_check import limits_exceeded
from .motion_check import BRANCH_TOLERANCE, check_motion, pose_distance_to_segment
from .state import RobotState
from .timeline import Timeline, TimelineSample
from .trajectory import JointTrajectory

START_TOLERANCE = 1e-4        # m / rad: a trajectory's first point against the state where it takes over
NOW_LEAD_NS = 50_000_000      # a stamp-0 trajectory for a moving robot takes over this far ahead
FAILED = "forward kinematics failed during execution; holding the last pose"


class Refused(ValueError):  # noqa: N818 - reads as what happened to the trajectory
    """A trajectory the robot does not take; the text is the one-line reason."""


class Step(Enum):
    """What one :meth:`SimulatedRobot.step` did."""

    HOLDING = "holding"        # nothing runs (or execution failed earlier): the robot stays where it is
    MOVING = "moving"
    DONE = "done"              # reached the last waypoint of the running trajectory in this step
    FAILED = "failed"          # could not assemble the next state: holds the last assembled one


@dataclass(frozen=True)
class TakeOver:
    """Where a new trajectory takes over: its start time and the robot's state then."""

    start_ns: int
    positions: np.ndarray
    velocities: np.ndarray
    pose: np.ndarray
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True)
class Accepted:
    """A trajectory the robot took: it starts at ``start_ns``; ``now_ns`` is when it was scheduled."""

    start_ns: int
    now_ns: int
    trajectory: JointTrajectory


@dataclass(frozen=True)
class Snapshot:
    """The robot's state and the figures of its current execution (a consistent copy).

    Attributes
    ----------
    joints, velocities : (6,) m, rad; m/s, rad/s.
    pose : (3,) platform pose by forward kinematics.
    state : 'idle', 'executing', 'done' or 'error'; ``reason`` says why for 'error'.
    max_tracking_error : m, largest distance of the platform to the validated poses in this execution.
    min_dexterity : lowest dexterity met in this execution (at the pose for 'idle').
    accepted, executed : trajectories accepted and executed to their end since the start.
    """

    joints: np.ndarray
    velocities: np.ndarray
    pose: np.ndarray
    state: str
    reason: str
    max_tracking_error: float
    min_dexterity: float
    accepted: int
    executed: int


class SimulatedRobot:
    """The simulated robot, at rest at ``pose`` (default: home with every λ = 0) until commanded."""

    def __init__(self, robot: Robot, pose=None):
        rest = RobotState.at_rest(robot, pose)
        self.robot = robot
        self.lock = threading.Lock()          # the state below: tick thread vs validation thread
        self.timeline = Timeline(rest.joints)
        self.joints, self.velocities, self.pose = rest.joints, np.zeros(6), rest.pose
        self.state, self.reason = "idle", ""
        self.max_tracking_error = 0.0
        self.min_dexterity = float(robot.dexterity(self.pose[None], self.joints[:3])[0])
        self.accepted = self.executed = 0
        self._running = None                  # the segment the last step executed

    # -- the take-over rule -----------------------------------------------------------------------
    def accept(self, stamp_ns: int, times, positions, velocities, clock: Callable[[], int], *,
               accelerations=None) -> Accepted:
        """Schedule a checked trajectory (joint order, limits and times already checked) by the take-over rule.

        Parameters
        ----------
        stamp_ns : its header stamp, ns; 0 = now.
        times : (T,) s from its start; positions (T, 6); velocities (T, 6) or None; accelerations (T, 6) or
            None (with velocities: quintics, the controller's rule).
        clock : the current time, ns (read before and after the validation).

        Raises
        ------
        Refused
            A stamp in the past for a moving robot, a first point at time 0 off the state where it takes
            over, a motion that does not assemble, or a validation that outlasted the start of a motion.
        """
        take_over = self.take_over(stamp_ns, clock())
        trajectory = self.prepare(take_over, times, positions, velocities, accelerations)
        with self.lock:
            now = clock()
            if take_over.start_ns < now and not self.timeline.at_rest_after(now):
                raise Refused(f"validation ended {(now - take_over.start_ns) / 1e6:.1f} ms after its start time "
                              "while the robot moves; stamp it later")
            start = max(take_over.start_ns, now)
            self.timeline.switch(start, trajectory)
            self.accepted += 1
        return Accepted(start, now, trajectory)

    def take_over(self, stamp_ns: int, now_ns: int) -> TakeOver:
        """When a trajectory stamped ``stamp_ns`` that arrives at ``now_ns`` takes over, and the state then."""
        with self.lock:
            resting = self.timeline.at_rest_after(now_ns)
            if stamp_ns == 0:                  # start now: for a moving robot, a little ahead of now
                start = now_ns if resting else now_ns + NOW_LEAD_NS
            elif stamp_ns < now_ns:
                if not resting:
                    raise Refused(f"its start time passed {(now_ns - stamp_ns) / 1e6:.1f} ms before it arrived "
                                  "while the robot moves; stamp it later")
                start = now_ns                 # at rest nothing has happened since: start now
            else:
                start = stamp_ns
            ref = self.timeline.sample(start)
            pose = self._pose_at(ref) if ref.segment is not None else self.pose.copy()
        return TakeOver(int(start), ref.positions, ref.velocities, pose, ref.accelerations)

    def prepare(self, take_over: TakeOver, times, positions, velocities, accelerations=None) -> JointTrajectory:
        """The trajectory as it will run from ``take_over``, checked as executed (Refused if not safe)."""
        times, pos = np.asarray(times, dtype=np.float64), np.asarray(positions, dtype=np.float64)
        vel = None if velocities is None else np.asarray(velocities, dtype=np.float64)
        acc = None if accelerations is None or vel is None else np.asarray(accelerations, dtype=np.float64)
        if times[0] == 0.0:
            off = np.abs(pos[0] - take_over.positions).max()
            if off > START_TOLERANCE:
                raise Refused(f"its first point (time 0) is not the joint state where it takes over (off by "
                              f"{off:.4g}); start it later or from there")
            pos = pos.copy()
            pos[0] = take_over.positions       # exactly, so the motion is continuous
        else:                                  # reach the first point from the state at the take-over
            times, pos = np.r_[0.0, times], np.vstack([take_over.positions, pos])
            if vel is not None:
                vel = np.vstack([take_over.velocities, vel])
            if acc is not None:
                acc = np.vstack([take_over.accelerations, acc])
        check = check_motion(self.robot, JointTrajectory(times, pos, vel, accelerations=acc),
                             start_pose=take_over.pose, min_dexterity=0.0)
        if not check.ok:
            raise Refused(check.reason)
        beyond = self._beyond_limits(times, pos, vel, acc)
        if beyond:
            raise Refused(beyond)
        trajectory = JointTrajectory(times, pos, vel, check.poses, 0, check.min_dexterity, acc)
        trajectory.sample(0.0)                 # build its spline here, not in the first step of the execution
        return trajectory

    def _beyond_limits(self, times, pos, vel, acc) -> str:
        """Why a quintic trajectory exceeds the drives' velocity/acceleration/jerk limits ('' if it does not).

        The simulated drives refuse such a trajectory rather than saturate it (a saturating joint limiter
        would leave the robot off the checked motion). Trajectories without accelerations (cubic, linear)
        are not bounded here: their peaks are not what the planner sends.
        """
        limits = self.robot.config.motion_limits
        if limits is None or acc is None:
            return ""
        beyond = limits_exceeded(JointTrajectory(times, pos, vel, accelerations=acc), limits)
        return f"beyond the drives' limits: {beyond}" if beyond else ""

    def _pose_at(self, sample: TimelineSample) -> np.ndarray:
        """Platform pose of a timeline sample, by FK from its segment's waypoint poses."""
        guess, _ = sample.between_waypoints(self.robot.config.characteristic_length)
        fk = self.robot.forward_kinematics(sample.positions[3:], sample.positions[:3], guess)
        return fk.pose if fk.converged else guess

    # -- execution --------------------------------------------------------------------------------
    def step(self, now_ns: int) -> Step:
        """Move to the timeline's state at ``now_ns``: FK from the last pose, tracking error, done."""
        with self.lock:
            sample = self.timeline.sample(now_ns)
            self.timeline.prune(now_ns)
            if sample.segment is None:
                return Step.HOLDING
            return self._advance(sample)

    def _advance(self, sample: TimelineSample) -> Step:
        segment = sample.segment
        if segment is not self._running:
            self._running = segment
            self.state, self.reason = "executing", ""
            self.max_tracking_error, self.min_dexterity = 0.0, float("inf")
        if self.state != "executing":
            return Step.HOLDING
        target = sample.positions
        # Newton starts between the waypoint poses that the validation assembled, so it finds the same
        # assembly (a jump beyond the step would be another one).
        L = self.robot.config.characteristic_length
        guess, step = sample.between_waypoints(L)
        fk = self.robot.forward_kinematics(target[3:], target[:3], guess)
        if not fk.converged or np.linalg.norm((fk.pose - guess) * [1, 1, L]) > step + BRANCH_TOLERANCE:
            self.timeline.hold(self.joints)    # the next valid trajectory starts from the last assembled state
            self._running = None
            self.velocities = np.zeros(6)
            self.state, self.reason = "error", FAILED
            return Step.FAILED
        self.joints, self.velocities, self.pose = target.copy(), sample.velocities.copy(), fk.pose
        poses, i = segment.trajectory.poses, sample.waypoint
        error = pose_distance_to_segment(self.pose, poses[i], poses[min(i + 1, len(poses) - 1)], L)
        self.max_tracking_error = max(self.max_tracking_error, error)
        self.min_dexterity = min(self.min_dexterity, float(self.robot.dexterity(self.pose[None], self.joints[:3])[0]))
        if sample.finished:
            self.state = "done"
            self.executed += 1
            return Step.DONE
        return Step.MOVING

    def snapshot(self) -> Snapshot:
        """A consistent copy of the state and the figures of the execution."""
        with self.lock:
            return Snapshot(self.joints.copy(), self.velocities.copy(), self.pose.copy(), self.state, self.reason,
                            self.max_tracking_error, self.min_dexterity, self.accepted, self.executed)
