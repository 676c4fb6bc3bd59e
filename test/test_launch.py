"""The launch files: what they declare and start, and that everything they name ships with the package.

launch and launch_ros have no PyPI wheels, so the tests that load the launch descriptions run only where
they are importable (a ROS 2 Jazzy install, or colcon test there); the source checks always run.
"""

from __future__ import annotations

import ast
import importlib.util
import os
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILES = sorted((ROOT / "launch").glob("*.launch.py"))
PRRR_ARGUMENTS = {"namespace": "", "variant": "", "map_file": "", "hardware": "", "velocity_state": "",
                  "start_controller": "true", "log_level": "info"}
NEEDS_LAUNCH = "launch_ros is not installed (no PyPI wheels; it comes with a ROS 2 Jazzy install)"
# All of it runs under colcon test (-m "... or package"), where a ROS 2 install also brings launch_ros.
pytestmark = pytest.mark.package


# --- always: the launch files' source against the package -------------------------------------------------

def _console_scripts() -> dict[str, str]:
    """setup.py's console_scripts as {name: 'module:function'}, read from its source."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    entries = ast.literal_eval(value)
                    return {name.strip(): target.strip() for name, target in (e.split("=") for e in entries)}
    raise AssertionError("setup.py has no console_scripts")


def _named_in(path: Path) -> tuple[set[str], set[str]]:
    """The executables and the files a launch file names.

    Executables: the literal ``executable=`` of its Node(...) calls; files: its string constants that end in
    a file suffix.
    """
    tree = ast.parse(path.read_text())
    executables, files = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) == "Node":
            kw = {k.arg: k.value for k in node.keywords}
            assert isinstance(kw.get("executable"), ast.Constant), f"{path.name}: Node without a literal executable"
            executables.add(kw["executable"].value)
            assert isinstance(kw.get("package"), (ast.Constant, ast.Name)), path.name
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.endswith(
                (".yaml", ".npz", ".rviz", ".launch.py")):
            files.add(node.value)
    return executables, files


def _installed_prefix() -> Path | None:
    """The ament prefix prrr_planner is installed in (colcon build/test set it up), as in test_package.py."""
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p and (Path(p) / "share" / "prrr_planner" / "package.xml").exists():
            return Path(p)
    return None


def _source_path(name: str) -> Path:
    """Where a file a launch file names lives in the source tree (launch files in launch/, the rest in config/)."""
    return ROOT / ("launch" if name.endswith(".launch.py") else "config") / name


def test_launch_files_exist_and_are_installed_by_setup_py():
    assert {p.name for p in LAUNCH_FILES} == {"prrr.launch.py", "multi_robot.launch.py"}
    setup = (ROOT / "setup.py").read_text()
    assert '(f"share/{package_name}/launch", glob("launch/*.launch.py"))' in setup


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_what_a_launch_file_names_exists_in_the_package(path):
    """Every executable it starts is a console script, every file it names is in config/ or launch/."""
    executables, files = _named_in(path)
    scripts = _console_scripts()
    assert executables <= set(scripts), f"{path.name} starts {executables - set(scripts)}, not in setup.py"
    for name in executables:
        module = scripts[name].split(":")[0]
        assert (ROOT / Path(*module.split("."))).with_suffix(".py").is_file(), f"{name} -> {module}"
    for name in files:
        assert _source_path(name).is_file(), f"{path.name} names {name}, which is not in the package"


def test_the_launch_files_start_both_nodes_and_the_shipped_maps_exist():
    """The launch files start the planner and the controller (multi_robot through prrr.launch.py).

    Their map_file '' means the shipped map for robot.yaml's redundancy, so that map must exist.
    """
    executables, files = _named_in(ROOT / "launch" / "prrr.launch.py")
    assert executables == {"planner_node", "controller_node"}
    assert "planner.yaml" in files
    assert "prrr.launch.py" in _named_in(ROOT / "launch" / "multi_robot.launch.py")[1]
    r = yaml.safe_load((ROOT / "config" / "robot.yaml").read_text())["robot"]["redundancy"]
    assert (ROOT / "config" / "maps" / f"radius_map_r{r}.npz").is_file()


def test_the_parameters_the_launch_file_sets_are_declared_by_the_planner():
    """An undeclared name would be dropped by the node without a word, so each must be in its table."""
    pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")
    from prrr_planner.nodes.planner_node import PARAMETERS

    tree = ast.parse((ROOT / "launch" / "prrr.launch.py").read_text())
    function = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == "_overrides")
    names = {n.value for n in ast.walk(function) if isinstance(n, ast.Constant) and isinstance(n.value, str)
             and n.value.isidentifier()}       # not its docstring
    assert names == {"variant", "map_file"}
    assert names <= set(PARAMETERS)


def test_the_install_holds_what_the_launch_files_name():
    """Under colcon: share/prrr_planner/launch/, the files they name and lib/prrr_planner/<executable>."""
    prefix = _installed_prefix()
    if prefix is None:
        pytest.skip("prrr_planner is not installed in an ament prefix (run under colcon test)")
    share, lib = prefix / "share" / "prrr_planner", prefix / "lib" / "prrr_planner"
    for path in LAUNCH_FILES:
        installed = share / "launch" / path.name
        assert installed.is_file() and installed.read_text() == path.read_text(), installed
        executables, files = _named_in(path)
        for name in executables:
            assert os.access(lib / name, os.X_OK), f"{path.name} starts {name}, not an executable in {lib}"
        for name in files:
            assert (share / _source_path(name).relative_to(ROOT)).is_file(), f"{path.name} names {name}"
    r = yaml.safe_load((share / "config" / "robot.yaml").read_text())["robot"]["redundancy"]
    assert (share / "config" / "maps" / f"radius_map_r{r}.npz").is_file()


# --- where launch_ros is importable: the LaunchDescriptions themselves ----------------------------------------

def _load(name: str):
    """Import a launch file from its path as ros2 launch does, and return the module."""
    # First: without launch installed, `import launch` would find the repository's launch/ folder instead.
    pytest.importorskip("launch_ros", reason=NEEDS_LAUNCH)
    spec = importlib.util.spec_from_file_location(name.replace(".", "_"), ROOT / "launch" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _launch(name: str, **arguments):
    """Visit a launch file's LaunchDescription like ``ros2 launch`` with ``arguments``, starting no process.

    Returns the Node actions that would start, in order, with their substitutions done, and the context.
    """
    nodes, _, context = _visit(name, **arguments)
    return nodes, context


def _visit(name: str, **arguments):
    """As :func:`_launch`, and the event handlers the launch registers (RegisterEventHandler actions)."""
    pytest.importorskip("launch_ros", reason=NEEDS_LAUNCH)
    from launch import LaunchContext
    from launch.actions import RegisterEventHandler
    from launch_ros.actions import Node

    context = LaunchContext()
    context.launch_configurations.update(arguments)
    nodes, handlers = [], []

    def visit(entity):
        if isinstance(entity, RegisterEventHandler):
            handlers.append(entity.event_handler)
        if isinstance(entity, Node):
            if entity.condition is None or entity.condition.evaluate(context):
                entity._perform_substitutions(context)   # what Node.execute does before it builds the command
                nodes.append(entity)
            return
        for sub in entity.visit(context) or []:
            visit(sub)

    visit(_load(name).generate_launch_description())
    return nodes, handlers, context


def _command(node, context) -> list[str]:
    """The node's command line after its executable (which needs the installed package to resolve).

    Node.execute fills in the ``-r __node:=`` / ``-r __ns:=`` placeholders from ``ros_specific_arguments``;
    this does the same from the node's expanded name and namespace.
    """
    from launch.utilities import perform_substitutions
    node_ns = {"name": f"__node:={node.node_name.rsplit('/', 1)[-1]}"}
    if node.expanded_node_namespace != "":
        node_ns["ns"] = f"__ns:={node.expanded_node_namespace}"
    context.extend_locals({"ros_specific_arguments": node_ns})
    return [perform_substitutions(context, part) for part in node.cmd[1:]]


def _params_files(node, context) -> list[Path]:
    command = _command(node, context)
    return [Path(command[i + 1]) for i, arg in enumerate(command) if arg == "--params-file"]


def _summary(node, context) -> tuple[str, str, str, str]:
    """(package, executable, namespace, fully qualified node name) of a Node action."""
    from launch.utilities import normalize_to_list_of_substitutions, perform_substitutions

    def text(value):
        return perform_substitutions(context, normalize_to_list_of_substitutions(value))
    return text(node.node_package), text(node.node_executable), node.expanded_node_namespace, node.node_name


PARAMS = str(ROOT / "config" / "planner.yaml")


def test_prrr_launch_declares_its_arguments_with_defaults():
    pytest.importorskip("launch_ros", reason=NEEDS_LAUNCH)
    from launch import LaunchContext
    from launch.utilities import perform_substitutions

    arguments = {a.name: a for a in _load("prrr.launch.py").generate_launch_description().get_launch_arguments()}
    assert set(arguments) == {*PRRR_ARGUMENTS, "params_file"}
    context = LaunchContext()
    for name, default in PRRR_ARGUMENTS.items():
        assert perform_substitutions(context, arguments[name].default_value) == default, name
        assert arguments[name].description, name
    # params_file defaults to the installed config/planner.yaml: resolvable only where the package is installed.
    params_default = arguments["params_file"].default_value
    if _installed_prefix() is not None:
        resolved = Path(perform_substitutions(context, params_default))
        assert resolved == _installed_prefix() / "share" / "prrr_planner" / "config" / "planner.yaml"
        assert resolved.is_file()
    else:
        text = " ".join(s.describe() for s in params_default)
        assert "prrr_planner" in text and "planner.yaml" in text, text


def test_prrr_launch_defaults_start_planner_and_controller_at_the_root():
    nodes, context = _launch("prrr.launch.py", params_file=PARAMS)
    assert [_summary(n, context) for n in nodes] == [
        ("prrr_planner", "planner_node", "/", "/prrr_planner"),
        ("prrr_planner", "controller_node", "/", "/prrr_controller"),
    ]
    for node, name in zip(nodes, ("prrr_planner", "prrr_controller")):
        command = _command(node, context)
        # The package's loggers only, not rcl's and the middleware's (a global --log-level debug).
        assert command[command.index("--log-level") + 1] == f"{name}:=info"
        assert "__ns:=/" in command
        # The params file alone: variant and map_file left at '' override nothing in it.
        assert _params_files(node, context) == [Path(PARAMS)]


def test_prrr_launch_arguments_reach_the_nodes():
    nodes, context = _launch("prrr.launch.py", params_file=PARAMS, namespace="robot7", variant="u/m",
                             start_controller="false", log_level="debug")
    assert [_summary(n, context) for n in nodes] == [("prrr_planner", "planner_node", "/robot7",
                                                       "/robot7/prrr_planner")]
    command = _command(nodes[0], context)
    assert command[command.index("--log-level") + 1] == "robot7.prrr_planner:=debug"
    assert "__ns:=/robot7" in command and "__node:=prrr_planner" in command
    files = _params_files(nodes[0], context)
    assert files[0] == Path(PARAMS) and len(files) == 2
    # The override comes after the params file, so it wins; map_file was not given, so it is not overridden.
    # Next to a ros2_control controller the planner is configured as next to the simulated one (it confirms
    # every take-over from the joint states).
    override = yaml.safe_load(files[1].read_text())
    (values,) = (v["ros__parameters"] for v in override.values())
    assert values == {"variant": "u/m"}


def test_multi_robot_launch_starts_each_robot_in_its_namespace():
    arguments = {a.name for a in _load("multi_robot.launch.py").generate_launch_description().get_launch_arguments()}
    assert arguments == {"robots", *PRRR_ARGUMENTS, "params_file"} - {"namespace"}
    nodes, context = _launch("multi_robot.launch.py", params_file=PARAMS)
    assert [_summary(n, context)[1:] for n in nodes] == [
        ("planner_node", "/robot1", "/robot1/prrr_planner"), ("controller_node", "/robot1", "/robot1/prrr_controller"),
        ("planner_node", "/robot2", "/robot2/prrr_planner"), ("controller_node", "/robot2", "/robot2/prrr_controller"),
    ]
    # Each robot's include is scoped: its namespace argument does not leak into the caller's context.
    assert "namespace" not in context.launch_configurations


def test_multi_robot_launch_forwards_its_arguments():
    nodes, context = _launch("multi_robot.launch.py", params_file=PARAMS, robots="3", start_controller="false",
                             log_level="warn", map_file="/tmp/some_map.npz")
    assert [_summary(n, context)[1:3] for n in nodes] == [("planner_node", f"/robot{i}") for i in (1, 2, 3)]
    for i, node in enumerate(nodes, start=1):
        command = _command(node, context)
        assert command[command.index("--log-level") + 1] == f"robot{i}.prrr_planner:=warn"
        files = _params_files(node, context)
        assert files[0] == Path(PARAMS)
        (values,) = (v["ros__parameters"] for v in yaml.safe_load(files[1].read_text()).values())
        assert values == {"map_file": "/tmp/some_map.npz"}


@pytest.mark.parametrize("robots", ["0", "two", "-1"])
def test_multi_robot_launch_refuses_a_bad_robot_count(robots):
    with pytest.raises(ValueError, match="positive integer"):
        _launch("multi_robot.launch.py", params_file=PARAMS, robots=robots)


@pytest.mark.parametrize("launch_file", ["prrr.launch.py", "multi_robot.launch.py"])
def test_a_missing_or_unreadable_params_file_stops_the_launch(launch_file, tmp_path):
    """launch_ros alone would warn and start the nodes on their defaults; this stops before any node starts."""
    with pytest.raises(ValueError, match=r"params_file:=.*edited\.yml: no such file"):
        _launch(launch_file, params_file=str(tmp_path / "edited.yml"))
    with pytest.raises(ValueError, match="not a file"):
        _launch(launch_file, params_file=str(tmp_path))


def test_the_launch_ends_when_a_node_exits_with_an_error():
    """Raised from the handler: launch prints the line, stops the other node and exits 1."""
    pytest.importorskip("launch_ros", reason=NEEDS_LAUNCH)
    from launch.events.process import ProcessExited

    nodes, handlers, context = _visit("prrr.launch.py", params_file=PARAMS)
    assert len(handlers) == len(nodes) == 2
    for node in nodes:
        failed, clean = (ProcessExited(action=node, name=node.node_name, cmd=["x"], cwd=None, env=None, pid=1,
                                       returncode=code) for code in (2, 0))
        (handler,) = [h for h in handlers if h.matches(failed)]
        with pytest.raises(RuntimeError, match="exited with code 2; stopping the launch"):
            handler.handle(failed, context)
        assert not handler.handle(clean, context)     # a clean stop ends only that node
