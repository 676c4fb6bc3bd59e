"""A model of Jazzy's joint_trajectory_controller (ros2_controllers jazzy, 4.42), behaviour for behaviour.

What it models, from ``joint_trajectory_controller.cpp``:

- ``validate_trajectory_msg``'s rules, refusing with the line JTC logs (:func:`validate`, with the
  message and the parameters in :mod:`~prrr_planner.core.execution.jtc_validation`);
- the topic interface: a valid message replaces the running trajectory at the next update after its
  receipt, whatever its stamp ("always replace old msg with new one for now");
- the first update that samples a trajectory fixes the point before it: the state read at that update
  (measured positions, measured velocities only with a velocity state interface, else zeros), or the last
  command with ``interpolate_from_desired_state``; until point 0's time the controller runs the spline
  from that point to point 0 (:class:`~.spline.Trajectory`);
- the command written is the trajectory sampled one update period ahead (``traj_time_ + update_period_``);
- the tolerances: a path (``constraints.<joint>.trajectory``) violation, or a goal (``goal``,
  ``stopped_velocity_tolerance``) not met ``goal_time`` after the last point, and ``cmd_timeout``,
  replace the trajectory by a hold of the position read in that update.

Not modelled: action goals (their per-goal tolerances and results), speed scaling, joint wraparound,
``decelerate_on_cancel``, the PID of velocity-only or effort command interfaces, and
``allow_integration_in_goal_trajectories`` (validated, but the controller refuses the parameter).
Everything steps on an explicit clock: integer nanoseconds passed in, no wall time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .jtc_validation import (
    FLOAT_EPSILON,
    Constraints,
    JointConstraints,
    JointTrajectory,
    JtcParams,
    Validation,
    validate,
)
from .spline import Trajectory, TrajectoryPoint, TrajectorySample

__all__ = ["FLOAT_EPSILON", "Command", "Constraints", "JointConstraints", "JointTrajectory",
           "JointTrajectoryController", "JtcParams", "LogLine", "Validation", "validate"]


@dataclass(frozen=True, eq=False)
class Command:
    """The command interfaces' values after an update: (n,) per interface JTC claims, else None.

    ``written`` is False when this update wrote nothing (a tolerance violation): the interfaces keep the
    values of the update before, as in ros2_control.
    """

    positions: np.ndarray | None
    velocities: np.ndarray | None
    accelerations: np.ndarray | None
    written: bool


@dataclass(frozen=True)
class LogLine:
    """A line JTC logs during an update: time (ns), level ('ERROR', 'WARN'), text."""

    time_ns: int
    level: str
    text: str


class JointTrajectoryController:
    """Jazzy's JTC on a topic: :meth:`activate`, then :meth:`receive` messages and :meth:`update` cycles.

    The controller manager's loop is read -> update -> write: pass :meth:`update` the state read from the
    hardware at ``now_ns`` (an object with ``positions`` and, per state interface, ``velocities`` and
    ``accelerations``) and write the returned :class:`Command` to it. The attributes ``state_desired``,
    ``state_current`` and ``state_error`` are JTC's (what ``~/controller_state`` publishes); ``log`` holds
    what it logged; ``holding`` is ``rt_is_holding_``. After each update, ``taken_over`` is the message that
    update took over (None if it kept the running one) and ``past_last_point`` whether its command was
    sampled past the running trajectory's last point (what a diagnostic calls "done").

    At rest an update is computed once: after an update that wrote the held last point from a reading,
    with nothing but time left to change (no new message, no command timeout or goal time running), the
    next update on a reading bit for bit the same gives the same state, error and command, so it only
    advances the clocks (:meth:`_update_at_rest`).
    """

    def __init__(self, params: JtcParams):
        if "position" not in params.command_interfaces or "effort" in params.command_interfaces:
            raise ValueError("only position[/velocity/acceleration] command interfaces are modelled (no PID)")
        if params.state_interfaces[:1] != ("position",) or params.interpolation_method not in ("splines", "none"):
            raise ValueError("state_interfaces must start with 'position'; interpolation_method 'splines' or 'none'")
        if params.allow_integration_in_goal_trajectories:
            raise ValueError("allow_integration_in_goal_trajectories is not modelled")
        self.params = params
        self.dof = len(params.joints)
        self.update_period_ns = int(1.0e9 / float(params.update_rate))
        self.has_velocity_state = "velocity" in params.state_interfaces
        self.has_acceleration_state = self.has_velocity_state and "acceleration" in params.state_interfaces
        self.has_velocity_command = "velocity" in params.command_interfaces
        self.has_acceleration_command = "acceleration" in params.command_interfaces
        c = params.constraints
        self.path_tolerance = np.array([c.of(j).trajectory for j in params.joints])
        self.goal_tolerance = np.array([c.of(j).goal for j in params.joints])
        self.goal_time_tolerance = c.goal_time
        self.log: list[LogLine] = []
        self._remap_buffer = np.zeros(self.dof)    # sort_to_local_joint_order's static output vector
        self._prepared = None                       # (message, reordered, buffer) of the latest received

    # -- lifecycle and topic ---------------------------------------------------------------------------------

    def activate(self, now_ns: int, state, command: Command | None = None) -> None:
        """``on_activate``: read the state (and finite command interfaces), hold the position read."""
        self.state_current = self._read(state)
        self.last_commanded_state = self.state_current
        if command is not None and self.params.set_last_command_interface_value_as_state_on_activation:
            p = command.positions
            if p is not None and np.all(np.isfinite(p)):
                self.state_current = self.state_current.replace(positions=p)
                self.last_commanded_state = self.last_commanded_state.replace(positions=p)
        self.last_commanded_time_ns = 0
        self.state_desired = self.state_current
        self.state_error = self._zero_error()
        self.command = Command(self.state_current.positions.copy(),
                               np.zeros(self.dof) if self.has_velocity_command else None,
                               np.zeros(self.dof) if self.has_acceleration_command else None, False)
        self.trajectory: Trajectory | None = None
        self._source = None                           # the message the running trajectory came from
        self._latest = self._hold_message()           # new_trajectory_msg_
        self.holding = True
        self.traj_time_ns = now_ns
        self._last_update_ns = now_ns
        self.taken_over: JointTrajectory | None = None
        self.past_last_point = True
        self._at_rest = False
        self.cmd_timeout = 0.0
        if self.params.cmd_timeout > 0.0:
            if self.params.cmd_timeout > self.goal_time_tolerance:
                self.cmd_timeout = self.params.cmd_timeout
            else:
                self.log.append(LogLine(now_ns, "WARN", "Command timeout must be higher than goal_time tolerance "
                                        f"({self.params.cmd_timeout:f} vs. {self.goal_time_tolerance:f})"))

    def receive(self, msg: JointTrajectory, now_ns: int, prepared=None, validation: Validation | None = None
                ) -> Validation:
        """``topic_callback``: validate against ``now_ns``; a valid message replaces at the next update.

        ``prepared``: :meth:`prepare` of ``msg``, if the caller computed it. ``validation``: ``validate(msg,
        params, now_ns)``, if the caller computed it (JTC validates in its topic callback, off the control
        cycle; for a long trajectory that takes tens of ms, which must not delay an update).
        """
        result = validate(msg, self.params, now_ns) if validation is None else validation
        if result.ok:
            self._latest = msg
            self._prepared = prepared if prepared is not None and prepared[0] is msg else None
            self.holding = False
        else:
            self.log.append(LogLine(now_ns, "ERROR", result.reason))
        return result

    # -- one controller cycle --------------------------------------------------------------------------------

    def update(self, now_ns: int, state) -> Command:
        """One ``update(time, period)``: returns the command interfaces' values after it."""
        period_ns = now_ns - self._last_update_ns
        self._last_update_ns = now_ns
        self.taken_over = None
        if self._at_rest and self._update_at_rest(period_ns, now_ns, state):
            return self.command
        self._at_rest = False
        if self._latest is not self._source:
            self._source = self.taken_over = self._latest
            prepared, self._prepared = self._prepared, None    # used once: a hold must not keep a long one alive
            if prepared is not None and prepared[0] is self._latest:
                local, buffer = prepared[1], prepared[2]       # reordered beforehand, off the control cycle
                if buffer is not None:
                    self._remap_buffer[:] = buffer
            else:
                local = self._sort_to_local_joint_order(self._fill_partial_goal(self._latest))
            self.trajectory = Trajectory(local.points, local.stamp_ns)
        self.state_current = self._read(state)
        traj, method = self.trajectory, self.params.interpolation_method
        first_sample = not traj.sampled_already
        if first_sample:
            if self.params.interpolate_from_desired_state or self.params.open_loop_control:
                if abs(self.last_commanded_time_ns / 1e9) < FLOAT_EPSILON:
                    self.last_commanded_time_ns = now_ns
                traj.set_point_before(self.last_commanded_time_ns, self.last_commanded_state)
            else:
                traj.set_point_before(now_ns, self.state_current)
            self.traj_time_ns = now_ns
        else:
            self.traj_time_ns += period_ns
        desired = traj.sample(self.traj_time_ns, method)
        if desired.valid:
            self.state_desired = desired.point
        ahead = traj.sample(self.traj_time_ns + self.update_period_ns, method, False)
        self.past_last_point = ahead.valid and ahead.end_index == len(traj.points)
        if not ahead.valid:
            return self._unchanged()
        violated, within_goal_time, timed = self._check(now_ns, ahead, first_sample)
        if violated or not within_goal_time:
            return self._unchanged()
        self.command = self._write(ahead.point)
        self.last_commanded_state = ahead.point
        self.last_commanded_time_ns = now_ns
        # Both samples past the last point (the held end, ``Trajectory``'s one ``_after_last``), and
        # nothing that acts on time alone: the next update at the same reading repeats this one.
        self._at_rest = desired.end_index == len(traj.points) and self.past_last_point and not timed
        return self.command

    def _update_at_rest(self, period_ns: int, now_ns: int, state) -> bool:
        """The update after one at rest, if the same: no new message, time not back, the same reading.

        Then :meth:`update` would sample the held end twice again (the clock only moves on past the last
        point), compute the same error from the same reading and write the same command; what changes is
        the time (``traj_time_``, the last command's time). Returns False when the full update must run.
        """
        if self._latest is not self._source or period_ns < 0:
            return False
        current = self.state_current
        if np.asarray(state.positions, float).tobytes() != current.positions.tobytes():
            return False
        if self.has_velocity_state and np.asarray(state.velocities, float).tobytes() != current.velocities.tobytes():
            return False
        if self.has_acceleration_state and (np.asarray(state.accelerations, float).tobytes()
                                            != current.accelerations.tobytes()):
            return False
        self.traj_time_ns += period_ns
        self.last_commanded_time_ns = now_ns
        return True

    def _check(self, now_ns: int, ahead: TrajectorySample, first_sample: bool) -> tuple[bool, bool, bool]:
        """Timeout and tolerances of this cycle; requests the hold JTC requests.

        Returns (violated, within goal time, timed): ``timed`` when a later update could act on time
        alone at the same reading (the command timeout, or a goal not met within ``goal_time``).
        """
        traj = self.trajectory
        before_last_point = ahead.end_index != len(traj.points)
        segment_ns = traj.start_ns + traj.points[ahead.start_index].time_from_start_ns
        time_difference = self.traj_time_ns / 1e9 - segment_ns / 1e9
        if not before_last_point and not self.holding and 0.0 < self.cmd_timeout < time_difference:
            self.log.append(LogLine(now_ns, "WARN", "Aborted due to command timeout"))
            self._latest = self._hold_message()
        self.state_error = self._error(self.state_current, self.state_desired)
        pos_err = np.abs(self.state_error.positions)
        vel = self.state_error.velocities
        vel_err = np.abs(vel) if vel.size else np.zeros(self.dof)
        violated, within_goal_time, timed = False, True, False
        if (before_last_point or first_sample) and not self.holding:
            violated = bool(np.any((self.path_tolerance > 0.0) & (pos_err > self.path_tolerance)))
        if not before_last_point and not self.holding:
            stopped = self.params.constraints.stopped_velocity_tolerance
            outside = np.any((self.goal_tolerance > 0.0) & (pos_err > self.goal_tolerance)) or (
                stopped > 0.0 and np.any(vel_err > stopped))
            timed = self.cmd_timeout > 0.0 or bool(outside and self.goal_time_tolerance != 0.0)
            if outside and self.goal_time_tolerance != 0.0 and time_difference > self.goal_time_tolerance:
                within_goal_time = False
        if violated:
            self.log.append(LogLine(now_ns, "ERROR", "Holding position due to state tolerance violation"))
            self._latest = self._hold_message()
        elif not before_last_point and not within_goal_time:
            self.log.append(LogLine(now_ns, "ERROR", "Exceeded goal_time_tolerance: holding position..."))
            self._latest = self._hold_message()
        return violated, within_goal_time, timed

    # -- JTC's helpers ---------------------------------------------------------------------------------------

    def _read(self, state) -> TrajectoryPoint:
        """``read_state_from_state_interfaces``: velocities only with a velocity state interface."""
        vel = np.asarray(state.velocities, float) if self.has_velocity_state else None
        acc = np.asarray(state.accelerations, float) if self.has_acceleration_state else None
        return TrajectoryPoint(0, np.asarray(state.positions, float), vel, acc)

    def _zero_error(self) -> TrajectoryPoint:
        z = np.zeros(self.dof)
        return TrajectoryPoint(0, z, z if self.has_velocity_state else None, z if self.has_acceleration_state else None)

    def _error(self, current: TrajectoryPoint, desired: TrajectoryPoint) -> TrajectoryPoint:
        """``compute_error_for_joint``: velocity error only with a velocity command (position-only: stays 0)."""
        err = self.state_error
        vel, acc = err.velocities, err.accelerations
        if self.has_velocity_state and self.has_velocity_command:
            vel = desired.velocities - current.velocities
        if self.has_acceleration_state and self.has_acceleration_command:
            acc = desired.accelerations - current.accelerations
        return TrajectoryPoint(0, desired.positions - current.positions, vel, acc)

    def _hold_message(self) -> JointTrajectory:
        """``set_hold_position``: one point at the position read in this update, stamp 0 (start now)."""
        self.holding = True
        zeros = np.zeros(self.dof)
        vel = zeros if self.has_velocity_command or self.has_acceleration_command else None
        acc = zeros if self.has_acceleration_command else None
        point = TrajectoryPoint(0, self.state_current.positions.copy(), vel, acc)
        return JointTrajectory(self.params.joints, 0, (point,))

    def _write(self, point: TrajectoryPoint) -> Command:
        return Command(point.positions.copy(),
                       point.velocities.copy() if self.has_velocity_command else None,
                       point.accelerations.copy() if self.has_acceleration_command else None, True)

    def _unchanged(self) -> Command:
        c = self.command
        return Command(c.positions, c.velocities, c.accelerations, False)

    def _fill_partial_goal(self, msg: JointTrajectory) -> JointTrajectory:
        """Joints missing from a partial goal hold their last position command, at zero velocity."""
        if len(msg.joint_names) == self.dof:
            return msg
        missing = [j for j in self.params.joints if j not in msg.joint_names]
        index = [self.params.joints.index(j) for j in missing]
        held = self.command.positions[index]

        def extend(p: TrajectoryPoint) -> TrajectoryPoint:
            grow = {f: np.concatenate([getattr(p, f), np.zeros(len(missing))])
                    for f in ("velocities", "accelerations", "effort") if getattr(p, f).size}
            if p.positions.size:
                grow["positions"] = np.concatenate([p.positions, held])
            return p.replace(**grow)

        return JointTrajectory(msg.joint_names + tuple(missing), msg.stamp_ns, tuple(extend(p) for p in msg.points))

    def prepare(self, msg: JointTrajectory):
        """(msg, its points in the controller's joint order, the remap buffer after it), or None; pure.

        JTC reorders a message inside the update that takes it over; for a message naming every joint
        once the result depends on the message alone, so a caller may compute it beforehand, on another
        thread, and pass it to :meth:`receive` (a long trajectory then never stalls a cycle). The buffer
        is what JTC's static remap vector holds after it: the last point's last non-empty field. Partial
        goals and duplicate names give None: they are reordered in the update, as JTC does.
        """
        if (not msg.points or len(msg.joint_names) != self.dof
                or set(msg.joint_names) != set(self.params.joints)):
            return None
        order = [msg.joint_names.index(j) for j in self.params.joints]
        fields = ("positions", "velocities", "accelerations", "effort")

        def reorder(values: np.ndarray) -> np.ndarray:
            return values[order] if values.size == self.dof else values

        points = tuple(p.replace(**{f: reorder(getattr(p, f)) for f in fields}) for p in msg.points)
        last = [getattr(points[-1], f) for f in fields if getattr(points[-1], f).size == self.dof]
        buffer = last[-1].copy() if last else None
        return msg, JointTrajectory(self.params.joints, msg.stamp_ns, points), buffer

    def _sort_to_local_joint_order(self, msg: JointTrajectory) -> JointTrajectory:
        """Reorder every field to the controller's joints through JTC's one static buffer.

        With duplicate names a joint is never written and keeps what the buffer held from the previous
        remap (JTC's ``static std::vector<double> output``).
        """
        mapping = [self.params.joints.index(j) for j in msg.joint_names]

        def remap(values: np.ndarray) -> np.ndarray:
            if values.size == 0 or values.size != len(mapping):
                return values
            for i, m in enumerate(mapping):
                self._remap_buffer[m] = values[i]
            return self._remap_buffer.copy()

        points = tuple(p.replace(**{f: remap(getattr(p, f)) for f in ("positions", "velocities", "accelerations",
                                                                        "effort")}) for p in msg.points)
        return JointTrajectory(self.params.joints, msg.stamp_ns, points)
