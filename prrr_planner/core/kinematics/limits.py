"""Velocity, acceleration and jerk limits of the six actuated joints, named as ros2_control's joint_limits.

The mapping sits under ``joint_limits:`` in robot.yaml, one entry per joint of
``RobotConfig.joint_names``::

    joint_limits:
      prismatic_1: {has_velocity_limits: true, max_velocity: 0.25,      # m/s
                    has_acceleration_limits: true, max_acceleration: 1.0,  # m/s^2
                    has_jerk_limits: true, max_jerk: 10.0}                 # m/s^3
      revolute_1: {...}                                                  # rad/s, rad/s^2, rad/s^3

What an engineer commissioning a drive expects: a joint that has no velocity or no acceleration
limit does not move. So both must be given for every joint, or switched off explicitly with
``has_velocity_limits: false`` / ``has_acceleration_limits: false``. Jerk limits are optional
(absent = no jerk limit), as in ros2_control. A ``max_*`` without its ``has_*`` flag counts as
``has_*: true`` (ros2_control would silently ignore it; applying it is the safe reading).
Position limits are not here: they are the strokes and ``revolute_limits`` of robot.yaml.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

KINDS = ("velocity", "acceleration", "jerk")
REQUIRED = ("velocity", "acceleration")     # no limit given -> no motion, unless has_*: false
KEYS = tuple(k for kind in KINDS for k in (f"has_{kind}_limits", f"max_{kind}"))
JOINT_NAMES = ("prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3")


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Validated limits of the joints in ``joint_names`` order; read-only arrays.

    Attributes
    ----------
    joint_names : (6,) names, the order of ``RobotConfig.joint_names`` (prismatic_1..3, revolute_1..3).
    has_velocity_limits, has_acceleration_limits, has_jerk_limits : (6,) bool.
    max_velocity : (6,) m/s for the rails, rad/s for the revolute joints; inf where there is no limit.
    max_acceleration : (6,) m/s² and rad/s²; inf where there is no limit.
    max_jerk : (6,) m/s³ and rad/s³; inf where there is no limit.
    """

    joint_names: tuple[str, ...]
    has_velocity_limits: np.ndarray
    max_velocity: np.ndarray
    has_acceleration_limits: np.ndarray
    max_acceleration: np.ndarray
    has_jerk_limits: np.ndarray
    max_jerk: np.ndarray

    def to_mapping(self) -> dict:
        """The plain mapping :func:`parse_joint_limits` reads back (for a params file or a log)."""
        out = {}
        for j, name in enumerate(self.joint_names):
            entry = {}
            for kind in KINDS:
                has = bool(getattr(self, f"has_{kind}_limits")[j])
                entry[f"has_{kind}_limits"] = has
                if has:
                    entry[f"max_{kind}"] = float(getattr(self, f"max_{kind}")[j])
            out[name] = entry
        return out

    def describe(self) -> str:
        """One line per joint, for ``--help`` texts and start-up logs."""
        units = {True: ("m/s", "m/s^2", "m/s^3"), False: ("rad/s", "rad/s^2", "rad/s^3")}
        lines = []
        for j, name in enumerate(self.joint_names):
            u = units[name.startswith("prismatic")]
            parts = [f"{kind} {getattr(self, f'max_{kind}')[j]:g} {unit}"
                     if getattr(self, f"has_{kind}_limits")[j] else f"{kind} unlimited"
                     for kind, unit in zip(KINDS, u)]
            lines.append(f"{name}: " + ", ".join(parts))
        return "\n".join(lines)


def _nearest(word: str, known) -> str:
    close = difflib.get_close_matches(str(word), list(known), n=1, cutoff=0.0)
    return f"; did you mean {close[0]!r}?" if close else ""


def _flatten_overrides(overrides: Mapping) -> dict[tuple[str, str], object]:
    """{(joint, key): value} from nested {joint: {key: value}} or dotted 'joint_limits.joint.key' keys."""
    flat = {}
    for name, value in overrides.items():
        if isinstance(value, Mapping):
            for key, v in value.items():
                flat[(str(name), str(key))] = v
            continue
        parts = str(name).split(".")
        if parts[0] == "joint_limits":
            parts = parts[1:]
        flat[(".".join(parts[:-1]), parts[-1])] = value
    return flat


def merged_entries(data, joint_names, overrides=None) -> tuple[dict[str, dict], list[str]]:
    """The per-joint entries of ``data`` with ``overrides`` applied, and the problems found on the way."""
    problems: list[str] = []
    entries: dict[str, dict] = {name: {} for name in joint_names}
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        return entries, [f"joint_limits: must be a mapping of joint name -> limits; got {data!r}"]
    flat = [((str(n), str(k)), v) for n, e in data.items() for k, v in (e.items() if isinstance(e, Mapping) else ())]
    for name, entry in data.items():
        if str(name) not in entries:
            problems.append(f"joint_limits.{name}: unknown joint{_nearest(name, joint_names)} "
                            f"(joints: {', '.join(joint_names)})")
        elif not isinstance(entry, Mapping):
            problems.append(f"joint_limits.{name}: must be a mapping (has_velocity_limits, max_velocity, ...); "
                            f"got {entry!r}")
    where = {key: "joint_limits" for key, _ in flat}
    if overrides:
        over = list(_flatten_overrides(overrides).items())
        flat += over
        where.update({key: "override joint_limits" for key, _ in over})
    for (name, key), value in flat:
        w = f"{where[(name, key)]}.{name}"
        if name not in entries:
            if where[(name, key)] != "joint_limits":       # unknown joints of data are reported above
                problems.append(f"{w}: unknown joint{_nearest(name, joint_names)} "
                                f"(joints: {', '.join(joint_names)})")
        elif key not in KEYS:
            problems.append(f"{w}.{key}: unknown key{_nearest(key, KEYS)}")
        else:
            entries[name][key] = value
    return entries, problems


def _read_kind(entry: dict, name: str, kind: str, problems: list[str]) -> tuple[bool, float]:
    """(has, max) of one kind of limit of one joint; appends one line per problem."""
    flag, key = f"has_{kind}_limits", f"max_{kind}"
    w = f"joint_limits.{name}"
    has = entry.get(flag)
    if has is None:
        has = key in entry
        if not has and kind in REQUIRED:
            problems.append(f"{w}: no {kind} limit; give {flag}: true and {key}, or {flag}: false to let "
                            "this joint move without one")
            return False, np.inf
    elif not isinstance(has, (bool, np.bool_)):
        problems.append(f"{w}.{flag}: must be true or false; got {has!r}")
        return False, np.inf
    if not has:
        return False, np.inf
    if key not in entry:
        problems.append(f"{w}.{key}: missing while {flag} is true; give a positive number or set {flag}: false")
        return True, np.nan
    value = entry[key]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        problems.append(f"{w}.{key}: must be a number; got {value!r}")
        return True, np.nan
    if not np.isfinite(value) or value <= 0:
        problems.append(f"{w}.{key}: must be a finite number > 0; got {value!r}")
        return True, np.nan
    return True, float(value)


def parse_joint_limits(data, joint_names=JOINT_NAMES, overrides=None) -> JointLimits:
    """Validate the ``joint_limits:`` mapping of robot.yaml, with an optional override mapping on top.

    Parameters
    ----------
    data : mapping joint name -> {has_velocity_limits, max_velocity, has_acceleration_limits,
        max_acceleration, has_jerk_limits, max_jerk} (the ``joint_limits:`` value), or None (no limits).
    joint_names : the six joints in the order of the arrays (``RobotConfig.joint_names``).
    overrides : mapping from a params file, nested the same way ({joint: {key: value}}) or flat with
        dotted keys ('joint_limits.revolute_1.max_velocity' or 'revolute_1.max_velocity'); each value
        replaces the one of ``data`` before validation.

    Raises
    ------
    ValueError
        listing every problem, one line each: a missing limit, a non-numeric, non-positive or
        non-finite value, a non-boolean flag, an unknown joint or key (with the nearest known name).
    """
    joint_names = tuple(joint_names)
    entries, problems = merged_entries(data, joint_names, overrides)
    arrays = {f"{p}_{kind}": [] for kind in KINDS for p in ("has", "max")}
    for name in joint_names:
        for kind in KINDS:
            has, value = _read_kind(entries[name], name, kind, problems)
            arrays[f"has_{kind}"].append(has)
            arrays[f"max_{kind}"].append(value)
    if problems:
        raise ValueError(f"{len(problems)} bad joint limit(s):\n  " + "\n  ".join(problems))
    fields = {}
    for kind in KINDS:
        has = np.array(arrays[f"has_{kind}"], dtype=bool)
        top = np.array(arrays[f"max_{kind}"], dtype=np.float64)
        has.setflags(write=False)
        top.setflags(write=False)
        fields[f"has_{kind}_limits"], fields[f"max_{kind}"] = has, top
    return JointLimits(joint_names=joint_names, **fields)
