"""What both nodes share: QoS profiles, declarative parameter tables, per-instance diagnostics, --help.

Topic names follow the ROS driver convention: everything that belongs to one robot is relative
(``joint_states``, ``<controller>/joint_trajectory``, ``~/...``), so ``-r __ns:=/robot2`` or a launch
file's namespace keeps robots apart; only ``/diagnostics`` is absolute. Status names carry the node's
fully qualified name and ``hardware_id`` the robot, so ``diagnostic_aggregator`` and
``rqt_robot_monitor`` tell instances apart.
"""

from __future__ import annotations

import difflib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from prrr_planner.nodes.cdr import header_stamp
from prrr_planner.nodes.conversions import status
from prrr_planner.nodes.protocol import ShutDown, stamp_key, status_name

# Commands and states: reliable, the last few.
COMMANDS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Nothing dropped by a full history: for a reader that must see every message (a client's outcomes and
# observations; a test's joint states).
EVERYTHING = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
# Paths: every path DDS delivers must get an outcome, so none may be dropped by a full history; the
# callback plans at most one path before it returns (the rest it only enqueues), so the history drains.
PATHS = EVERYTHING
# Trajectories take over at their stamps in order, so the controller takes each one (a short burst).
TRAJECTORIES = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# Outcomes come in bursts (one per path); a deep history keeps a burst from overwriting itself.
DIAGNOSTICS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
# Latched results: a late subscriber still gets the last one.
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class Param:
    """One declared parameter: default, description (with units), range or read-only, and where it goes.

    A default of None declares a parameter without a value (any type): unset means "not overridden".

    ``to`` names the settings field(s) its value sets, as ``"<group>.<field>"`` (a group such as
    ``planner`` is one settings dataclass) or ``"<field>"``; the value is multiplied by ``scale`` on the
    way (units: e.g. 1e-3 for ms -> s), and with ``zero_is_none`` a 0 means "off" (None).
    """

    default: object
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    to: str | tuple[str, ...] = ()
    scale: float = 1.0
    zero_is_none: bool = False

    def setting(self, value):
        """The settings value of parameter value ``value``."""
        if self.zero_is_none and value == 0:
            return None
        return value * self.scale if self.scale != 1.0 else value

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                dynamic_typing=self.default is None)
        if self.low is not None and isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high),
                                                         step=0.0)]
        elif self.low is not None and isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        return d


def declare(node, table: dict[str, Param]) -> dict:
    """Declare every parameter of ``table`` on ``node``; returns their values by name."""
    return {name: node.declare_parameter(name, p.default, p.descriptor()).value for name, p in table.items()}


def settings_fields(table: dict[str, Param], values: dict) -> dict[str, dict]:
    """The settings values of parameter ``values``, by group: ``{"planner": {"time_budget": 0.05, ...}, "": ...}``."""
    groups: dict[str, dict] = {}
    for name, p in table.items():
        for target in (p.to,) if isinstance(p.to, str) else p.to:
            group, _, field = target.rpartition(".")
            groups.setdefault(group, {})[field] = p.setting(values[name])
    return groups


def stamp_key_of(data) -> str:
    """The header stamp of a serialized message as the protocol's ``sec.nanosec`` key; '' if garbled."""
    stamp = header_stamp(data)
    return "" if stamp is None else stamp_key(*stamp)


def robot_id(node, value: str) -> str:
    """The robot's name in diagnostics: the parameter, else the namespace, else 'prrr'."""
    return value or node.get_namespace().strip("/") or "prrr"


def shutdown_line(node, text: str) -> None:
    """One warning on stderr once the context is shut down (the logger would add a failed /rosout line)."""
    print(f"[WARN] [{node.get_name()}]: {text}", file=sys.stderr, flush=True)


class Diagnostics:
    """Publishes this node's statuses on /diagnostics, named ``<fully qualified name>: <what>``."""

    def __init__(self, node, hardware_id: str):
        self.node = node
        self.hardware_id = hardware_id
        self.prefix = node.get_fully_qualified_name()
        self.publisher = node.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS)

    def name(self, what: str) -> str:
        return status_name(self.prefix, what)

    def status(self, what: str, level: str, message: str, values: dict):
        return status(self.name(what), level, message, values, self.hardware_id)

    def publish(self, statuses) -> None:
        """Publish one DiagnosticArray holding ``statuses`` (from :meth:`status`); :class:`ShutDown` once shut down."""
        if not self.node.context.ok():
            raise ShutDown(ShutDown.GENERIC)
        arr = DiagnosticArray(status=list(statuses))
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(arr)

    def report(self, what: str, level: str, message: str, values: dict) -> None:
        self.publish([self.status(what, level, message, values)])


def numba_cache_note() -> str | None:
    """Where the compiled kernels are cached, for the start-up log; None when numba did not import.

    Read after the core is imported (it imports numba when it can and exports the cache directory it
    chose as ``NUMBA_CACHE_DIR``), so the nodes need not import the core's compiled-code switch.
    """
    if sys.modules.get("numba") is None:
        return None
    return os.environ.get("NUMBA_CACHE_DIR") or "no cache: every start compiles"


INT32_MAX = 2**31 - 1           # the top of an integer range that means "no upper limit"


def range_text(p: Param) -> str:
    """A parameter's range as a reader writes it: integers as integers, the int32 top as 'no limit'."""
    if p.low is None:
        return ""
    if isinstance(p.default, int) and not isinstance(p.default, bool):
        high = "no limit" if p.high >= INT32_MAX else f"{int(p.high)}"
        return f" [{int(p.low)} .. {high}]"
    return f" [{p.low:g} .. {p.high:g}]"


def unknown_parameters(node, known) -> str:
    """One warning line naming each given parameter (params file or ``-p``) the node did not declare, or ''.

    rclpy keeps such overrides without a word, so a misspelt key would silently leave the default in
    place; each is named with the nearest declared parameter. Call it after every declaration.
    """
    # rclpy has no public view of the overrides rcl matched to this node's name (params file and -p).
    given = getattr(node, "_parameter_overrides", {})
    known = sorted(known)
    unknown = [name for name in given if not node.has_parameter(name) and not name.startswith("qos_overrides.")]
    if not unknown:
        return ""
    parts = []
    for name in sorted(unknown):
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
        parts.append(f"'{name}'" + (f" (did you mean '{close[0]}'?)" if close else ""))
    return f"ignoring {len(parts)} unknown parameter(s) given to this node: {', '.join(parts)}"


class SetupWatch:
    """What is wrong with how this node was started, though it can serve: unknown parameters, a name twice.

    Unknown parameters are warned about once, at construction (call it after every declaration).
    Another node with this node's fully qualified name is looked for at each :meth:`problems` call
    (the 1 Hz status, so a few seconds after start and whenever one appears): two nodes of one name
    answer each path twice under one status name and share parameter services, so each of them warns
    once when it sees the other (and again if one comes back after leaving).
    """

    def __init__(self, node, known):
        self.node = node
        self.key = (node.get_name(), node.get_namespace())
        self.count = 1
        self.unknown = unknown_parameters(node, known)
        if self.unknown:
            node.get_logger().warning(self.unknown)

    def problems(self) -> dict:
        """The status values to add (none while all is well); the status level is 'warn' when there are any."""
        count = sum(1 for key in self.node.get_node_names_and_namespaces() if key == self.key)
        if count > 1 and self.count <= 1:
            self.node.get_logger().warning(
                f"{count} nodes are named {self.node.get_fully_qualified_name()}: paths, statuses and parameter "
                "services are shared between them; give each robot its own namespace (-r __ns:=/robot2)")
        self.count = max(count, 1)
        out = {"nodes_with_this_name": self.count} if self.count > 1 else {}
        if self.unknown:
            out["unknown_parameters"] = self.unknown
        return out


def _cache_files(directory: str) -> dict[str, tuple[int, int]]:
    """The numba cache index and data files below ``directory``: path -> (mtime ns, size)."""
    out = {}
    for path in Path(directory).rglob("*.nb[ic]"):
        try:
            st = path.stat()
        except OSError:
            continue
        out[str(path)] = (st.st_mtime_ns, st.st_size)
    return out


def warm_up_kernels(logger, warm_up, kernel_dir: str | None = None, prune=None) -> None:
    """Run ``warm_up()`` (the core's kernel warm-up) and log, after the fact, whether it compiled.

    numba writes a kernel's index (``.nbi``) and code (``.nbc``) only when it compiled it, so files
    new or changed in the cache directory mean a compile; none mean every kernel came from the cache.
    Only ``kernel_dir`` (these sources' subdirectory, ``jit.KERNEL_CACHE_DIR``) is looked at, if given.
    ``prune()`` (``jit.prune_caches``) then removes the caches of old versions, in one line if any.
    """
    note = numba_cache_note()
    if note is None:
        return
    cache = os.environ.get("NUMBA_CACHE_DIR")
    scanned = kernel_dir or cache
    before = _cache_files(scanned) if scanned else {}
    t0 = time.perf_counter()
    warm_up()
    seconds = time.perf_counter() - t0
    if not cache:
        logger.info(f"kernels compiled in {seconds:.1f} s ({note})")
        return
    written = sum(1 for path, stamp in _cache_files(scanned).items() if before.get(path) != stamp)
    if written:
        logger.info(f"kernels compiled in {seconds:.1f} s ({written} cache files written to {cache})")
    else:
        logger.info(f"kernels loaded from the cache in {seconds:.1f} s ({cache})")
    try:
        pruned = prune() if prune is not None else None
    except Exception as exc:                     # only tidying: the node starts all the same
        logger.warning(f"old kernel caches not removed: {type(exc).__name__}: {exc}")
        return
    if pruned is not None and pruned.removed:
        logger.info(f"removed {pruned.removed} kernel caches of other versions unused for "
                    f"{pruned.stale_after_days:g} days ({pruned.bytes / 1e6:.0f} MB) from {cache}")


def help_text(executable: str, summary: str, table: dict[str, Param], topics: list[tuple[str, str, str]]) -> str:
    """Usage of a node executable: how to start it, its parameters and its topics."""
    lines = [f"usage: ros2 run prrr_planner {executable} [--ros-args -r __ns:=/<robot> "
             "--params-file <share>/prrr_planner/config/planner.yaml -p name:=value ...]", "", summary, "",
             "parameters (defaults; config/planner.yaml in the package lists them all):"]
    for name, p in table.items():
        default = "(unset)" if p.default is None else repr(p.default)
        lines.append(f"  {name} = {default}{range_text(p)}{' (read-only)' if p.read_only else ''}: {p.description}")
    lines += ["", "topics (relative names resolve in the node's namespace):"]
    lines += [f"  {direction:4} {name}  [{kind}]" for direction, name, kind in topics]
    return "\n".join(lines)
