"""Start-up edges of both nodes, as processes: bad command lines and params files, unknown keys, duplicates.

Each refusal is one line and exit code 2, never a traceback (nodes/spin.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from prrr_planner.nodes.client import ros_environment  # noqa: E402


@pytest.fixture(scope="module")
def domain_id():
    value = os.environ.get("ROS_DOMAIN_ID") or str(int(time.time() * 1000) % 90 + 5)
    os.environ["ROS_DOMAIN_ID"] = value
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return int(value)


def start_up(module: str, args: list[str], domain_id: int, timeout: float = 120.0) -> tuple[int, str]:
    """Run a node that must refuse to start: its exit code and everything it printed."""
    proc = subprocess.run([sys.executable, "-m", f"prrr_planner.nodes.{module}", "--ros-args", *args],
                          env=ros_environment(domain_id), capture_output=True, text=True, timeout=timeout)
    return proc.returncode, (proc.stdout + proc.stderr).strip()


def assert_one_fatal_line(code: int, text: str, reason: str) -> None:
    assert code == 2, text
    assert "Traceback" not in text and reason in text, text
    assert len(text.splitlines()) == 1, text


PARAMS_FILES = {
    "a YAML list": ("- 1\n- 2\n", "holds a YAML list"),
    "no ros__parameters": ("/**/prrr_controller:\n  rate_hz: 5.0\n", "a value outside ros__parameters"),
    "an empty file": ("", "empty"),
    "ros__parameters not a mapping": ("/**/prrr_planner:\n  ros__parameters: [1]\n", "must map parameter names"),
}


@pytest.mark.parametrize("case", list(PARAMS_FILES))
@pytest.mark.parametrize("module", ["planner_node", "controller_node"])
def test_a_malformed_params_file_is_one_line_and_exit_2(case, module, tmp_path, domain_id):
    text, reason = PARAMS_FILES[case]
    path = tmp_path / "params.yaml"
    path.write_text(text)
    assert_one_fatal_line(*start_up(module, ["--params-file", str(path)], domain_id), reason)


COMMAND_LINES = {
    "-p without a value": (["-p", "swarm_size"], "give -p name:=value"),
    "--params-file without a path": (["--params-file"], "give --params-file <path>"),
    "a bad remap": (["-r", "foo:="], "give -r from:=to"),
    "a namespace that is no name": (["-r", "__ns:=bad-ns"], "remap rule"),
    "--log-level without a level": (["--log-level"], "No log level provided"),
}


@pytest.mark.parametrize("case", list(COMMAND_LINES))
def test_a_bad_command_line_is_one_line_and_exit_2(case, domain_id):
    args, reason = COMMAND_LINES[case]
    code, text = start_up("controller_node", args, domain_id)
    assert_one_fatal_line(code, text, "bad command line")
    assert reason in text, text
