"""The Jazzy ``main()`` of every node: init, build, spin until shutdown, clean up (demo_nodes_py style).

Everything a user can get wrong before the node serves (the command line, a params file, a parameter,
the robot or map files) ends the process with one ``[FATAL]`` line and exit code 2, as ``ros2 run``
users expect from a command-line tool; never a traceback.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import tempfile
from pathlib import Path

import rclpy
import yaml
from rclpy.exceptions import NameValidationException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from prrr_planner.core.kinematics.config import yaml_problem
from prrr_planner.nodes.start import first_sigint_stops

EXIT_CONFIG = 2                # a configuration the node refuses (bad parameter, file, command line or robot)
PARAMETERS_KEY = "ros__parameters"
LAYOUT = "<node>: ros__parameters: {name: value, ...}, e.g. /**/prrr_planner: ros__parameters: ..."


def layout_problem(data, where: str = "") -> str:
    """Why a loaded params file is not the layout rcl reads (node or namespace keys down to ``ros__parameters``).

    rcl rejects a list or a value above ``ros__parameters`` with a traceback, and an empty file
    silently; '' when the layout is fine.
    """
    if data is None and not where:
        return f"empty; give {LAYOUT}"
    if not isinstance(data, dict):
        what = type(data).__name__ if data is not None else "nothing"
        return f"{where or 'the top level'} holds a YAML {what}, not node names; give {LAYOUT}"
    for key, value in data.items():
        inner = f"{where}{key}"
        if key == PARAMETERS_KEY:
            if not isinstance(value, dict):
                return f"{inner} must map parameter names to values, got {value!r}"
            continue
        if not isinstance(value, dict):
            return f"{inner}: a value outside {PARAMETERS_KEY}; give {LAYOUT}"
        problem = layout_problem(value, inner + ": ")
        if problem:
            return problem
    return ""


def params_file_problem(argv: list[str]) -> str:
    """The first ``--params-file`` after ``--ros-args`` that is missing, not YAML or no params file; one line or ''."""
    if "--ros-args" not in argv:
        return ""
    args = argv[argv.index("--ros-args") + 1:]
    for flag, value in zip(args, args[1:]):
        if flag != "--params-file":
            continue
        path = Path(value)
        if not path.is_file():
            return (f"params file {value}: no such file; give an existing one, e.g. "
                    "share/prrr_planner/config/planner.yaml of the install")
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError) as exc:
            return f"params file {value}: cannot read it ({exc}); check its permissions and encoding"
        except yaml.YAMLError as exc:
            return f"params file {value}: not valid YAML ({yaml_problem(exc)}); fix the file"
        problem = layout_problem(data)
        if problem:
            return f"params file {value}: {problem}"
    return ""


HINTS = (("parameter override", "give -p name:=value"), ("remap rule", "give -r from:=to, e.g. -r __ns:=/robot1"),
         ("params-file", "give --params-file <path>"), ("log", "give --log-level <level> or <logger>:=<level>"))


def rcl_problem(exc: Exception) -> str:
    """The reason rcl gives for refusing the command line, without its lexer details, and what to give instead."""
    text = str(exc).removeprefix("failed to initialize rcl: ")
    text = text.split(", at /")[0].split(". Error:")[0].rstrip(".")
    hint = next((h for key, h in HINTS if key in text), "see ros2 run <package> <node> --ros-args --help")
    return f"bad command line: {text}; {hint}"


@contextlib.contextmanager
def _stderr_held():
    """Hold back what C code writes to stderr; replay it unless the block raises.

    rcl logs its own lines (``Failed to parse global arguments``) before it raises; the one fatal line
    that follows says it all, so on failure they are dropped.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                sys.stderr.write(held.read().decode(errors="replace"))
                sys.stderr.flush()


def _ignore_sigint() -> None:
    """SIGINT ignored from now on; ``signal.signal`` first raises a SIGINT already pending, so retry."""
    while True:
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            return
        except KeyboardInterrupt:
            continue


def _fatal(name: str, problem: str) -> int:
    print(f"[FATAL] [{name}]: cannot start: {problem}", file=sys.stderr)
    return EXIT_CONFIG


def run(make_node, name: str, startup_errors: tuple[type[Exception], ...], args=None, help_text: str = "") -> int:
    """Spin the node ``make_node()`` builds; a configuration it refuses exits 2 with one fatal line.

    ``-h``/``--help`` before ``--ros-args`` prints ``help_text`` and exits 0 without joining the graph.
    """
    argv = list(sys.argv if args is None else args)
    user = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if "-h" in user or "--help" in user:
        print(help_text or f"{name}: a prrr_planner node; see README.md")
        return 0
    problem = params_file_problem(argv)
    if problem:
        return _fatal(name, problem)
    # Before rclpy.init, which chains its handler to this one: a second SIGINT never lands in the stop.
    signal.signal(signal.SIGINT, first_sigint_stops)
    try:
        with _stderr_held():
            rclpy.init(args=argv)
    except _rclpy.RCLError as exc:         # rcl parses --ros-args here: -p without a value, a bad remap, ...
        return _fatal(name, rcl_problem(exc))
    # The executor rclpy.spin uses, built before the node says it is ready: a Ctrl-C that lands in its
    # construction leaves a half-built executor whose __del__ prints a traceback.
    try:
        rclpy.get_global_executor()
        node = make_node()
    except KeyboardInterrupt:              # Ctrl-C while starting (the first start compiles for minutes)
        rclpy.try_shutdown()
        return 0
    except Exception as exc:
        stopped = not rclpy.ok()           # SIGINT or SIGTERM shut rclpy down while the node was being built
        rclpy.try_shutdown()
        if stopped:
            return 0
        if isinstance(exc, startup_errors):
            rclpy.logging.get_logger(name).fatal(f"cannot start: {exc}")
            return EXIT_CONFIG
        if isinstance(exc, (_rclpy.RCLError, NameValidationException)):   # e.g. -r __node:=1st, -r __ns:=bad-ns
            return _fatal(name, rcl_problem(exc))
        raise
    try:
        try:
            # Everything built so far (maps, compiled kernels, rclpy's objects) lives as long as the node:
            # out of the collector's generations, so a full collection never walks it in the middle of a path.
            gc.collect()
            gc.freeze()
            rclpy.spin(node)
        finally:
            # Ctrl-C in a terminal reaches every node twice (from the terminal and from ros2 launch): the
            # first one stops the node, a second one must not break the stop with a traceback.
            _ignore_sigint()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A callback that was running when SIGTERM/SIGINT shut the context down fails on the closed
        # context (e.g. publish raises RCLError); that is a clean stop, anything else is not.
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
