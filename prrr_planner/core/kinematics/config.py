"""Loading and validating ``robot.yaml`` (Table I) into a frozen :class:`RobotConfig`.

Every error is a ValueError that names the offending field and says how to fix it, because
this file is edited by hand next to a real robot.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .limits import JointLimits, parse_joint_limits

WORKING_MODES = {"elbow_right": 1.0, "elbow_left": -1.0}


@dataclass(frozen=True, eq=False)
class RobotConfig:
    """Validated geometry of the 3(P)RRR; arrays are read-only, one row per chain.

    Attributes
    ----------
    base_joints : (3, 2) G_i⁰, m.          rail_angles : (3,) α_i, rad.
    rail_directions : (3, 2) u_i.          stroke_min, stroke_max : (3,) m.
    link1, link2 : (3,) l_i1, l_i2, m.     platform_joints : (3, 2) p_i in the platform frame, m.
    working_mode : 'elbow_right' or 'elbow_left'.   characteristic_length : L, m.
    redundancy : r.                        redundant_actuators : order in which actuators are freed.
    workspace : (2, 2) rows x, y of (min, max), m.  home_pose : (3,) x, y [m], φ [rad].
    prismatic_joints, revolute_joints : joint names.  base_frame : frame id of the base.
    revolute_limits : (min, max) of every θ_i, rad (θ is continuous, not wrapped).
    motion_limits : velocity, acceleration and jerk limits of every joint (robot.yaml ``joint_limits``,
        ros2_control's names), or None if the file gives none: then no motion is timed.
    """

    base_joints: np.ndarray
    rail_angles: np.ndarray
    stroke_min: np.ndarray
    stroke_max: np.ndarray
    link1: np.ndarray
    link2: np.ndarray
    platform_joints: np.ndarray
    working_mode: str
    characteristic_length: float
    redundancy: int
    redundant_actuators: tuple[int, ...]
    workspace: np.ndarray
    home_pose: np.ndarray
    prismatic_joints: tuple[str, ...]
    revolute_joints: tuple[str, ...]
    base_frame: str = "prrr_base"
    name: str = "3PRRR"
    revolute_limits: tuple[float, float] = (-2 * np.pi, 2 * np.pi)
    motion_limits: JointLimits | None = None

    @property
    def rail_directions(self) -> np.ndarray:
        return np.stack([np.cos(self.rail_angles), np.sin(self.rail_angles)], axis=-1)

    @property
    def mode_sign(self) -> float:
        return WORKING_MODES[self.working_mode]

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits (6,) of the joints in :attr:`joint_names` order, m and rad."""
        lo = np.concatenate([self.stroke_min, np.full(3, self.revolute_limits[0])])
        hi = np.concatenate([self.stroke_max, np.full(3, self.revolute_limits[1])])
        return lo, hi

    @property
    def free_actuators(self) -> tuple[int, ...]:
        return self.redundant_actuators[: self.redundancy]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All six actuated joints: the three rails, then the three revolute joints."""
        return self.prismatic_joints + self.revolute_joints

    def with_redundancy(self, r: int) -> RobotConfig:
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or not 0 <= r <= 3:
            raise ValueError(f"redundancy r must be an integer in 0..3; got {r!r}")
        if r > len(self.redundant_actuators):
            raise ValueError(f"redundancy r = {r} but redundant_actuators lists only "
                             f"{len(self.redundant_actuators)} actuators; list more of 1, 2, 3")
        return dataclasses.replace(self, redundancy=int(r))


def _field(data: dict, key: str, where: str):
    if not isinstance(data, dict) or key not in data:
        raise ValueError(f"{where}.{key}: missing; add it (see config/robot.yaml for the layout)")
    return data[key]


def _numbers(value, shape: tuple[int, ...], where: str, hint: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: must be numbers {hint}; got {value!r}") from None
    if arr.shape != shape:
        raise ValueError(f"{where}: must have shape {shape} {hint}; got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: must be finite numbers; got {value!r}")
    if any(isinstance(v, bool) for v in np.ravel(np.array(value, dtype=object))):
        raise ValueError(f"{where}: must be numbers, not true/false; got {value!r}")
    arr.setflags(write=False)
    return arr


def _positive(value: np.ndarray, where: str) -> None:
    if np.any(value <= 0):
        raise ValueError(f"{where}: lengths must be positive (> 0 m); got {value.tolist()}")


def _chain_columns(root: dict) -> dict[str, list]:
    """The three chains field by field, each a list of 3.

    Keys: g (base joint), a (rail angle), s (stroke), l (links), p (platform joint), pj and rj (joint names).
    """
    chains = _field(root, "chains", "robot")
    if not isinstance(chains, list) or len(chains) != 3:
        raise ValueError("robot.chains: must be a list of exactly 3 chains (one per leg)")
    cols: dict[str, list] = {k: [] for k in ("g", "a", "s", "l", "p", "pj", "rj")}
    for i, ch in enumerate(chains):
        w = f"robot.chains[{i}]"
        if not isinstance(ch, dict):
            raise ValueError(f"{w}: must be a mapping with base_joint, rail_angle_deg, stroke, ...")
        cols["g"].append(_numbers(_field(ch, "base_joint", w), (2,), f"{w}.base_joint", "[x, y] in m"))
        cols["a"].append(_numbers(_field(ch, "rail_angle_deg", w), (), f"{w}.rail_angle_deg", "in degrees"))
        stroke = _numbers(_field(ch, "stroke", w), (2,), f"{w}.stroke", "[min, max] in m")
        if stroke[0] > stroke[1]:
            raise ValueError(f"{w}.stroke: min {stroke[0]} > max {stroke[1]}; write [min, max]")
        cols["s"].append(stroke)
        links = _numbers(_field(ch, "link_lengths", w), (2,), f"{w}.link_lengths", "[l1, l2] in m")
        _positive(links, f"{w}.link_lengths")
        cols["l"].append(links)
        cols["p"].append(_numbers(_field(ch, "platform_joint", w), (2,), f"{w}.platform_joint",
                                  "[x, y] in the platform frame, m"))
        for key, col, default in (("prismatic_joint", "pj", f"prismatic_{i + 1}"),
                                  ("revolute_joint", "rj", f"revolute_{i + 1}")):
            name = ch.get(key, default)
            if not isinstance(name, str) or not name:
                raise ValueError(f"{w}.{key}: must be a non-empty joint name string; got {name!r}")
            cols[col].append(name)
    names = cols["pj"] + cols["rj"]
    if len(set(names)) != 6:
        raise ValueError(f"robot.chains: the six joint names must be distinct; got {names}")
    return cols


def _redundancy(root: dict) -> tuple[list, int]:
    """(redundant_actuators as written, 1-based; redundancy r)."""
    order = root.get("redundant_actuators", [1, 2, 3])
    if (not isinstance(order, list) or any(isinstance(k, bool) or k not in (1, 2, 3) for k in order)
            or len(set(order)) != len(order)):
        raise ValueError("robot.redundant_actuators: must list distinct actuator numbers from 1, 2, 3 "
                         f"(the order in which they are freed); got {order!r}")
    r = root.get("redundancy", len(order))
    if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r <= len(order):
        raise ValueError(f"robot.redundancy: must be an integer in 0..{len(order)} "
                         f"(at most the number of redundant_actuators); got {r!r}")
    return order, r


def _workspace(root: dict) -> tuple[np.ndarray, np.ndarray]:
    """(workspace box (2, 2) m, home pose (3,))."""
    ws = _field(root, "workspace", "robot")
    box = np.stack([_numbers(_field(ws, k, "robot.workspace"), (2,), f"robot.workspace.{k}",
                             "[min, max] in m") for k in ("x", "y")])
    if np.any(box[:, 0] >= box[:, 1]):
        raise ValueError(f"robot.workspace: each axis must be [min, max] with min < max; got {box.tolist()}")
    home = _numbers(root.get("home_pose", [float(box[0].mean()), float(box[1].mean()), 0.0]), (3,),
                    "robot.home_pose", "[x, y] in m and phi in rad")
    return box, home


def _motion_limits(root: dict, names: tuple[str, ...]) -> JointLimits | None:
    """The ``joint_limits`` of robot.yaml, or None where the file gives none."""
    if root.get("joint_limits") is None:
        return None
    try:
        return parse_joint_limits(root["joint_limits"], names)
    except ValueError as exc:
        raise ValueError(f"robot.joint_limits: {exc}") from None


def parse_robot_config(data) -> RobotConfig:
    """Validate the mapping under the top-level ``robot:`` key of robot.yaml."""
    root = _field(data, "robot", "robot.yaml") if isinstance(data, dict) else None
    if root is None:
        raise ValueError("robot.yaml: the file must be a mapping with a top-level 'robot:' key")
    if not isinstance(root, dict):
        raise ValueError("robot: must be a mapping of fields (working_mode, chains, ...)")
    cols = _chain_columns(root)
    mode = _field(root, "working_mode", "robot")
    if mode not in WORKING_MODES:
        raise ValueError(f"robot.working_mode: unknown mode {mode!r}; use one of {sorted(WORKING_MODES)}")
    length = float(_numbers(_field(root, "characteristic_length", "robot"), (),
                            "robot.characteristic_length", "in m"))
    _positive(np.array([length]), "robot.characteristic_length")

    order, r = _redundancy(root)
    box, home = _workspace(root)
    limits = _numbers(root.get("revolute_limits", [-2 * np.pi, 2 * np.pi]), (2,), "robot.revolute_limits",
                      "[min, max] in rad")
    if limits[0] >= limits[1]:
        raise ValueError(f"robot.revolute_limits: min must be < max; got {limits.tolist()}")
    frame = root.get("base_frame", "prrr_base")
    if not isinstance(frame, str) or not frame:
        raise ValueError(f"robot.base_frame: must be a non-empty frame id; got {frame!r}")

    def stacked(key: str) -> np.ndarray:
        arr = np.stack(cols[key]) if cols[key][0].ndim else np.array(cols[key])
        arr.setflags(write=False)
        return arr

    motion_limits = _motion_limits(root, tuple(cols["pj"] + cols["rj"]))
    strokes, links = stacked("s"), stacked("l")
    angles = np.deg2rad(stacked("a"))
    angles.setflags(write=False)
    return RobotConfig(
        base_joints=stacked("g"), rail_angles=angles,
        stroke_min=strokes[:, 0].copy(), stroke_max=strokes[:, 1].copy(),
        link1=links[:, 0].copy(), link2=links[:, 1].copy(), platform_joints=stacked("p"),
        working_mode=mode, characteristic_length=length, redundancy=r,
        redundant_actuators=tuple(k - 1 for k in order), workspace=box, home_pose=home,
        prismatic_joints=tuple(cols["pj"]), revolute_joints=tuple(cols["rj"]),
        base_frame=frame, name=str(root.get("name", "3PRRR")),
        revolute_limits=(float(limits[0]), float(limits[1])), motion_limits=motion_limits,
    )


def yaml_problem(exc: yaml.YAMLError) -> str:
    """A one-line description of a YAML error: what and where (line and column, 1-based)."""
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{what} at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else what


def load_robot_config(path) -> RobotConfig:
    """Read ``path`` with yaml.safe_load and validate it; errors name the file and the field."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"robot config {path}: cannot read ({exc.strerror}); "
                         "pass the path of a robot.yaml such as config/robot.yaml") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"robot config {path}: not valid YAML ({yaml_problem(exc)}); fix the file "
                         "(config/robot.yaml shows the layout)") from None
    try:
        return parse_robot_config(data)
    except ValueError as exc:
        raise ValueError(f"robot config {path}: {exc}") from None

