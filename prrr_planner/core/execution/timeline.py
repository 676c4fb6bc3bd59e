"""What the simulated controller executes over time: trajectories that take over at absolute times.

A trajectory stamped with a start time replaces, from that time on, whatever was running or
scheduled; before it, the earlier motion goes on (the keep-until-stamp rule of ROS 1 and of Rolling's
``allow_trajectory_replacement``; Jazzy's joint_trajectory_controller instead replaces at receipt and
bridges to point 0, see :mod:`~prrr_planner.core.execution.jtc`); after a trajectory's last waypoint the
robot holds it. The controller executes a :class:`Timeline`; the
planner keeps a copy of the same timeline (the trajectories it sent) to know the state the robot will
have when its next trajectory takes over. Both sample it with the same code, so they agree exactly.
Times are integer nanoseconds (ROS time), so that differences of absolute times lose no precision.
With numba, a segment is sampled by the kernels of :mod:`.timeline_compiled` (bit for bit the numpy
reference, :meth:`JointTrajectory.sample`, which ``compiled=False`` runs).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..jit import use_compiled
from .timeline_compiled import QUINTIC, positions_at, states_at
from .trajectory import JointSample, JointTrajectory


@dataclass(frozen=True)
class Segment:
    """One trajectory of a timeline: it runs from ``start_ns`` until the next segment starts."""

    start_ns: int
    trajectory: JointTrajectory

    @cached_property
    def kernel_arrays(self) -> tuple | None:
        """(times, positions, velocities, accelerations, degree) as the kernels take them; None below 2 waypoints.

        Contiguous float64 (one compiled specialization); velocities and accelerations are the positions
        where the trajectory has none (unread at degree 1 and 3).
        """
        traj = self.trajectory
        if len(traj.times) < 2:
            return None
        positions = np.ascontiguousarray(traj.positions, dtype=np.float64)
        degree = 1 if traj.velocities is None else (3 if traj.accelerations is None else QUINTIC)
        velocities = positions if degree == 1 else np.ascontiguousarray(traj.velocities, dtype=np.float64)
        accelerations = positions if degree < QUINTIC else np.ascontiguousarray(traj.accelerations, dtype=np.float64)
        return np.ascontiguousarray(traj.times, dtype=np.float64), positions, velocities, accelerations, degree

    def sample(self, t: np.ndarray, compiled: bool) -> JointSample:
        """``trajectory.sample(t)``, t (n,) s from ``start_ns``; by :func:`~.timeline_compiled.states_at` if compiled.

        The kernel takes the quintic; straight lines, cubics and a single waypoint are sampled by numpy.
        """
        arrays = self.kernel_arrays if compiled else None
        if arrays is None or arrays[4] != QUINTIC:
            return self.trajectory.sample(t)
        n = len(t)
        pos, vel, acc = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
        seg = np.empty(n, dtype=np.int64)
        states_at(*arrays[:4], np.ascontiguousarray(t, dtype=np.float64), pos, vel, acc, seg)
        return JointSample(pos, vel, seg, acc)


@dataclass(frozen=True)
class TimelineSample:
    """State of a timeline at one time.

    Attributes
    ----------
    positions, velocities : (6,) joint positions and velocities (m, rad; m/s, rad/s).
    segment : the segment running at that time, or None while holding the initial state.
    waypoint : index i of the waypoints i, i + 1 of ``segment`` being interpolated (0 if none).
    t : time since the segment's start, s (0 if none).
    accelerations : (6,) joint accelerations (m/s², rad/s²; 0 where the spline has none or while holding).
    """

    positions: np.ndarray
    velocities: np.ndarray
    segment: Segment | None
    waypoint: int
    t: float
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def between_waypoints(self, characteristic_length: float) -> tuple[np.ndarray, float] | None:
        """(pose interpolated in time between the poses of waypoints i, i + 1, their distance in (x, y, L·φ)).

        A starting point for the forward kinematics of this sample on the segment's assembly; None
        while holding the initial state or when the segment carries no waypoint poses.
        """
        if self.segment is None or self.segment.trajectory.poses is None:
            return None
        traj, i = self.segment.trajectory, self.waypoint
        if self.finished or len(traj.times) < 2:
            return traj.poses[-1].copy(), 0.0
        t0, t1 = float(traj.times[i]), float(traj.times[i + 1])
        s = min(max((self.t - t0) / (t1 - t0), 0.0), 1.0)
        p0 = traj.poses[i]
        d = traj.poses[i + 1] - p0
        x, y, z = float(d[0]), float(d[1]), float(d[2]) * characteristic_length
        # np.linalg.norm's own sum (sqrt of the dot product, in this order), without its overhead.
        return p0 + s * d, math.sqrt(x * x + y * y + z * z)

    @property
    def finished(self) -> bool:
        """Whether the running segment has reached its last waypoint (or there is none)."""
        return self.segment is None or self.t >= self.segment.trajectory.duration


@dataclass(frozen=True)
class TimelineStates:
    """States of a timeline at n times, as arrays (:meth:`Timeline.states_many`).

    Attributes
    ----------
    positions, velocities, accelerations : (n, 6) as :class:`TimelineSample`'s (0 while holding).
    segments : the segment running at each time (None while holding the initial state).
    waypoints : (n,) the waypoint index i of each (0 while holding).
    t : (n,) time since its segment's start, s (0 while holding).
    runs : (lo, hi, segment) for each run of consecutive rows on one segment (or on the held state).
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    segments: tuple
    waypoints: np.ndarray
    t: np.ndarray
    runs: tuple

    def fk_guesses(self, hold_pose=None) -> np.ndarray | None:
        """(n, 3) the poses of :meth:`TimelineSample.between_waypoints` of each row, ``hold_pose`` while holding.

        None where a row has none (a segment without waypoint poses, or holding with no ``hold_pose``). The
        same operations row by row, so the same values.
        """
        out = np.empty((len(self.t), 3))
        for lo, hi, seg in self.runs:
            if seg is None:
                if hold_pose is None:
                    return None
                out[lo:hi] = hold_pose
                continue
            traj = seg.trajectory
            if traj.poses is None:
                return None
            if len(traj.times) < 2:
                out[lo:hi] = traj.poses[-1]
                continue
            i, t = self.waypoints[lo:hi], self.t[lo:hi]
            finished = t >= traj.duration
            i = np.where(finished, 0, i)
            t0, t1 = traj.times[i], traj.times[i + 1]
            s = np.minimum(np.maximum((t - t0) / (t1 - t0), 0.0), 1.0)
            p0 = traj.poses[i]
            out[lo:hi] = np.where(finished[:, None], traj.poses[-1], p0 + s[:, None] * (traj.poses[i + 1] - p0))
        return out


class Timeline:
    """Trajectories with absolute start times, after an initial state held at rest.

    Parameters
    ----------
    positions : (6,) the joint state held before the first trajectory.
    compiled : sample by the compiled kernels (None: when numba is available; False: the numpy reference).
    """

    def __init__(self, positions, compiled: bool | None = None):
        self._hold = np.array(positions, dtype=np.float64).reshape(6)
        self._segments: list[Segment] = []
        self.compiled = use_compiled(compiled)

    @property
    def segments(self) -> tuple[Segment, ...]:
        return tuple(self._segments)

    def copy(self) -> Timeline:
        """An independent copy (segments are immutable and shared)."""
        other = Timeline(self._hold, self.compiled)
        other._segments = list(self._segments)
        return other

    def hold(self, positions) -> None:
        """Forget every trajectory and hold ``positions`` (6,) at rest from now on."""
        self._hold = np.array(positions, dtype=np.float64).reshape(6)
        self._segments.clear()

    def switch(self, start_ns: int, trajectory: JointTrajectory) -> None:
        """From ``start_ns`` on, execute ``trajectory`` (drops everything scheduled at or after it)."""
        self._segments = [s for s in self._segments if s.start_ns < start_ns]
        self._segments.append(Segment(int(start_ns), trajectory))

    def prune(self, now_ns: int) -> None:
        """Drop segments that ended being relevant before ``now_ns`` (keeps the running one)."""
        running = [i for i, s in enumerate(self._segments) if s.start_ns <= now_ns]
        if len(running) > 1:
            last = running[-1]
            self._segments = self._segments[last:]

    def sample(self, t_ns: int) -> TimelineSample:
        """The joint state at absolute time ``t_ns``."""
        current = None
        for s in self._segments:
            if s.start_ns <= t_ns:
                current = s
            else:
                break
        if current is None:
            return TimelineSample(self._hold.copy(), np.zeros(6), None, 0, 0.0)
        t = (int(t_ns) - current.start_ns) * 1e-9
        js = current.sample(np.array([t]), self.compiled)
        acc = np.zeros(6) if js.accelerations is None else js.accelerations[0]
        return TimelineSample(js.positions[0], js.velocities[0], current, int(js.segment[0]), t, acc)

    def sample_many(self, times_ns) -> list[TimelineSample]:
        """:meth:`sample` at each of ``times_ns`` (increasing), with one spline evaluation per segment."""
        states = self.states_many(times_ns)
        return [TimelineSample(states.positions[i], states.velocities[i], states.segments[i], int(states.waypoints[i]),
                               float(states.t[i]), states.accelerations[i]) for i in range(len(states.t))]

    def states_many(self, times_ns) -> TimelineStates:
        """The states of :meth:`sample_many` at ``times_ns`` (n,) as arrays, one spline call per segment run."""
        at = np.asarray(times_ns, dtype=np.int64).reshape(-1)
        n = len(at)
        starts = np.array([s.start_ns for s in self._segments], dtype=np.int64)
        index = np.searchsorted(starts, at, side="right") - 1         # bisect_right: the segment running then
        pos, vel, acc = np.empty((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
        waypoints, t = np.zeros(n, dtype=np.int64), np.zeros(n)
        segments: list[Segment | None] = [None] * n
        runs, lo = [], 0
        while lo < n:
            k, hi = int(index[lo]), lo + 1
            while hi < n and index[hi] == k:
                hi += 1
            if k < 0:
                pos[lo:hi] = self._hold
            else:
                seg = self._segments[k]
                t[lo:hi] = (at[lo:hi] - seg.start_ns) * 1e-9
                js = seg.sample(t[lo:hi], self.compiled)
                pos[lo:hi], vel[lo:hi], waypoints[lo:hi] = js.positions, js.velocities, js.segment
                if js.accelerations is not None:
                    acc[lo:hi] = js.accelerations
                segments[lo:hi] = [seg] * (hi - lo)
            runs.append((lo, hi, None if k < 0 else self._segments[k]))
            lo = hi
        return TimelineStates(pos, vel, acc, tuple(segments), waypoints, t, tuple(runs))

    def positions_many(self, times_ns) -> np.ndarray:
        """(n, 6) the positions of :meth:`sample_many` at ``times_ns`` (n,), without the rest of the samples.

        What the plausibility check of a joint state reads; compiled, one kernel call per segment.
        """
        if not self.compiled:
            return np.array([s.positions for s in self.sample_many(times_ns)]).reshape(-1, 6)
        at = np.asarray(times_ns, dtype=np.int64).reshape(-1)
        starts = [s.start_ns for s in self._segments]
        index = [bisect_right(starts, int(t)) - 1 for t in at]
        out = np.empty((len(at), 6))
        lo = 0
        while lo < len(at):                       # runs of times on one segment (one run when increasing)
            k, hi = index[lo], lo + 1
            while hi < len(at) and index[hi] == k:
                hi += 1
            arrays = None if k < 0 else self._segments[k].kernel_arrays
            if k < 0:
                out[lo:hi] = self._hold
            elif arrays is None:                  # a single waypoint: held
                out[lo:hi] = self._segments[k].trajectory.positions[0]
            else:
                positions_at(*arrays, self._segments[k].start_ns, at[lo:hi], out[lo:hi])
            lo = hi
        return out

    def at_rest_after(self, t_ns: int) -> bool:
        """Whether nothing is scheduled after ``t_ns`` and the motion running then has finished."""
        if any(s.start_ns > t_ns for s in self._segments):
            return False
        return self.sample(t_ns).finished
