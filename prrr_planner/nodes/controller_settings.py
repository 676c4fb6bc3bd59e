"""The controller node's parameters: joint_trajectory_controller's (jazzy names) and the hardware model's.

The JTC parameters carry the names of ``joint_trajectory_controller_parameters.yaml`` (jazzy), so one
params file section reads the same for this node and for a ros2_control controller; they are read-only,
as a ros2_control controller reads them once, on configure. The hardware parameters choose the model
under the controller (:mod:`prrr_planner.core.execution.hardware`). The test knobs ``clock_offset_ms``
and ``receipt_delay_ms`` may change at runtime.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from prrr_planner.core.execution.hardware import MODELS, HardwareConfig
from prrr_planner.core.execution.jtc_validation import Constraints, JointConstraints, JtcParams
from prrr_planner.nodes.common import Param

MS = 1_000_000

PARAMETERS = {
    "robot_config": Param("", "robot.yaml path; '' = the shipped one", read_only=True),
    # joint_trajectory_controller (jazzy) --------------------------------------------------------------
    "joints": Param(["prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3"],
                    "the controlled joints, robot.yaml's joint names in any order (the default: robot.yaml's)",
                    read_only=True),
    "command_interfaces": Param(["position"], "JTC command interfaces: position [, velocity [, acceleration]]",
                                read_only=True),
    "state_interfaces": Param(["position", "velocity"], "JTC and hardware state interfaces: position [, velocity]; "
                              "without velocity joint_states carry NaN velocities", read_only=True),
    "update_rate": Param(100, "controller manager rate: read -> update -> write and joint_states [Hz]", 1, 1000,
                         read_only=True),
    "interpolation_method": Param("splines", "JTC interpolation_method: 'splines' or 'none'", read_only=True),
    "allow_partial_joints_goal": Param(False, "JTC: accept trajectories for some joints only", read_only=True),
    "allow_nonzero_velocity_at_trajectory_end": Param(False, "JTC: accept a last point with nonzero velocity",
                                                      read_only=True),
    "interpolate_from_desired_state": Param(False, "JTC: bridge a new trajectory from the last command, not the "
                                            "state read", read_only=True),
    "open_loop_control": Param(False, "JTC: as interpolate_from_desired_state (deprecated in JTC)", read_only=True),
    "cmd_timeout": Param(0.0, "JTC: hold this long after the last point of a trajectory [s]; 0 = never", 0.0, 1e6,
                         read_only=True),
    "constraints.stopped_velocity_tolerance": Param(0.01, "JTC: goal velocity tolerance [m/s, rad/s]; 0 = not "
                                                    "checked", 0.0, 1e6, read_only=True),
    "constraints.goal_time": Param(0.0, "JTC: time after the last point within which the goal must be met [s]; 0 = "
                                   "not checked", 0.0, 1e6, read_only=True),
    # hardware model -------------------------------------------------------------------------------------
    "hardware": Param("ideal", "hardware model: 'ideal' (state = command), 'lag' (first-order servo) or 'mock' "
                      "(velocity state reads 0)", read_only=True),
    "hardware_time_constant_ms": Param(10.0, "time constant of the 'lag' servo [ms]", 0.001, 1e6, read_only=True),
    "position_noise": Param(0.0, "standard deviation of the position reading's noise [m, rad]", 0.0, 1.0,
                            read_only=True),
    "velocity_noise": Param(0.0, "standard deviation of the velocity reading's noise [m/s, rad/s]", 0.0, 10.0,
                            read_only=True),
    "noise_seed": Param(0, "seed of the noise's numpy Generator", 0, 2**31 - 1, read_only=True),
    # this node ------------------------------------------------------------------------------------------
    "frame_id": Param("prrr_base", "frame of the pose and marker outputs"),
    "max_waypoints": Param(25_000, "longest accepted trajectory [points]; refused before the JTC sees it", 2,
                           10_000_000),
    "robot_id": Param("", "this robot's name in diagnostics (hardware_id); '' = the namespace, or 'prrr'",
                      read_only=True),
    "clock_offset_ms": Param(0.0, "test knob: the controller's clock is ROS time + this [ms]", -1e6, 1e6),
    "receipt_delay_ms": Param(0.0, "test knob: a trajectory reaches the JTC this long after it arrived [ms]; 0 = "
                              "off", 0.0, 1e5),
}


def constraint_parameters(joints) -> dict[str, Param]:
    """``constraints.<joint>.trajectory`` and ``.goal`` of every joint (JTC's per-joint position tolerances)."""
    out = {}
    for j in joints:
        out[f"constraints.{j}.trajectory"] = Param(0.0, f"JTC: path tolerance of {j} [m, rad]; 0 = not checked",
                                                   0.0, 1e6, read_only=True)
        out[f"constraints.{j}.goal"] = Param(0.0, f"JTC: goal tolerance of {j} [m, rad]; 0 = not checked", 0.0,
                                             1e6, read_only=True)
    return out


def with_joints(table: dict[str, Param], joint_names) -> dict[str, Param]:
    """``table`` with robot.yaml's joint names as the default of ``joints``."""
    return {**table, "joints": replace(table["joints"], default=list(joint_names))}


@dataclass(frozen=True)
class ControllerSettings:
    """What the node builds from its parameters: the JTC's, the hardware's, and the node's own."""

    jtc: JtcParams
    hardware: HardwareConfig
    noise_seed: int
    order: np.ndarray          # (6,) index of each robot.yaml joint in ``jtc.joints``


def _strings(name: str, value) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{name} must be a list of strings, got {value!r}")
    return tuple(value)


def joint_list(value) -> tuple[str, ...]:
    """The ``joints`` parameter as names (ValueError if it is not a list of strings)."""
    return _strings("joints", value)


def controller_settings(values: dict, robot_joints) -> ControllerSettings:
    """Check the parameter ``values`` (by name, including the constraints) and build the settings.

    Raises
    ------
    ValueError
        One line naming the parameter and what it accepts.
    """
    joints = joint_list(values["joints"])
    if sorted(joints) != sorted(robot_joints) or len(set(joints)) != len(joints):
        raise ValueError(f"joints must be robot.yaml's joint names {list(robot_joints)} in any order, got "
                         f"{list(joints)}")
    command = _strings("command_interfaces", values["command_interfaces"])
    state = _strings("state_interfaces", values["state_interfaces"])
    if command not in (("position",), ("position", "velocity"), ("position", "velocity", "acceleration")):
        raise ValueError(f"command_interfaces must be ['position'], ['position', 'velocity'] or ['position', "
                         f"'velocity', 'acceleration'] (no PID is modelled), got {list(command)}")
    if state not in (("position",), ("position", "velocity")):
        raise ValueError(f"state_interfaces must be ['position'] or ['position', 'velocity'], got {list(state)}")
    if values["interpolation_method"] not in ("splines", "none"):
        raise ValueError(f"interpolation_method must be 'splines' or 'none', got {values['interpolation_method']!r}")
    if values["hardware"] not in MODELS:
        raise ValueError(f"hardware must be one of {list(MODELS)}, got {values['hardware']!r}")
    per_joint = {j: JointConstraints(values[f"constraints.{j}.trajectory"], values[f"constraints.{j}.goal"])
                 for j in joints}
    constraints = Constraints(values["constraints.stopped_velocity_tolerance"], values["constraints.goal_time"],
                              per_joint)
    jtc = JtcParams(joints=joints, command_interfaces=command, state_interfaces=state,
                    update_rate=int(values["update_rate"]),
                    allow_partial_joints_goal=values["allow_partial_joints_goal"],
                    open_loop_control=values["open_loop_control"],
                    interpolate_from_desired_state=values["interpolate_from_desired_state"],
                    interpolation_method=values["interpolation_method"],
                    allow_nonzero_velocity_at_trajectory_end=values["allow_nonzero_velocity_at_trajectory_end"],
                    cmd_timeout=values["cmd_timeout"], constraints=constraints)
    hardware = HardwareConfig(values["hardware"], values["hardware_time_constant_ms"] * 1e-3, state,
                              values["position_noise"], values["velocity_noise"])
    order = np.array([joints.index(j) for j in robot_joints])
    return ControllerSettings(jtc, hardware, int(values["noise_seed"]), order)
