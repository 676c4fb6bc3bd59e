"""robot.yaml validation: every kind of bad field gives a ValueError naming field and fix."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from conftest import ROBOT_YAML

from prrr_planner.core.kinematics.robot import Robot

BASE = yaml.safe_load(ROBOT_YAML.read_text())


def test_shipped_config_is_table_one(robot):
    cfg = robot.config
    np.testing.assert_allclose(cfg.base_joints, [[0.6, 1.08], [0.0, 0.0], [1.2, 0.0]])
    np.testing.assert_allclose(np.rad2deg(cfg.rail_angles), [0.0, 90.0, 90.0])
    np.testing.assert_allclose(cfg.stroke_min, [-0.5, -0.2, -0.2])
    np.testing.assert_allclose(cfg.stroke_max, [0.5, 0.8, 0.8])
    np.testing.assert_allclose(cfg.link1, 0.6)
    np.testing.assert_allclose(cfg.link2, 0.6)
    s3 = np.sqrt(3.0)
    np.testing.assert_allclose(cfg.platform_joints, [[0, 0.2 / s3], [-0.1, -0.1 / s3], [0.1, -0.1 / s3]],
                               rtol=0, atol=1e-15)
    assert cfg.working_mode == "elbow_right"
    assert cfg.characteristic_length == pytest.approx(0.2 / s3, abs=1e-15)
    # The characteristic length is the platform circumradius.
    assert np.allclose(np.hypot(*cfg.platform_joints.T), cfg.characteristic_length)
    assert robot.redundancy == 3 and robot.free_actuators == (0, 1, 2)
    assert cfg.joint_names == ("prismatic_1", "prismatic_2", "prismatic_3",
                               "revolute_1", "revolute_2", "revolute_3")


def edited(tmp_path, edit):
    data = copy.deepcopy(BASE)
    edit(data["robot"])
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def chain0(key, value):
    def edit(root):
        root["chains"][0][key] = value
    return edit


def drop(key):
    def edit(root):
        del root[key]
    return edit


def set_root(key, value):
    def edit(root):
        root[key] = value
    return edit


@pytest.mark.parametrize("edit, match", [
    (drop("working_mode"), r"robot\.working_mode: missing; add it"),
    (drop("chains"), r"robot\.chains: missing"),
    (lambda r: r["chains"][1].pop("stroke"), r"robot\.chains\[1\]\.stroke: missing"),
    (chain0("link_lengths", [0.6, 0.0]), r"chains\[0\]\.link_lengths: lengths must be positive"),
    (chain0("link_lengths", [-0.6, 0.6]), r"lengths must be positive"),
    (set_root("characteristic_length", -1.0), r"characteristic_length: lengths must be positive"),
    (chain0("stroke", [0.5, -0.5]), r"chains\[0\]\.stroke: min 0\.5 > max -0\.5; write \[min, max\]"),
    (set_root("working_mode", "elbow_up"), r"unknown mode 'elbow_up'; use one of"),
    (chain0("base_joint", [0.6, 1.08, 0.0]), r"chains\[0\]\.base_joint: must have shape \(2,\)"),
    (chain0("platform_joint", "origin"), r"platform_joint: must (be numbers|have shape)"),
    (lambda r: r["chains"].pop(), r"exactly 3 chains"),
    (chain0("rail_angle_deg", float("nan")), r"rail_angle_deg: must be finite"),
    (chain0("base_joint", [float("inf"), 0.0]), r"base_joint: must be finite"),
    (set_root("redundancy", 5), r"robot\.redundancy: must be an integer in 0\.\.3"),
    (set_root("redundant_actuators", [1, 1]), r"redundant_actuators: must list distinct"),
    (set_root("workspace", {"x": [1.0, 0.0], "y": [0.0, 1.0]}), r"workspace: each axis must be"),
    (chain0("prismatic_joint", "prismatic_2"), r"six joint names must be distinct"),
    (chain0("link_lengths", [True, 0.6]), r"not true/false"),
])
def test_bad_field_is_named(tmp_path, edit, match):
    with pytest.raises(ValueError, match=match) as info:
        Robot.from_yaml(edited(tmp_path, edit))
    assert "robot.yaml" in str(info.value)       # the message names the file


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        Robot.from_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed")
    with pytest.raises(ValueError, match="not valid YAML"):
        Robot.from_yaml(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="top-level 'robot:' key"):
        Robot.from_yaml(bad)
    # safe_load refuses Python object tags rather than constructing them.
    bad.write_text("robot: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        Robot.from_yaml(bad)


def test_redundancy_and_order_from_config(tmp_path):
    path = edited(tmp_path, lambda r: r.update(redundancy=2, redundant_actuators=[3, 1]))
    robot = Robot.from_yaml(path)
    assert robot.free_actuators == (2, 0)
    assert robot.lambdas_from_q([0.1, 0.2]).tolist() == [0.2, 0.0, 0.1]
    assert robot.stroke_bounds().tolist() == [[-0.2, 0.8], [-0.5, 0.5]]
