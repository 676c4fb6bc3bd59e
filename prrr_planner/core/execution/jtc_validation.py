"""What Jazzy's joint_trajectory_controller takes on its topic: the message, its parameters, and ``validate``.

From ``joint_trajectory_controller.cpp`` (ros2_controllers jazzy, 4.42): the message as it reaches the
controller (:class:`JointTrajectory`), the parameters of ``joint_trajectory_controller_parameters.yaml``
that the model reads (:class:`JtcParams`, JTC's names), and ``validate_trajectory_msg``'s rules, refusing
with the line JTC logs (:func:`validate`). The control cycle that runs a valid message is
:mod:`~prrr_planner.core.execution.jtc`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .spline import TrajectoryPoint

FLOAT_EPSILON = float(np.finfo(np.float32).eps)     # std::numeric_limits<float>::epsilon()


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A ``trajectory_msgs/JointTrajectory``: joint names, ``header.stamp`` (ns; 0 = "now") and points."""

    joint_names: tuple[str, ...]
    stamp_ns: int
    points: tuple[TrajectoryPoint, ...]

    def __post_init__(self):
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        object.__setattr__(self, "points", tuple(self.points))


@dataclass(frozen=True)
class JointConstraints:
    """``constraints.<joint>``: path and goal position tolerances (0 = not enforced)."""

    trajectory: float = 0.0
    goal: float = 0.0


@dataclass(frozen=True)
class Constraints:
    """``constraints``: JTC's defaults; ``joints`` maps a joint name to its :class:`JointConstraints`."""

    stopped_velocity_tolerance: float = 0.01
    goal_time: float = 0.0
    joints: dict = field(default_factory=dict)

    def of(self, joint: str) -> JointConstraints:
        return self.joints.get(joint, JointConstraints())


@dataclass(frozen=True)
class JtcParams:
    """The parameters of joint_trajectory_controller_parameters.yaml that the model reads (JTC's names).

    ``update_rate`` is the controller's (or the controller manager's) rate, Hz.
    """

    joints: tuple[str, ...]
    command_interfaces: tuple[str, ...] = ("position",)
    state_interfaces: tuple[str, ...] = ("position", "velocity")
    update_rate: int = 100
    allow_partial_joints_goal: bool = False
    open_loop_control: bool = False
    interpolate_from_desired_state: bool = False
    allow_integration_in_goal_trajectories: bool = False
    set_last_command_interface_value_as_state_on_activation: bool = True
    interpolation_method: str = "splines"
    allow_nonzero_velocity_at_trajectory_end: bool = False
    cmd_timeout: float = 0.0
    constraints: Constraints = field(default_factory=Constraints)


@dataclass(frozen=True)
class Validation:
    """Whether JTC takes a message; ``reason`` is the line it logs when it refuses ('' when it takes it)."""

    ok: bool
    reason: str = ""


def _mismatch(n: int, values: np.ndarray, name: str, i: int, allow_empty: bool) -> str:
    if (allow_empty and values.size == 0) or values.size == n:
        return ""
    return f"Mismatch between joint_names size ({n}) and {name} ({values.size}) at point #{i}."


def _point_fields(msg: JointTrajectory, i: int, params: JtcParams) -> str:
    p, n = msg.points[i], len(msg.joint_names)
    if params.allow_integration_in_goal_trajectories:
        if p.positions.size == 0 and p.velocities.size == 0 and p.accelerations.size == 0:
            return "The given trajectory has no position, velocity, or acceleration points."
        # JTC evaluates all three (and logs each mismatch); the first is the one reported here.
        errors = [_mismatch(n, v, name, i, True) for v, name in
                  ((p.positions, "positions"), (p.velocities, "velocities"), (p.accelerations, "accelerations"))]
        return next((e for e in errors if e), "")
    for values, name, allow_empty in ((p.positions, "positions", False), (p.velocities, "velocities", True),
                                      (p.accelerations, "accelerations", True)):
        reason = _mismatch(n, values, name, i, allow_empty)
        if reason:
            return reason
    return ""


def validate(msg: JointTrajectory, params: JtcParams, now_ns: int) -> Validation:
    """JTC's ``validate_trajectory_msg`` against the controller's clock ``now_ns``.

    Refused: a joint count other than the controller's (unless partial goals are allowed), no names, no
    points, an unknown name, a nonzero last velocity (> float epsilon, unless allowed), a nonzero stamp
    whose last point lies before ``now_ns``, times not strictly increasing, field sizes other than the
    names', effort fields without an effort command interface. Accepted: NaN or out-of-limit positions,
    duplicate names (of the right count), velocities or accelerations on some points only, a stamp in
    the past whose end has not passed, a NaN last velocity, a negative first time_from_start.
    """
    names, points = msg.joint_names, msg.points
    if not params.allow_partial_joints_goal and len(names) != len(params.joints):
        return Validation(False, "Joints on incoming trajectory don't match the controller joints.")
    if not names:
        return Validation(False, "Empty joint names on incoming trajectory.")
    if not points:
        return Validation(False, "Empty trajectory received.")
    for name in names:
        if name not in params.joints:
            return Validation(False, f"Incoming joint {name} doesn't match the controller's joints.")
    if not params.allow_nonzero_velocity_at_trajectory_end:
        for i, v in enumerate(points[-1].velocities):
            if abs(v) > FLOAT_EPSILON:
                if i >= len(names):   # joint_names.at(i) throws in the callback
                    return Validation(False, "std::out_of_range from joint_names.at(): more velocities than names")
                return Validation(False, f"Velocity of last trajectory point of joint {names[i]} is not zero: {v:.15f}")
    if msg.stamp_ns != 0:
        end_ns = msg.stamp_ns + points[-1].time_from_start_ns
        if end_ns < now_ns:
            return Validation(False, f"Received trajectory with non-zero start time ({msg.stamp_ns / 1e9:f}) "
                                     f"that ends in the past ({end_ns / 1e9:f})")
    previous_ns = 0
    for i, p in enumerate(points):
        if i > 0 and p.time_from_start_ns <= previous_ns:
            return Validation(False, f"Time between points {i - 1} and {i} is not strictly increasing, it is "
                                     f"{previous_ns / 1e9:f} and {p.time_from_start_ns / 1e9:f} respectively")
        previous_ns = p.time_from_start_ns
        reason = _point_fields(msg, i, params)
        if reason:
            return Validation(False, reason)
        if "effort" not in params.command_interfaces and p.effort.size > 0:
            return Validation(False, "Trajectories with effort fields are only supported for controllers using "
                                     "the 'effort' command interface.")
    return Validation(True)
