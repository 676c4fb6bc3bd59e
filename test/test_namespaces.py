"""Several robots on one ROS graph: root, /robot1 and /robot2, each a planner and a controller (real DDS).

A path sent to one robot's planner must move that robot's controller and no other, and each planner must
take its state from its own controller only.
"""

from __future__ import annotations

import os
import time
from contextlib import ExitStack

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from prrr_planner.nodes.client import running_nodes  # noqa: E402
from prrr_planner.tools.paths import circle  # noqa: E402

FAST = ["-p", "time_budget_ms:=20000.0", "-p", "stagnation:=25", "-p", "cartesian_speed_mps:=1.0",
        "-p", "reconfiguration_speed_mps:=0.5"]
ROBOTS = ("", "robot1", "robot2")


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    domain = int(os.environ.get("ROS_DOMAIN_ID") or int(time.time() * 1000) % 90 + 5)
    nodes = {"planner": ("planner_node", FAST), "controller": ("controller_node", [])}
    with ExitStack() as stack:
        runs = {ns: stack.enter_context(running_nodes(nodes, domain_id=domain, namespace=ns,
                                                      log_dir=tmp_path_factory.mktemp(ns or "root")))
                for ns in ROBOTS}
        yield runs
    for ns, run in runs.items():
        assert run.codes == {"planner": 0, "controller": 0}, (ns, run.codes, run.log("planner"))


def at_rest(client, timeout: float = 10.0) -> np.ndarray:
    """The joints once the last 10 joint states (100 ms) are one position: the robot stands still.

    The "trajectory done" status and the joint states are two topics; the last joint state read when the
    status arrives can still be on the final approach (CI: 3e-8 m before the end).
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        last = [np.array(m.position) for m in client.inbox["joint_states"].messages[-10:]]
        if len(last) == 10 and all(np.array_equal(p, last[-1]) for p in last):
            return last[-1]
        time.sleep(0.02)
    raise AssertionError(f"joint states still changing after {timeout} s")


def test_each_path_moves_only_its_own_robot(robots):
    for run in robots.values():
        c = run.client
        assert c.controller_status(lambda v: v["state"] in ("idle", "done"), 20.0, since=c.mark()) is not None
    for target, run in robots.items():
        before = {ns: at_rest(r.client) for ns, r in robots.items()}
        marks = {ns: len(r.client.inbox["joint_states"].messages) for ns, r in robots.items()}
        client = run.client
        mark = client.mark()
        out = client.outcome(client.publish_path(circle((0.6 + 0.02 * len(target), 0.45), 0.05, 30)), timeout=60.0)
        assert out is not None and out["status"] == "ok", (target, out)
        done = client.controller_status(lambda v: v["message"] == "trajectory done", 30.0, since=mark)
        assert done is not None, target
        for ns, other in robots.items():
            states = other.client.inbox["joint_states"].messages[marks[ns]:]
            assert states, ns
            moved = max(np.abs(np.array(m.position) - before[ns]).max() for m in states)
            if ns == target:
                assert moved > 1e-3, (target, ns)
                end = np.array(done["pose"].split(), dtype=float)
                at_end = other.client.inbox["pose"].wait_for(
                    lambda m, e=end: np.hypot(m.pose.position.x - e[0], m.pose.position.y - e[1]) < 1e-9, 5.0)
                assert at_end is not None and np.hypot(end[0] - 0.65 - 0.02 * len(target), end[1] - 0.45) < 1e-6
            else:
                assert moved == 0.0, f"a path for '{target or '/'}' moved '{ns or '/'}'"


def test_each_planner_hears_exactly_one_robot(robots):
    for ns, run in robots.items():
        c = run.client
        status = c.status(c.node_status, lambda v: "joint_states_publishers" in v, 10.0, c.mark())
        assert status is not None, ns
        assert int(status["joint_states_publishers"]) == 1, (ns, status)
        arr = c.inbox["diagnostics"].wait_for(
            lambda a, n=c.controller_status_name: any(s.name == n for s in a.status), 10.0, 0)
        hardware = {s.hardware_id for s in arr.status if s.name == c.controller_status_name}
        assert hardware == {ns or "prrr"}, (ns, hardware)
