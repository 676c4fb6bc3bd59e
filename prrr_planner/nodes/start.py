"""The node executables' entry points: import the node's module, then run its ``main``.

A node's module imports numpy, rclpy, numba and the core at its top (about 2 s); a Ctrl-C in that time
would end the process with a KeyboardInterrupt traceback. Here it ends the start quietly with exit 0,
as a Ctrl-C while the node is being built does (:func:`~prrr_planner.nodes.spin.run`). This module
imports nothing heavy itself.

    ros2 run prrr_planner planner_node ...                 (console script: :func:`planner_node`)
    python -m prrr_planner.nodes.start planner_node ...    (what the tools start)
"""

from __future__ import annotations

import atexit
import importlib
import os
import signal
import sys

NODES = ("planner_node", "controller_node")

_stopped = False              # a SIGINT has stopped this process


def first_sigint_stops(signum=None, frame=None) -> None:
    """SIGINT handler: the first one stops the process (KeyboardInterrupt), every later one is ignored.

    Ctrl-C under ros2 launch reaches a node twice (from the terminal and from launch), a few ms apart; the
    second must not land in the stop (a traceback from a ``__del__``, or exit -2 once the interpreter has
    reset its handlers). rclpy's own handler, installed over this one, calls it after shutting rclpy down.
    """
    global _stopped
    _stopped = True
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _unraisable(info) -> None:
    """The stop's KeyboardInterrupt raised inside a C callback (numba's cache notification while it compiles).

    Python cannot raise it there: it would print "Exception ignored ... KeyboardInterrupt" with a traceback
    and compile on. The stop was asked for, so the process ends here, as after any other Ctrl-C at start.
    """
    if _stopped and issubclass(info.exc_type, KeyboardInterrupt):
        _exit_now(0)
    sys.__unraisablehook__(info)


def run_node(name: str) -> int:
    """Import ``prrr_planner.nodes.<name>`` and return its ``main()``; a Ctrl-C before it serves: 0."""
    signal.signal(signal.SIGINT, first_sigint_stops)
    sys.unraisablehook = _unraisable
    try:
        code = importlib.import_module(f"prrr_planner.nodes.{name}").main()
    except BaseException:
        if not _stopped:
            raise
        code = 0              # the interrupt, or what it broke (an extension's init turns it into ImportError)
    if _stopped:
        _exit_now(code)
    return code


def _exit_now(code: int) -> None:
    """Exit with ``code`` after the atexit handlers, bypassing the interpreter's own exit.

    A KeyboardInterrupt raised inside ``exec`` of a string (namedtuple, dataclasses and numba build code
    that way while the modules import) marks the process as ended by Ctrl-C even when it is caught, and
    CPython's exit then kills it with SIGINT: exit -2, no traceback, reported by ros2 launch as died.
    """
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    os._exit(code)


def planner_node() -> int:
    return run_node("planner_node")


def controller_node() -> int:
    return run_node("controller_node")


if __name__ == "__main__":
    from prrr_planner.nodes import start  # the module spin.py uses (its flag), not this __main__ copy

    if len(sys.argv) < 2 or sys.argv[1] not in NODES:
        print(f"usage: python -m prrr_planner.nodes.start {{{','.join(NODES)}}} [--ros-args ...]", file=sys.stderr)
        raise SystemExit(2)
    raise SystemExit(start.run_node(sys.argv.pop(1)))
