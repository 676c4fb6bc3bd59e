"""A hand-over that is safe whichever way the controller replaces its running trajectory.

Jazzy's joint_trajectory_controller replaces the running trajectory at the update after a message
arrives, whatever its stamp, and bridges from the state it reads then to point 0 (:mod:`.jtc`); ROS 1
and Rolling's ``allow_trajectory_replacement`` keep the old one until the stamp (:mod:`.timeline`).
Either way, what the robot does between receipt and take-over depends on the controller, unless the
message itself says it. So the trajectory a planner sends begins with the *continuation* of the
motion the robot is executing:

- it is stamped ``stamp_ns`` a little before it is published, so it always arrives after its stamp
  and the controller enters it mid-way, at its own clock (JTC samples the message, no bridge at all;
  one that keeps the old motion until the stamp switches to an identical one);
- from the stamp to ``takeover_ns`` it holds the running motion's own waypoints and exact samples
  (positions, velocities, accelerations) at both ends, so each segment is the very polynomial the
  robot is on (a quintic or cubic through a polynomial's own end values is that polynomial);
- from ``takeover_ns`` on it is the new, checked motion, whose first point is the state there.

What the robot executes before the take-over is therefore the motion checked when it was sent, and
the motion after it is the one checked now. Times are integer nanoseconds (ROS time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import jit
from ..kinematics.robot import Robot
from .timeline import Timeline
from .trajectory import JointTrajectory


@dataclass(frozen=True)
class HandOver:
    """A trajectory to send: the running motion's continuation, then the new motion.

    Attributes
    ----------
    stamp_ns : header stamp, ns: time 0 of ``trajectory``.
    takeover_ns : absolute time where the new motion begins, ns.
    trajectory : times from the stamp, s; the first ``continuation_points`` waypoints are the
        running motion's (their last is the new motion's first point).
    continuation_points : waypoints from the stamp up to and including the take-over.
    """

    stamp_ns: int
    takeover_ns: int
    trajectory: JointTrajectory
    continuation_points: int


def _breakpoints(timeline: Timeline, from_ns: int, to_ns: int) -> np.ndarray:
    """Absolute times (ns, increasing) where the continuation needs a waypoint in ``[from_ns, to_ns]``.

    Both ends, every segment start between them and every waypoint of a segment while it runs there:
    between two breakpoints the timeline is then one polynomial of one segment.
    """
    times = [np.array([from_ns, to_ns], dtype=np.int64)]
    segments = timeline.segments
    for k, seg in enumerate(segments):
        end_ns = min(segments[k + 1].start_ns if k + 1 < len(segments) else to_ns, to_ns)
        if end_ns <= from_ns or seg.start_ns >= to_ns:
            continue
        waypoints = seg.start_ns + np.round(seg.trajectory.times * 1e9).astype(np.int64)
        times.append(waypoints[(waypoints > from_ns) & (waypoints < end_ns)])
        if seg.start_ns > from_ns:
            times.append(np.array([seg.start_ns], dtype=np.int64))
    return np.unique(np.concatenate(times))


def _poses_by_fk(robot: Robot, positions: np.ndarray, guess: np.ndarray, compiled: bool | None) -> np.ndarray:
    """Platform poses (n, 3) of joint rows ``positions`` (n, 6), each by Newton from its ``guess`` row (n, 3).

    The guess itself where Newton does not converge. Compiled: :func:`.stop_compiled.poses_by_fk`, bitwise
    ``forward_kinematics_batch``.
    """
    if jit.use_compiled(compiled):
        from ..kinematics.geometry import kernel_geometry
        from .stop_compiled import poses_by_fk
        poses, converged = poses_by_fk(positions, guess, kernel_geometry(robot))
    else:
        fk = robot.forward_kinematics_batch(positions[:, 3:], positions[:, :3], guess)
        poses, converged = fk.poses, fk.converged
    return np.where(converged[:, None], poses, guess)


def continuation(robot: Robot, timeline: Timeline, from_ns: int, to_ns: int,
                 hold_pose=None, compiled: bool | None = None) -> JointTrajectory:
    """The motion of ``timeline`` from ``from_ns`` to ``to_ns`` as a trajectory whose time 0 is ``from_ns``.

    Waypoint poses are the platform poses by forward kinematics, started near the timeline's own
    waypoint poses (its assembly), or at ``hold_pose`` (3,) where it holds its initial state; None
    if some are unknown. ``compiled``: the FK by the compiled kernel (None: when numba is available).
    """
    if to_ns <= from_ns:
        raise ValueError("a continuation needs to_ns > from_ns")
    at = _breakpoints(timeline, from_ns, to_ns)
    states = timeline.states_many(at)
    guess = states.fk_guesses(hold_pose)          # one batch FK, each row started on the timeline's assembly
    poses = None if guess is None else _poses_by_fk(robot, states.positions, guess, compiled)
    return JointTrajectory((at - at[0]) * 1e-9, states.positions, states.velocities, poses,
                           accelerations=states.accelerations)


def hand_over(robot: Robot, timeline: Timeline, stamp_ns: int, takeover_ns: int, motion: JointTrajectory,
              hold_pose=None, compiled: bool | None = None) -> HandOver:
    """The trajectory to send: ``timeline``'s continuation from ``stamp_ns``, then ``motion`` from ``takeover_ns``.

    Parameters
    ----------
    timeline : what the robot executes now (the trajectories sent so far).
    stamp_ns : the header stamp, before the message can arrive (ns).
    takeover_ns : where ``motion`` begins (ns, > stamp_ns); ``motion.positions[0]`` must be the timeline's
        state there (the motion was built from it).
    motion : the new checked motion (times from its own start, s; with velocities and accelerations).
    hold_pose : (3,) the platform pose of the timeline's initial state (for its waypoint poses).
    compiled : the continuation's FK by the compiled kernel or numpy (None: when numba is available).
    """
    head = continuation(robot, timeline, stamp_ns, takeover_ns, hold_pose, compiled)
    off = np.abs(head.positions[-1] - motion.positions[0]).max()
    if off > 1e-9:
        raise ValueError(f"the motion does not begin at the timeline's state at its take-over (off by {off:.3g})")
    lead = (int(takeover_ns) - int(stamp_ns)) * 1e-9
    n = len(head.times)

    # The motion's own first point (its exact values) replaces the continuation's last sample.
    positions = np.concatenate((head.positions[:-1], motion.positions))
    velocities = np.concatenate((head.velocities[:-1], motion.velocities))
    accelerations = (None if motion.accelerations is None
                     else np.concatenate((head.accelerations[:-1], motion.accelerations)))
    poses = None if head.poses is None or motion.poses is None else np.concatenate((head.poses[:-1], motion.poses))
    trajectory = JointTrajectory(np.concatenate((head.times[:-1], lead + motion.times)), positions, velocities,
                                 poses, n - 1 + motion.reconfiguration_points,
                                 motion.min_dexterity, accelerations)
    return HandOver(int(stamp_ns), int(takeover_ns), trajectory, n)


def withdrawal(robot: Robot, before: Timeline, stamp_ns: int, now_ns: int, min_end_ns: int,
               hold_pose=None, compiled: bool | None = None) -> JointTrajectory:
    """The motion ``before`` a trajectory given up on, to send again from ``stamp_ns`` (time 0 there).

    It runs to the end of the segment running at ``now_ns`` (at rest there, as every trajectory ends), and
    at least to ``min_end_ns``; a controller that receives it after the one given up on takes it instead.
    """
    sample = before.sample(now_ns)
    end = int(min_end_ns)
    if sample.segment is not None and not sample.finished:
        end = max(end, sample.segment.start_ns + round(sample.segment.trajectory.duration * 1e9))
    return continuation(robot, before, stamp_ns, end, hold_pose, compiled)
