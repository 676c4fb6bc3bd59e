"""config/planner.yaml applies to the nodes under any namespace: edited values are read back from them."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from prrr_planner.nodes.client import start_node, stop  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NAMESPACE = "/robot3"
# Values that differ from the shipped defaults, so reading them back proves the file was applied.
EDITS = {"prrr_planner": {"swarm_size": 23, "time_budget_ms": 40.0},
         "prrr_controller": {"max_waypoints": 1234}}


@pytest.fixture(scope="module")
def domain_id() -> int:
    # scripts/test.sh sets a distinct ROS_DOMAIN_ID per run; alone, pick one so parallel runs never meet.
    return int(os.environ.get("ROS_DOMAIN_ID") or np.random.default_rng().integers(5, 95))


def _edited_params_file(path: Path) -> dict:
    """Write config/planner.yaml with EDITS applied to ``path``; returns what the nodes should report."""
    params = yaml.safe_load((ROOT / "config" / "planner.yaml").read_text())
    expected = {}
    for node, edits in EDITS.items():
        values = params[f"/**/{node}"]["ros__parameters"]
        assert set(edits) <= set(values), f"config/planner.yaml lacks {set(edits) - set(values)} for {node}"
        values.update(edits)
        expected[node] = values
    path.write_text(yaml.safe_dump(params))
    return expected


@pytest.fixture(scope="module")
def client_node(domain_id):
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("prrr_params_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _read_parameters(client_node, target: str, names: list[str], proc, log: Path) -> dict:
    node, executor = client_node
    params = AsyncParameterClient(node, target)     # its service clients go with the node
    ready = params.wait_for_services(timeout_sec=40.0)
    assert ready, (f"{target}'s parameter services did not appear (process exit code {proc.poll()}):\n"
                   f"{log.read_text()}")
    future = params.get_parameters(names)
    executor.spin_until_future_complete(future, timeout_sec=10.0)
    assert future.done(), f"{target} did not answer get_parameters"
    return {name: parameter_value_to_python(value) for name, value in zip(names, future.result().values)}


def test_namespaced_nodes_take_their_values_from_an_edited_copy(tmp_path, domain_id, client_node):
    """Both sections of the file apply to /robot3/prrr_planner and /robot3/prrr_controller."""
    params_file = tmp_path / "planner.yaml"
    expected = _edited_params_file(params_file)
    logs = {node: tmp_path / f"{node}.log" for node in EDITS}
    procs = {}
    try:
        for node, module in (("prrr_planner", "planner_node"), ("prrr_controller", "controller_node")):
            with logs[node].open("w") as log:
                procs[node] = start_node(module, "-r", f"__ns:={NAMESPACE}", "--params-file", str(params_file),
                                         domain_id=domain_id, log=log)
        for node in EDITS:
            # The edited values, and an unedited one to show the rest of the file came along.
            names = [*EDITS[node], "frame_id"]
            got = _read_parameters(client_node, f"{NAMESPACE}/{node}", names, procs[node], logs[node])
            assert got == {name: expected[node][name] for name in names}, node
    finally:
        for proc in procs.values():
            stop(proc)
