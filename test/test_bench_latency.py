"""bench_latency's lean client against the floor echo node, over real DDS (loopback, own domain id).

Only that the round trips complete and what comes back is the echo's bytes; timing is the benchmark's.
"""

from __future__ import annotations

import os
import signal
import subprocess

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from prrr_planner.nodes.cdr import decode_trajectory_arrays, encode_path  # noqa: E402
from prrr_planner.tools import echo_node  # noqa: E402
from prrr_planner.tools.bench_latency import LeanClient, wait_ready, warm  # noqa: E402
from prrr_planner.tools.paths import circle  # noqa: E402


def echo(domain_id, tmp_path, namespace, answer=None):
    log = tmp_path / f"{namespace.strip('/')}.log"
    with open(log, "w") as handle:
        proc = echo_node.start(domain_id, handle, answer, namespace)
    wait_ready({"echo": proc}, {"echo": log}, 30.0)
    return proc, log


def stopped(proc, sig) -> int | None:
    """The exit code after ``sig``; None (and the process killed) if it is still running after 10 s."""
    proc.send_signal(sig)
    try:
        return proc.wait(10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_lean_client_round_trips_through_the_echo_node(domain_id, tmp_path, sig):
    ns = f"/echo_test_{os.getpid()}_{int(sig)}"
    answer = tmp_path / "answer.cdr"
    answer.write_bytes(echo_node.fixed_trajectory(7))
    proc, log = echo(domain_id, tmp_path, ns, answer)
    client = None
    try:
        client = LeanClient([ns], name="test_lean_client")
        assert client.wait_matched(ns, 30.0), log.read_text()
        paths = [encode_path(circle((0.6, 0.5), 0.1, 20), "prrr_base", (i + 1, 0)) for i in range(6)]
        # Matched on our side is not matched on the echo's: the benchmark's warm-up, until one came back.
        warm(client, ns, paths[:1], 30.0)
        before = len(client.targets[ns].arrivals)
        trips = [client.trip(ns, data, 10.0) for data in paths[1:]]
        assert all(t is not None and t.latency_ms > 0 for t in trips), trips
        assert len(client.targets[ns].arrivals) == before + 5
        assert client.targets[ns].last == answer.read_bytes()
        assert len(decode_trajectory_arrays(client.targets[ns].last).times) == 7
    finally:
        if client is not None:
            client.close()
        rc = stopped(proc, sig)
    assert rc == 0, log.read_text()
    assert "Traceback" not in log.read_text()


def test_bench_idle_reads_each_process_s_own_cpu_time():
    import subprocess
    import sys

    from prrr_planner.tools.bench_idle import measure
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    resting = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        spent, wall = measure({"busy": busy, "resting": resting}, 0.5)
    finally:
        busy.kill()
        resting.kill()
    assert wall >= 0.5
    assert spent["busy"] > 0.1 and spent["resting"] < spent["busy"] / 5


def test_node_code_names_the_checkout_the_node_processes_import(tmp_path, monkeypatch):
    # python -m runs the current directory's prrr_planner first: a benchmark must say which code it timed.
    from prrr_planner.nodes.client import node_code
    other = tmp_path / "prrr_planner"
    other.mkdir()
    (other / "__init__.py").write_text("")
    monkeypatch.chdir(tmp_path)
    assert node_code() == str(other)
