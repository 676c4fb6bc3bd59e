"""The node executables' entry points: import the node's module, then run its ``main``.

A node's module imports numpy, rclpy, numba and the core at its top (about 2 s); a Ctrl-C in that time
would end the process with a KeyboardInterrupt traceback. Here it ends the start quietly with exit 0,
as a Ctrl-C while the node is being built does (:func:`~prrr_planner.nodes.spin.run`). This module
imports nothing heavy itself.

    ros2 run prrr_planner planner_node ...                 (console script: :func:`planner_node`)
    python -m prrr_planner.nodes.start planner_node ...    (what the tools start)
"""

from __future__ import annotations

import importlib
import signal
import sys

NODES = ("planner_node", "controller_node")


def run_node(name: str) -> int:
    """Import ``prrr_planner.nodes.<name>`` and return its ``main()``; a Ctrl-C before it serves: 0."""
    try:
        main = importlib.import_module(f"prrr_planner.nodes.{name}").main
        return main()
    except KeyboardInterrupt:
        # ros2 launch and the terminal both send one: the second must not interrupt the exit.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return 0


def planner_node() -> int:
    return run_node("planner_node")


def controller_node() -> int:
    return run_node("controller_node")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in NODES:
        print(f"usage: python -m prrr_planner.nodes.start {{{','.join(NODES)}}} [--ros-args ...]", file=sys.stderr)
        raise SystemExit(2)
    raise SystemExit(run_node(sys.argv.pop(1)))
