"""The Jazzy ``main()`` of every node: init, build, spin until shutdown, clean up (demo_nodes_py style)."""

from __future__ import annotations

import sys
from pathlib import Path

import rclpy
import yaml
from rclpy.executors import ExternalShutdownException

from prrr_planner.core.kinematics.config import yaml_problem

EXIT_CONFIG = 2                # a configuration the node refuses (bad parameter, file or robot)


def params_file_problem(argv: list[str]) -> str:
    """The first ``--params-file`` after ``--ros-args`` that is missing or not YAML: one line, or ''."""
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
            yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError) as exc:
            return f"params file {value}: cannot read it ({exc}); check its permissions and encoding"
        except yaml.YAMLError as exc:
            return f"params file {value}: not valid YAML ({yaml_problem(exc)}); fix the file"
    return ""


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
        print(f"[FATAL] [{name}]: cannot start: {problem}", file=sys.stderr)
        return EXIT_CONFIG
    rclpy.init(args=argv)
    try:
        node = make_node()
    except startup_errors as exc:
        rclpy.logging.get_logger(name).fatal(f"cannot start: {exc}")
        rclpy.try_shutdown()
        return EXIT_CONFIG
    try:
        rclpy.spin(node)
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
