"""Joint limits (core/kinematics/limits.py): ros2_control names, overrides, one clear line per bad value."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from prrr_planner.core.kinematics.limits import JOINT_NAMES, parse_joint_limits

ENTRY = {"has_velocity_limits": True, "max_velocity": 0.25, "has_acceleration_limits": True,
         "max_acceleration": 1.0, "has_jerk_limits": True, "max_jerk": 10.0}
BASE = {name: dict(ENTRY) for name in JOINT_NAMES}


def edited(**entries):
    data = copy.deepcopy(BASE)
    for name, entry in entries.items():
        if entry is None:
            del data[name]
        else:
            data[name] = entry
    return data


def test_arrays_in_joint_order_read_only_and_round_trip():
    data = edited(revolute_2={**ENTRY, "max_velocity": 2.0, "has_jerk_limits": False})
    lim = parse_joint_limits(data)
    assert lim.joint_names == JOINT_NAMES
    np.testing.assert_array_equal(lim.max_velocity, [0.25, 0.25, 0.25, 0.25, 2.0, 0.25])
    assert not lim.has_jerk_limits[4] and np.isinf(lim.max_jerk[4])
    with pytest.raises(ValueError):
        lim.max_velocity[0] = 1.0
    again = parse_joint_limits(lim.to_mapping())
    for field in ("max_velocity", "max_acceleration", "max_jerk", "has_jerk_limits"):
        np.testing.assert_array_equal(getattr(again, field), getattr(lim, field))
    assert "revolute_2: velocity 2 rad/s" in lim.describe() and "jerk unlimited" in lim.describe()


def test_overrides_nested_or_dotted_replace_values():
    lim = parse_joint_limits(BASE, overrides={"joint_limits.revolute_1.max_velocity": 3.0,
                                              "prismatic_2.max_acceleration": 0.5,
                                              "revolute_3": {"has_jerk_limits": False}})
    assert lim.max_velocity[3] == 3.0 and lim.max_acceleration[1] == 0.5 and not lim.has_jerk_limits[5]


def test_no_limit_means_no_motion_unless_switched_off_explicitly():
    missing = edited(prismatic_1=None)
    with pytest.raises(ValueError, match="prismatic_1: no velocity limit") as err:
        parse_joint_limits(missing)
    assert "prismatic_1: no acceleration limit" in str(err.value)
    off = edited(prismatic_1={"has_velocity_limits": False, "has_acceleration_limits": False})
    lim = parse_joint_limits(off)
    assert np.isinf(lim.max_velocity[0]) and not lim.has_acceleration_limits[0]
    assert not lim.has_jerk_limits[0]                    # jerk is optional, as in ros2_control
    implied = parse_joint_limits(edited(prismatic_1={"max_velocity": 0.1, "max_acceleration": 0.2}))
    assert lim.has_velocity_limits[1] and implied.has_velocity_limits[0] and implied.max_velocity[0] == 0.1


def test_every_bad_value_gets_its_own_line():
    data = edited(prismatic_1={**ENTRY, "max_velocity": -1.0},
                  prismatic_2={**ENTRY, "max_acceleration": "fast"},
                  prismatic_3={**ENTRY, "has_jerk_limits": "yes"},
                  revolute_1={**ENTRY, "max_jerk": True},
                  revolute_2={**ENTRY, "max_velocity": float("inf")},
                  revolute_3={"has_velocity_limits": True, "max_velocty": 1.0, "has_acceleration_limits": False})
    data["revolut_3"] = dict(ENTRY)
    with pytest.raises(ValueError) as err:
        parse_joint_limits(data, overrides={"revolute_1.max_acceleration": 0})
    lines = str(err.value).splitlines()[1:]
    expected = ["prismatic_1.max_velocity: must be a finite number > 0; got -1.0",
                "prismatic_2.max_acceleration: must be a number; got 'fast'",
                "prismatic_3.has_jerk_limits: must be true or false; got 'yes'",
                "revolute_1.max_jerk: must be a number; got True",
                "revolute_1.max_acceleration: must be a finite number > 0; got 0",
                "revolute_2.max_velocity: must be a finite number > 0; got inf",
                "revolute_3.max_velocty: unknown key; did you mean 'max_velocity'?",
                "revolute_3.max_velocity: missing while has_velocity_limits is true",
                "revolut_3: unknown joint; did you mean 'revolute_3'?"]
    for text in expected:
        assert sum(text in line for line in lines) == 1, (text, lines)
    assert len(lines) == len(expected)
    assert str(err.value).startswith(f"{len(expected)} bad joint limit(s):")


def test_unknown_override_joint_is_named_with_the_nearest():
    with pytest.raises(ValueError, match="override joint_limits.prismatic_4: unknown joint; did you mean"):
        parse_joint_limits(BASE, overrides={"prismatic_4.max_velocity": 1.0})


@pytest.mark.parametrize("data", [[1, 2], "fast", 3.0])
def test_not_a_mapping(data):
    with pytest.raises(ValueError, match="joint_limits: must be a mapping"):
        parse_joint_limits(data)


def test_no_mapping_at_all_refuses_every_joint():
    with pytest.raises(ValueError, match="12 bad joint limit"):
        parse_joint_limits(None)
