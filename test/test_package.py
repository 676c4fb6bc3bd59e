"""The package installs what ROS tools need.

The ament marker, package.xml, config, maps and launch files, and one executable per tool.
"""

from __future__ import annotations

import ast
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


def console_scripts() -> dict[str, str]:
    """setup.py's console_scripts as {name: 'module:function'}, read from its source."""
    for node in ast.walk(ast.parse((ROOT / "setup.py").read_text())):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    return dict((part.strip() for part in entry.split("=")) for entry in ast.literal_eval(value))
    raise AssertionError("setup.py has no console_scripts")


def installed_prefix() -> Path | None:
    """The ament prefix prrr_planner is installed in (colcon build/test put it on AMENT_PREFIX_PATH)."""
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p and (Path(p) / "share" / "prrr_planner" / "package.xml").exists():
            return Path(p)
    return None


@pytest.mark.package
def test_package_xml_declares_runtime_dependencies():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "prrr_planner"
    deps = {e.text for e in root.findall("exec_depend")}
    for dep in ("rclpy", "nav_msgs", "geometry_msgs", "sensor_msgs", "trajectory_msgs",
                "diagnostic_msgs", "visualization_msgs", "python3-numpy", "python3-scipy", "python3-yaml",
                "python3-psutil", "launch", "launch_ros"):
        assert dep in deps, dep
    assert root.find("export/build_type").text == "ament_python"


def install_requires() -> list[str]:
    """setup.py's install_requires, read from its source."""
    for node in ast.walk(ast.parse((ROOT / "setup.py").read_text())):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no install_requires")


@pytest.mark.package
def test_runtime_dependencies_agree_in_every_list():
    """Each library setup.py requires is in requirements.txt (pip) and package.xml (its rosdep key)."""
    pip_names = {re.split(r"[<>=\[ ]", line.strip(), maxsplit=1)[0].lower()
                 for line in (ROOT / "requirements.txt").read_text().splitlines() if line.strip()[:1].isalpha()}
    rosdep = {e.text for e in ET.parse(ROOT / "package.xml").getroot().findall("exec_depend")}
    rosdep_key = {"pyyaml": "python3-yaml"}
    for name in (n.lower() for n in install_requires() if n != "setuptools"):
        assert name in pip_names, f"{name} is not in requirements.txt"
        assert rosdep_key.get(name, f"python3-{name}") in rosdep, f"{name} has no exec_depend in package.xml"
    assert "psutil" in pip_names


@pytest.mark.package
def test_installed_share_directory_when_built_with_colcon():
    """Under colcon, the installed share/ holds what setup.py's data_files promise."""
    prefix = installed_prefix()
    if prefix is None:
        pytest.skip("prrr_planner is not installed in an ament prefix (run under colcon test)")
    share = prefix / "share" / "prrr_planner"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "prrr_planner").exists()
    for name in ("robot.yaml", "planner.yaml", "prrr.rviz"):
        assert (share / "config" / name).read_text() == (ROOT / "config" / name).read_text(), name
    for launch_file in (ROOT / "launch").glob("*.launch.py"):
        assert (share / "launch" / launch_file.name).is_file(), launch_file.name
    lib = prefix / "lib" / "prrr_planner"
    assert lib.is_dir() and any(lib.iterdir()), "ros2 run looks for executables in lib/prrr_planner"


@pytest.mark.package
def test_one_executable_name_per_tool():
    """``ros2 pkg executables prrr_planner`` lists each tool once, under its ROS-style name."""
    scripts = console_scripts()
    targets = list(scripts.values())
    assert len(set(targets)) == len(targets), f"a tool under two names: {scripts}"
    assert all(name.isidentifier() for name in scripts), f"ROS-style names (no dashes): {sorted(scripts)}"
    assert {"planner_node", "controller_node", "demo", "build_map", "plot_map", "bench"} <= set(scripts)
    prefix = installed_prefix()
    if prefix is not None:    # under colcon: lib/prrr_planner holds exactly these (stale ones would list too)
        assert sorted(p.name for p in (prefix / "lib" / "prrr_planner").iterdir()) == sorted(scripts)


@pytest.mark.package
def test_params_file_applies_under_any_namespace():
    """config/planner.yaml is keyed /**/<node>, not <node> (which matches only the node at the root)."""
    params = yaml.safe_load((ROOT / "config" / "planner.yaml").read_text())
    assert set(params) == {"/**/prrr_planner", "/**/prrr_controller"}
    for node, section in params.items():
        assert set(section) == {"ros__parameters"}, node
        assert section["ros__parameters"]["robot_id"] == "", node


@pytest.mark.package
def test_rviz_config_shows_the_planner_and_the_live_robot():
    """config/prrr.rviz is rviz2 YAML: fixed frame prrr_base, the planner's and the controller's markers."""
    rviz = yaml.safe_load((ROOT / "config" / "prrr.rviz").read_text())
    manager = rviz["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "prrr_base"
    markers = {d["Topic"]["Value"]: d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/MarkerArray"}
    assert set(markers) == {"/prrr_planner/markers", "/prrr_controller/robot_markers"}
    assert all(d["Enabled"] for d in markers.values())
    # The planner latches its markers (transient local): the display asks for them so a late RViz sees the plan.
    assert markers["/prrr_planner/markers"]["Topic"]["Durability Policy"] == "Transient Local"
    assert all(p["Class"].startswith("rviz_common/") for p in rviz["Panels"])


@pytest.mark.parametrize("module, section", [("planner_node", "/**/prrr_planner"),
                                             ("controller_node", "/**/prrr_controller")])
def test_planner_yaml_matches_the_declared_parameters(module, section):
    """config/planner.yaml holds every declared parameter with the same default, and nothing else."""
    pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")
    import importlib

    parameters = getattr(importlib.import_module(f"prrr_planner.nodes.{module}"), "PARAMETERS", None)
    assert parameters is not None, f"{module} has no PARAMETERS table"
    values = yaml.safe_load((ROOT / "config" / "planner.yaml").read_text())[section]["ros__parameters"]
    assert set(values) == set(parameters)
    for name, param in parameters.items():      # prrr_planner.nodes.common.Param
        assert values[name] == param.default and type(values[name]) is type(param.default), name
        assert param.description, name
