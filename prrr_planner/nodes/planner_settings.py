"""The planner node's parameters and the one frozen settings object they make.

Each row of :data:`PARAMETERS` names the settings field it sets and its unit scale (``*_ms`` -> s), so
:func:`settings_from` is the only place where parameter values become settings; the node holds a
:class:`PlannerNodeSettings` and swaps it whole when a parameter changes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from prrr_planner.core.execution.state_check import StateCheck
from prrr_planner.core.kinematics.limits import JOINT_NAMES, KINDS, JointLimits, parse_joint_limits
from prrr_planner.core.motion import MotionSettings
from prrr_planner.core.planner import PlannerSettings
from prrr_planner.nodes.common import Param, settings_fields

MS = 1e-3                     # ms -> s

PARAMETERS = {
    "robot_config": Param("", "robot.yaml path; '' = the shipped one", read_only=True, to="robot_config"),
    "map_file": Param("", "radius map .npz; '' = shipped map for the config's r", read_only=True, to="map_file"),
    "variant": Param("c/m", "u/s, c/s, u/m or c/m (unchanged/early-terminating fitness over all/optimization "
                            "points)", to="planner.variant"),
    "swarm_size": Param(40, "SPSO particles", 2, 1000, to="planner.swarm_size"),
    "max_evaluations": Param(50_000, "criterion evaluations (FEs) per plan", 1, 100_000_000,
                             to="planner.max_evaluations"),
    "time_budget_ms": Param(50.0, "optimizer wall-clock budget per plan [ms]", 1.0, 60_000.0,
                            to="planner.time_budget", scale=MS),
    "stagnation": Param(8, "stop after this many iterations without improvement; 0 = off", 0, 100_000,
                        to="planner.stagnation", zero_is_none=True),
    "stagnation_tolerance": Param(1e-2, "smallest improvement of F that counts for 'stagnation'", 0.0, 1.0,
                                  to="planner.stagnation_tol"),
    "seed": Param(0, "seed of the optimizer's random generator (same seed, same plan)", 0, 2**31 - 1,
                  to=("planner.seed", "motion.seed")),
    "cartesian_speed_mps": Param(0.1, "platform speed along the path [m/s]", 1e-3, 5.0, to="motion.cartesian_speed"),
    "reconfiguration_speed_mps": Param(0.05, "largest prismatic speed while reconfiguring [m/s]", 1e-3, 2.0,
                                       to="motion.reconfiguration_speed"),
    "min_dexterity": Param(0.05, "motions below this dexterity anywhere are refused [0..1]", 0.0, 1.0,
                           to="planner.min_dexterity"),
    "stroke_margin_m": Param(0.005, "the planned actuators q_r keep this far inside both ends of their strokes "
                                    "[m]", 0.0, 0.1, to="planner.stroke_margin"),
    "motion_substeps": Param(4, "samples of the continuous motion checked between waypoints", 1, 100,
                             to="motion.substeps"),
    "reconfiguration_budget_ms": Param(50.0, "time for the search of a safe reconfiguration when no straight "
                                             "line to the path start is safe [ms]", 1.0, 10_000.0,
                                       to="motion.reconfiguration_budget", scale=MS),
    "takeover_lead_ms": Param(100.0, "a new trajectory takes over this long after it is planned [ms]", 1.0,
                              10_000.0, to="takeover_lead", scale=MS),
    "max_state_age_s": Param(0.5, "joint states older than this are never used [s]", 0.01, 60.0,
                             to="max_state_age"),
    "state_tolerance": Param(1e-3, "joint states may differ this much from the commanded motion (noise, an offset "
                                   "at rest, a servo's steady error) [m, rad]", 1e-9, 1.0, to="state_tolerance"),
    "state_lag_ms": Param(20.0, "joint states may trail the commanded motion this long (a servo's time constant up "
                                "to about half of it, the broadcaster's cycle) [ms]", 0.0, 1_000.0, to="state_lag",
                          scale=MS),
    "max_clock_offset_ms": Param(20.0, "largest offset of the controller's clock (joint_states stamps) from the "
                                       "planner's; trajectories are stamped this far before they are sent [ms]",
                                 0.1, 1_000.0, to="max_clock_offset", scale=MS),
    "confirm_timeout_s": Param(3.0, "a path is ok once the joint states show its motion taken over; without that "
                                    "for this long after its take-over (or after a stall across it) it is an error [s]",
                               0.05, 60.0,
                               to="confirm_timeout"),
    "controller_name": Param("prrr_controller", "controller node name; trajectories go to "
                                                "<name>/joint_trajectory (relative)", read_only=True,
                             to="controller_name"),
    "frame_id": Param("prrr_base", "frame id paths must be given in", to="frame_id"),
    "max_poses": Param(10_000, "longest accepted path [poses]", 2, 1_000_000, to="planner.max_poses"),
    "max_path_length_m": Param(100.0, "longest accepted path [m]; bounds the planning work", 0.01, 1_000.0,
                               to="planner.max_path_length"),
    "robot_id": Param("", "this robot's name in diagnostics (hardware_id); '' = the namespace, or 'prrr'",
                      read_only=True, to="robot_id"),
}

def _limit_parameters() -> dict[str, Param]:
    """``joint_limits.<joint>.<key>`` for the six joints: unset = robot.yaml's ``joint_limits`` value."""
    out = {}
    for joint in JOINT_NAMES:
        unit = "m" if joint.startswith("prismatic") else "rad"
        for kind, power in zip(KINDS, ("/s", "/s^2", "/s^3")):
            out[f"joint_limits.{joint}.has_{kind}_limits"] = Param(
                None, f"true/false: {joint} has a {kind} limit; unset = robot.yaml's")
            out[f"joint_limits.{joint}.max_{kind}"] = Param(
                None, f"{kind} limit of {joint} [{unit}{power}], > 0; unset = robot.yaml's")
    return out


# Optional: unset unless a params file or a parameter change gives them, so config/planner.yaml (which
# holds every value of PARAMETERS) lists them only as commented examples.
LIMIT_PARAMETERS = _limit_parameters()
DECLARED = {**PARAMETERS, **LIMIT_PARAMETERS}
TOPICS = [("in", "~/path", "nav_msgs/Path"), ("out", "~/redundant_actuators", "sensor_msgs/JointState"),
          ("out", "<controller_name>/joint_trajectory", "trajectory_msgs/JointTrajectory"),
          ("out", "~/markers", "visualization_msgs/MarkerArray"),
          ("out", "/diagnostics", "diagnostic_msgs/DiagnosticArray"),
          ("in", "joint_states", "sensor_msgs/JointState"),
          ("in", "<controller_name>/end_effector_pose", "geometry_msgs/PoseStamped")]


@dataclass(frozen=True)
class PlannerNodeSettings:
    """Everything the planner node's parameters decide (units: s, m).

    Attributes
    ----------
    planner, motion : the core's settings of the plan and of the motion built from it.
    takeover_lead : s from the end of a plan to the take-over of its trajectory.
    max_state_age : s; older joint states are never used.
    state_tolerance, state_lag : joint states against the commanded motion (m, rad; s).
    max_clock_offset : s; the controller's clock against the planner's; also how far before its
        publication a trajectory is stamped.
    confirm_timeout : s after the take-over without joint states until a path is an error.
    frame_id, controller_name, robot_config, map_file, robot_id : as the parameters of the same names.
    """

    planner: PlannerSettings
    motion: MotionSettings
    takeover_lead: float
    max_state_age: float
    state_tolerance: float
    state_lag: float
    max_clock_offset: float
    confirm_timeout: float
    frame_id: str
    controller_name: str
    robot_config: str
    map_file: str
    robot_id: str

    def __post_init__(self):
        if not isinstance(self.frame_id, str) or not self.frame_id:
            raise ValueError("frame_id must be a non-empty frame name")

    @property
    def takeover_lead_ns(self) -> int:
        return round(self.takeover_lead * 1e9)

    @property
    def max_clock_offset_ns(self) -> int:
        return round(self.max_clock_offset * 1e9)

    @property
    def state_check(self) -> StateCheck:
        """The tracker's check of joint states against the commanded motion."""
        return StateCheck(self.state_tolerance, round(self.state_lag * 1e9))


def joint_limits_from(values: dict, robot_limits: JointLimits | None) -> JointLimits | None:
    """The joint limits: the robot's with the ``joint_limits.*`` parameters that are set on top; None if none is.

    ValueError (one line per problem, naming the parameter) when the result is not valid limits.
    """
    overrides = {name: values[name] for name in LIMIT_PARAMETERS if values.get(name) is not None}
    if not overrides:
        return None                              # the robot's own (MotionSettings.joint_limits = None)
    base = None if robot_limits is None else robot_limits.to_mapping()
    names = JOINT_NAMES if robot_limits is None else robot_limits.joint_names
    try:
        return parse_joint_limits(base, names, overrides=overrides)
    except ValueError as exc:                    # "N bad joint limit(s):\n  override joint_limits.x: ..."
        lines = str(exc).splitlines()[1:]
        raise ValueError("; ".join(line.strip().removeprefix("override ") for line in lines)) from None


def settings_from(values: dict, robot_limits: JointLimits | None = None) -> PlannerNodeSettings:
    """The settings of parameter ``values`` (by name) over the robot's joint limits ``robot_limits``.

    ValueError or TypeError when they are invalid.
    """
    groups = settings_fields(PARAMETERS, values)
    motion = MotionSettings(**groups.pop("motion"), joint_limits=joint_limits_from(values, robot_limits))
    return PlannerNodeSettings(planner=PlannerSettings(**groups.pop("planner")), motion=motion, **groups.pop(""))


def _field_names() -> dict[str, str]:
    """Settings field -> the parameter that sets it, where their names differ (for refusal texts)."""
    out = {}
    for name, p in PARAMETERS.items():
        for target in (p.to,) if isinstance(p.to, str) else p.to:
            field = target.rpartition(".")[2]
            if field != name:
                out[field] = name
    return out


FIELD_PARAMETERS = _field_names()


def in_parameter_names(reason: str) -> str:
    """A settings refusal worded with the parameters' names (``stagnation_tol`` -> ``stagnation_tolerance``)."""
    return re.sub(r"\b(" + "|".join(map(re.escape, FIELD_PARAMETERS)) + r")\b(?= must)",
                  lambda m: FIELD_PARAMETERS[m.group(1)], reason)


def check_values(values: dict, robot_limits: JointLimits | None = None) -> str:
    """'' if the parameter values make valid settings, else the reason (naming the parameters)."""
    try:
        settings_from(values, robot_limits)
    except (ValueError, TypeError) as exc:
        return in_parameter_names(str(exc))
    return ""
