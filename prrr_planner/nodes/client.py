"""A client of the two nodes, in its own rclpy Context: publishes paths and collects what comes back.

Used by the demo, the latency benchmark and the integration tests. It also starts the nodes as
separate processes (there is no ``launch`` on PyPI), on loopback DDS with the caller's domain id.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path as FilePath

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from prrr_planner.nodes import protocol
from prrr_planner.nodes.cdr import encode_path
from prrr_planner.nodes.common import EVERYTHING, LATCHED, TRAJECTORIES

HEARD_S = 0.25                # after the planner shows joint states: its rest window (0.1 s) and more


def ros_environment(domain_id: int | None = None) -> dict:
    """The environment for node processes: loopback discovery and a domain id."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def node_code() -> str:
    """Where the processes of :func:`start_node` import ``prrr_planner`` from (its directory).

    ``python -m`` puts the current directory first on ``sys.path``, before ``PYTHONPATH``: started from
    another checkout, the nodes run that checkout's code, not the caller's. Benchmarks print this.
    """
    cmd = [sys.executable, "-c", "import os, prrr_planner; print(os.path.dirname(prrr_planner.__file__))"]
    out = subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True, timeout=60)
    return out.stdout.strip() or f"(not importable: {out.stderr.strip().splitlines()[-1:]})"


def start_node(module: str, *ros_args: str, domain_id: int | None = None, log=None) -> subprocess.Popen:
    """Start the node ``module`` (:mod:`prrr_planner.nodes.start`) with ``--ros-args`` as a separate process."""
    cmd = [sys.executable, "-m", "prrr_planner.nodes.start", module]
    if ros_args:
        cmd += ["--ros-args", *ros_args]
    return subprocess.Popen(cmd, env=ros_environment(domain_id), stdout=log or subprocess.DEVNULL,
                            stderr=subprocess.STDOUT if log else subprocess.DEVNULL)


def stop(proc: subprocess.Popen, timeout: float = 5.0) -> int:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)
    return proc.returncode


@dataclass
class Running:
    """Nodes started by :func:`running_nodes`: the client, the processes, their logs and exit codes."""

    client: PlannerClient
    procs: dict
    logs: dict
    codes: dict = field(default_factory=dict)

    def log(self, name: str) -> str:
        return FilePath(self.logs[name]).read_text()


@contextmanager
def running_nodes(nodes: dict, *, domain_id: int | None = None, namespace: str = "", log_dir=None,
                  timeout: float = 120.0, wait: bool = True):
    """Start ``{name: (module, ros_args)}`` as processes, yield a :class:`Running` once they answer, stop them.

    ``module`` is ``planner_node`` or ``controller_node``; a ``namespace`` is added to every node's
    arguments and to the client's topic names. ``timeout`` covers the planner's first start, which
    compiles its kernels unless they are cached. The exit codes are in ``codes`` after the block.
    """
    log_dir = FilePath(log_dir or tempfile.mkdtemp(prefix="prrr_nodes_"))
    ns_args = ["-r", f"__ns:=/{namespace.strip('/')}"] if namespace.strip("/") else []
    with ExitStack() as stack:
        procs, logs = {}, {}
        for name, (module, ros_args) in nodes.items():
            logs[name] = log_dir / f"{name}.log"
            handle = stack.enter_context(open(logs[name], "w"))
            procs[name] = start_node(module, *ns_args, *ros_args, domain_id=domain_id, log=handle)
        client = PlannerClient(namespace=namespace, name=f"prrr_client_{namespace.strip('/') or 'root'}_{os.getpid()}")
        running = Running(client, procs, logs)
        try:
            modules = {m for m, _ in nodes.values()}
            if wait and not client.wait_for_nodes(planner="planner_node" in modules,
                                                  controller="controller_node" in modules, timeout=timeout):
                raise RuntimeError("the nodes did not come up: " + " | ".join(
                    f"{n}: {running.log(n)[-2000:]}" for n in nodes))
            yield running
        finally:
            client.close()
            running.codes.update({name: stop(proc) for name, proc in procs.items()})


@dataclass
class Inbox:
    """Messages received on one topic, with their arrival times (time.monotonic)."""

    messages: list = field(default_factory=list)
    times: list = field(default_factory=list)
    event: threading.Condition = field(default_factory=threading.Condition)

    def add(self, msg) -> None:
        with self.event:
            self.messages.append(msg)
            self.times.append(time.monotonic())
            self.event.notify_all()

    def wait_for(self, predicate, timeout: float, since: int = 0):
        """The first message from index ``since`` on for which ``predicate`` holds, or None after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        seen = since
        with self.event:
            while True:
                for i in range(seen, len(self.messages)):
                    if predicate(self.messages[i]):
                        return self.messages[i]
                seen = len(self.messages)
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.event.wait(left)


class PlannerClient:
    """A node in its own Context talking to ``prrr_planner`` and ``prrr_controller`` over topics."""

    def __init__(self, planner: str = "prrr_planner", controller: str = "prrr_controller",
                 frame_id: str = "prrr_base", name: str = "prrr_client", namespace: str = ""):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.frame_id = frame_id
        ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
        self.namespace = ns
        self.planner, self.controller = planner, controller
        self.path_status = protocol.status_name(f"{ns}/{planner}", protocol.PATH_STATUS)
        self.node_status = protocol.status_name(f"{ns}/{planner}", protocol.NODE_STATUS)
        self.controller_status_name = protocol.status_name(f"{ns}/{controller}", protocol.EXECUTION_STATUS)
        self.inbox = defaultdict(Inbox)
        self.subscriptions = {}
        self.path_pub = self.node.create_publisher(Path, f"{ns}/{planner}/path", EVERYTHING)
        self.trajectory_pub = self.node.create_publisher(JointTrajectory, f"{ns}/{controller}/joint_trajectory",
                                                         TRAJECTORIES)
        self._sub(JointState, f"{ns}/{planner}/redundant_actuators", "actuators", LATCHED)
        # What the client observes it must see whole (no message dropped by a full history while it is busy).
        self._sub(JointTrajectory, f"{ns}/{controller}/joint_trajectory", "trajectory", EVERYTHING)
        # The same as CDR bytes: arrival times without this client's own deserialization (latency figures).
        self.subscriptions["trajectory_raw"] = self.node.create_subscription(
            JointTrajectory, f"{ns}/{controller}/joint_trajectory", self.inbox["trajectory_raw"].add, EVERYTHING,
            raw=True)
        self._sub(DiagnosticArray, "/diagnostics", "diagnostics", EVERYTHING)
        self._sub(PoseStamped, f"{ns}/{controller}/end_effector_pose", "pose", EVERYTHING)
        self._sub(JointState, f"{ns}/joint_states", "joint_states", EVERYTHING)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin.start()
        self._stamp = 0

    def _sub(self, kind, topic, key, qos):
        self.subscriptions[key] = self.node.create_subscription(kind, topic, self.inbox[key].add, qos)

    def _matched(self, planner: bool, controller: bool) -> bool:
        subs = self.subscriptions
        diagnostics = int(planner) + int(controller)
        ok = subs["diagnostics"].get_publisher_count() >= diagnostics
        if planner:
            ok &= (self.path_pub.get_subscription_count() >= 1 and subs["actuators"].get_publisher_count() >= 1
                   and subs["trajectory"].get_publisher_count() >= 1)
        if controller:
            readers = self.node.get_subscriptions_info_by_topic(self.trajectory_pub.topic_name)
            ok &= (any(i.node_name == self.controller for i in readers)
                   and self.trajectory_pub.get_subscription_count() >= 2      # the controller and our own reader
                   and subs["pose"].get_publisher_count() >= 1 and subs["joint_states"].get_publisher_count() >= 1)
        return bool(ok)

    def wait_for_nodes(self, planner: bool = True, controller: bool = True, timeout: float = 20.0,
                       since: int = 0) -> bool:
        """Wait until the nodes' endpoints and ours are matched both ways (DDS discovery takes seconds).

        Our own counts only prove that *we* discovered the nodes; a message sent before the other side
        has discovered us is lost (volatile topics). So this also waits for each node's 1 Hz status to
        report, from its side, at least the peers this client and the other node bring; ``since`` (a
        :meth:`mark`) ignores statuses from before it, e.g. from before a node was restarted. With both
        nodes it also waits until the planner has heard joint states for longer than its rest window, so a
        first path is not refused as "not enough joint states yet".
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._matched(planner, controller):
                break
            time.sleep(0.05)
        else:
            return False
        needs = []
        if planner:
            needs.append((self.node_status, {"path_publishers": 1, "joint_states_publishers": int(controller),
                                        "trajectory_subscribers": 1 + int(controller),
                                        "actuators_subscribers": 1, "diagnostics_subscribers": 1}))
        if controller:
            needs.append((self.controller_status_name, {"trajectory_publishers": 1 + int(planner),
                                              "joint_states_subscribers": 1 + int(planner),
                                              "pose_subscribers": 1 + int(planner)}))
        for name, least in needs:
            if self.status(name, lambda v, least=least: _counts_reach(v, least),
                            max(deadline - time.monotonic(), 0.0), since) is None:
                return False
        if planner and controller:
            # Matched is not heard: the planner tells a robot at rest only from joint states over its
            # rest window (0.1 s), so wait until its status shows it has some, then that long and more.
            if self.status(self.node_status, lambda v: "joint_states_behind_ms" in v,
                           max(deadline - time.monotonic(), 0.0), since) is None:
                return False
            time.sleep(HEARD_S)
        return True

    def publish_path(self, poses, frame_id: str | None = None, stamp_sec: int | None = None) -> tuple[int, int]:
        """Publish a path; returns its (sec, nanosec) stamp, unique per client, which the outcome names."""
        self._stamp += 1
        stamp = (self._stamp if stamp_sec is None else stamp_sec, 0)
        data = encode_path(np.asarray(poses, dtype=float).reshape(-1, 3), self.frame_id if frame_id is None
                           else frame_id, stamp)
        self.published_at = time.monotonic()        # just before it leaves: latency figures start here
        self.path_pub.publish(data)
        return stamp

    def status(self, name: str, predicate, timeout: float, since: int) -> dict | None:
        """The first status ``name`` (from diagnostics index ``since``) whose values satisfy ``predicate``.

        Returns its values plus ``message`` and ``level``, or None after ``timeout`` s.
        """
        found = []

        def match(arr):
            for s in arr.status:
                values = {**protocol.values_of(s), "message": s.message, "level": s.level}
                if s.name == name and predicate(values):
                    found.append(values)
                    return True
            return False

        return found[0] if self.inbox["diagnostics"].wait_for(match, timeout, since) is not None else None

    def outcome(self, stamp: tuple[int, int], timeout: float = 10.0) -> dict | None:
        """The planner's diagnostics values for the path with ``stamp``, or None."""
        key = protocol.stamp_key(*stamp)
        return self.status(self.path_status, lambda v: v.get(protocol.PATH_STAMP) == key, timeout, 0)

    def outcomes(self, stamp: tuple[int, int]) -> list[dict]:
        key = protocol.stamp_key(*stamp)
        with self.inbox["diagnostics"].event:
            statuses = [protocol.values_of(s) for arr in self.inbox["diagnostics"].messages for s in arr.status]
        return [v for v in statuses if v.get(protocol.PATH_STAMP) == key]

    def mark(self) -> int:
        """The number of diagnostics received so far: pass it as ``since`` to look only at newer ones."""
        with self.inbox["diagnostics"].event:
            return len(self.inbox["diagnostics"].messages)

    def controller_status(self, predicate, timeout: float = 30.0, since: int = 0) -> dict | None:
        """The first controller status (from diagnostics index ``since``) whose values satisfy ``predicate``."""
        return self.status(self.controller_status_name, predicate, timeout, since)

    def close(self) -> None:
        self.executor.shutdown()
        self._spin.join(timeout=2.0)            # before the node's handles go: the spin thread may still use them
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _counts_reach(values: dict, least: dict) -> bool:
    """Whether a node status reports at least ``least[key]`` matched peers for every key."""
    try:
        return all(int(values[key]) >= n for key, n in least.items())
    except (KeyError, ValueError):
        return False
