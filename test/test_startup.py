"""Start-up edges of both nodes, as processes: bad command lines and params files, unknown keys, duplicates.

Each refusal is one line and exit code 2, never a traceback (nodes/spin.py).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROBOT_YAML

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from prrr_planner.nodes.client import ros_environment  # noqa: E402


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
    "no ros__parameters": ("/**/prrr_controller:\n  update_rate: 5\n", "a value outside ros__parameters"),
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


def test_help_prints_readable_ranges():
    proc = subprocess.run([sys.executable, "-m", "prrr_planner.nodes.planner_node", "--help"],
                          env=ros_environment(99), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "e+0" not in proc.stdout and "seed = 0 [0 .. no limit]" in proc.stdout, proc.stdout
    assert "swarm_size = 40 [2 .. 1000]" in proc.stdout and "max_evaluations = 50000 [1 .. 100000000]" in proc.stdout
    from prrr_planner.nodes.planner_settings import DECLARED as PARAMETERS
    listed = {line.split(" = ")[0].strip() for line in proc.stdout.splitlines() if " = " in line}
    assert set(PARAMETERS) <= listed, set(PARAMETERS) - listed


def test_refusals_name_the_parameter_not_the_settings_class():
    from prrr_planner.nodes.planner_settings import PARAMETERS, check_values
    values = {name: p.default for name, p in PARAMETERS.items()}
    assert check_values(values) == ""
    reason = check_values({**values, "cartesian_speed_mps": 0.0})
    assert reason.startswith("cartesian_speed_mps must be"), reason
    reason = check_values({**values, "variant": "z/z"})
    assert reason.startswith("variant must be one of") and "Settings" not in reason, reason


def _start(module: str, args: list[str], domain_id: int, log, **env) -> subprocess.Popen:
    """The node as ros2 run and the tools start it (nodes/start.py)."""
    return subprocess.Popen([sys.executable, "-m", "prrr_planner.nodes.start", module, "--ros-args", *args],
                            env={**ros_environment(domain_id), **env}, stdout=log, stderr=subprocess.STDOUT)


def _wait_for(path, words: list[str], proc: subprocess.Popen, timeout: float = 90.0) -> str:
    """The log at ``path`` once it holds every one of ``words`` (fails if the process ends first)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = path.read_text()
        if all(w in text for w in words):
            return text
        assert proc.poll() is None, f"exit {proc.returncode}:\n{text}"
        time.sleep(0.2)
    raise AssertionError(f"no {words} in {timeout} s:\n{path.read_text()}")


def _stop(proc: subprocess.Popen) -> int:
    proc.terminate()
    try:
        return proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(10)


@contextlib.contextmanager
def _started(module: str, args: list[str], domain_id: int, log_path, **env):
    """The node started (:func:`_start`) with its output in ``log_path``; stopped on leaving if still running."""
    with log_path.open("w") as log:
        proc = _start(module, args, domain_id, log, **env)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            _stop(proc)


def _interrupt(proc: subprocess.Popen, sig: int, again_after: float | None, timeout: float) -> int:
    """Send ``sig``, again ``again_after`` s later (as ros2 launch and the terminal both do), then the exit code."""
    proc.send_signal(sig)
    if again_after is not None:
        time.sleep(again_after)
        proc.send_signal(sig)
    return proc.wait(timeout)


def test_an_unknown_key_is_reported_once_with_the_nearest_name(tmp_path, domain_id):
    params = tmp_path / "params.yaml"
    params.write_text("/**/prrr_controller:\n  ros__parameters:\n    update_ratee: 50\n    max_waypoints: 500\n")
    log_path = tmp_path / "controller.log"
    with log_path.open("w") as log:
        proc = _start("controller_node", ["-r", "__ns:=/unknown", "--params-file", str(params)], domain_id, log)
    try:
        text = _wait_for(log_path, ["ready"], proc)
        time.sleep(1.5)                     # the 1 Hz status must not repeat the warning
        text = log_path.read_text()
        warnings = [line for line in text.splitlines() if "unknown parameter" in line]
        assert len(warnings) == 1 and "WARN" in warnings[0], text
        assert "'update_ratee' (did you mean 'update_rate'?)" in warnings[0], text
        assert "max_waypoints" not in warnings[0], text
        assert proc.poll() is None, text
    finally:
        assert _stop(proc) == 0, log_path.read_text()


@pytest.mark.parametrize("module", ["planner_node", "controller_node"])
def test_a_second_ctrl_c_while_stopping_ends_cleanly(module, tmp_path, domain_id):
    """Ctrl-C under ros2 launch reaches a node twice (terminal and launch): exit 0, no traceback, every time."""
    for delay in (0.002, 0.005, 0.02):         # the second one lands in the stop (killed by it: -2, traceback)
        log_path = tmp_path / f"{module}{delay}.log"
        with _started(module, ["-r", "__ns:=/sigint"], domain_id, log_path) as proc:
            _wait_for(log_path, ["ready"], proc, timeout=240.0)
            code = _interrupt(proc, signal.SIGINT, delay, timeout=20)
        text = log_path.read_text()
        assert code == 0 and "Traceback" not in text, (delay, code, text)


@pytest.mark.parametrize("module", ["planner_node", "controller_node"])
def test_a_ctrl_c_while_the_modules_import_ends_cleanly(module, tmp_path, domain_id):
    """The executables' entry (nodes/start.py): a Ctrl-C in the first ~2 s (numpy, rclpy, numba importing).

    Twice, as under ros2 launch (terminal and launch); exit 0 and no traceback (before: a KeyboardInterrupt
    traceback from the middle of an import, exit -2).
    """
    for after in (0.3, 0.8, 1.3):
        log_path = tmp_path / f"{module}{after}.log"
        with _started(module, ["-r", "__ns:=/importing"], domain_id, log_path) as proc:
            time.sleep(after)
            assert proc.poll() is None, log_path.read_text()
            code = _interrupt(proc, signal.SIGINT, 0.005, timeout=30)
        text = log_path.read_text()
        assert code == 0 and "Traceback" not in text, (after, code, text)


def test_the_entry_without_a_node_name_says_how_to_call_it():
    proc = subprocess.run([sys.executable, "-m", "prrr_planner.nodes.start"], capture_output=True, text=True,
                          timeout=60)
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "planner_node" in lines[0], lines


@pytest.mark.parametrize("sig, twice", [(signal.SIGINT, False), (signal.SIGINT, True), (signal.SIGTERM, False)],
                         ids=["SIGINT", "SIGINT-twice", "SIGTERM"])
def test_a_stop_while_starting_ends_cleanly(sig, twice, tmp_path, domain_id):
    """A first start compiles for minutes; Ctrl-C or SIGTERM in it: exit 0, no traceback, no fatal line.

    rclpy's handler shuts its context down at once (for SIGTERM without a KeyboardInterrupt), so the node
    then fails on the closed context (CI14: "Failed to create subscription: rcl node's context is invalid",
    reported as a bad command line). The signal goes once the first kernel is in the (empty) cache: rclpy is
    up, the node is being built. Under ros2 launch a Ctrl-C comes twice (terminal and launch): a second one
    30 ms later landed in the stop (exit -2, or a traceback from a ``__del__``).
    """
    for after in (0.0, 1.0):
        cache = tmp_path / f"numba{after}"
        log_path = tmp_path / f"planner{after}.log"
        with _started("planner_node", ["-r", "__ns:=/interrupted"], domain_id, log_path,
                      NUMBA_CACHE_DIR=str(cache)) as proc:
            deadline = time.monotonic() + 120.0
            while not any(cache.rglob("*.nbi")) and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.05)
            time.sleep(after)
            assert proc.poll() is None and "ready" not in log_path.read_text(), log_path.read_text()
            code = _interrupt(proc, sig, 0.03 if twice else None, timeout=30)
        text = log_path.read_text()
        assert code == 0 and "Traceback" not in text and "FATAL" not in text and "Exception" not in text, \
            (after, code, text)


def test_the_kernels_line_says_whether_they_were_compiled(tmp_path, domain_id):
    """A fresh numba cache: the first start compiles, the second loads what the first cached.

    An old version's kernels beside them, unused for weeks, go at the first start, in one line.
    """
    cache = tmp_path / "numba"
    stale = cache / ("core-" + "0" * 16)
    stale.mkdir(parents=True)
    (stale / "old.nbc").write_bytes(b"x" * 2_000_000)
    os.utime(stale, (0, 0))
    lines, texts = [], []
    for run in range(2):
        log_path = tmp_path / f"planner{run}.log"
        with log_path.open("w") as log:       # the planner warms up the kernels (the controller runs none)
            proc = _start("planner_node", ["-r", f"__ns:=/cache{run}"], domain_id, log,
                          NUMBA_CACHE_DIR=str(cache))
        try:
            text = _wait_for(log_path, ["ready"], proc, timeout=240.0)
        finally:
            _stop(proc)
        lines.append([line for line in text.splitlines() if "]: kernels " in line])
        texts.append(text)
    assert len(lines[0]) == 1 and "kernels compiled in" in lines[0][0] and str(cache) in lines[0][0], lines
    assert len(lines[1]) == 1 and "kernels loaded from the cache in" in lines[1][0], lines
    assert not stale.exists()
    pruned = [line for line in "".join(texts).splitlines() if "]: removed " in line]
    assert len(pruned) == 1 and "removed 1 kernel caches of other versions unused for 14 days (2 MB)" in pruned[0], \
        texts[0]


def test_a_second_node_with_the_same_name_is_reported_on_both_sides(tmp_path, domain_id):
    logs = [tmp_path / f"controller{i}.log" for i in range(2)]
    procs = []
    try:
        for path in logs:
            with path.open("w") as log:
                procs.append(_start("controller_node", ["-r", "__ns:=/twice"], domain_id, log))
        for path, proc in zip(logs, procs):
            text = _wait_for(path, ["ready", "2 nodes are named /twice/prrr_controller"], proc, timeout=120.0)
            assert "WARN" in next(line for line in text.splitlines() if "2 nodes are named" in line), text
        time.sleep(1.5)
        for path in logs:
            assert path.read_text().count("nodes are named") == 1, path.read_text()    # once, not every second
    finally:
        for proc in procs:
            _stop(proc)


def test_joint_limit_parameters_apply_over_the_robots_own():
    from prrr_planner.core.kinematics.robot import Robot
    from prrr_planner.nodes.planner_settings import LIMIT_PARAMETERS, PARAMETERS, check_values, settings_from

    assert len(LIMIT_PARAMETERS) == 36 and not set(LIMIT_PARAMETERS) & set(PARAMETERS)
    robot_limits = Robot.from_yaml(ROBOT_YAML).config.motion_limits
    values = {name: p.default for name, p in PARAMETERS.items()}
    assert settings_from(values, robot_limits).motion.joint_limits is None        # none set: the robot's own
    values["joint_limits.revolute_1.max_velocity"] = 1.5
    values["joint_limits.prismatic_2.has_jerk_limits"] = False
    limits = settings_from(values, robot_limits).motion.joint_limits
    expected = robot_limits.max_velocity.copy()
    expected[3] = 1.5
    np.testing.assert_array_equal(limits.max_velocity, expected)
    assert not limits.has_jerk_limits[1] and limits.has_jerk_limits[[0, 2, 3, 4, 5]].all()
    reason = check_values({**values, "joint_limits.revolute_2.max_acceleration": -1.0}, robot_limits)
    assert reason == "joint_limits.revolute_2.max_acceleration: must be a finite number > 0; got -1.0", reason


def test_a_bad_joint_limit_is_refused_at_start_and_at_runtime(tmp_path, domain_id):
    params = tmp_path / "params.yaml"
    params.write_text("/**/prrr_planner:\n  ros__parameters:\n    joint_limits.revolute_1.max_velocity: -2.0\n")
    code, text = start_up("planner_node", ["-r", "__ns:=/limits", "--params-file", str(params)], domain_id)
    assert_one_fatal_line(code, text, "joint_limits.revolute_1.max_velocity: must be a finite number > 0")

    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    params.write_text("/**/prrr_planner:\n  ros__parameters:\n    joint_limits.revolute_1.max_velocity: 1.5\n")
    log_path = tmp_path / "planner.log"
    with log_path.open("w") as log:
        proc = _start("planner_node", ["-r", "__ns:=/limits", "--params-file", str(params)], domain_id, log)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("prrr_limits_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        _wait_for(log_path, ["ready"], proc, timeout=120.0)
        client = AsyncParameterClient(node, "/limits/prrr_planner")
        assert client.wait_for_services(timeout_sec=30.0), log_path.read_text()

        def call(future):
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            assert future.done(), log_path.read_text()
            return future.result()
        name = "joint_limits.revolute_1.max_velocity"
        got = call(client.get_parameters([name])).values[0].double_value
        assert got == 1.5
        (result,) = call(client.set_parameters([Parameter(name, value=0.0)])).results
        assert not result.successful and result.reason.startswith(f"{name}: must be a finite number > 0"), result
        (result,) = call(client.set_parameters([Parameter(name, value=1.0)])).results
        assert result.successful, result
        assert proc.poll() is None
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        assert _stop(proc) == 0, log_path.read_text()


def test_the_rviz_config_matches_the_durability_of_every_topic_it_shows(tmp_path, domain_id):
    """Each display of config/prrr.rviz asks for the durability its publisher offers (a late RViz sees it)."""
    import yaml
    from conftest import ROOT
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy

    rviz = yaml.safe_load((ROOT / "config" / "prrr.rviz").read_text())
    shown = {d["Topic"]["Value"]: d["Topic"]["Durability Policy"]
             for d in rviz["Visualization Manager"]["Displays"] if "Topic" in d}
    assert set(shown) == {"/prrr_planner/markers", "/prrr_controller/robot_markers"}
    names = {DurabilityPolicy.TRANSIENT_LOCAL: "Transient Local", DurabilityPolicy.VOLATILE: "Volatile"}
    procs, logs = [], []
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("prrr_rviz_test", context=context)
    try:
        for module in ("planner_node", "controller_node"):
            logs.append(tmp_path / f"{module}.log")
            with logs[-1].open("w") as log:
                procs.append(_start(module, ["-p", "frame_id:=prrr_base"], domain_id, log))
        for topic, durability in shown.items():
            deadline = time.monotonic() + 120.0
            while not node.get_publishers_info_by_topic(topic) and time.monotonic() < deadline:
                assert all(p.poll() is None for p in procs), [path.read_text() for path in logs]
                time.sleep(0.2)
            (info,) = node.get_publishers_info_by_topic(topic)
            assert names[info.qos_profile.durability] == durability, topic
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for proc in procs:
            _stop(proc)
