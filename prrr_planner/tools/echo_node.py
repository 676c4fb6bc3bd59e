"""echo_node: the latency floor. A raw nav_msgs/Path in, fixed pre-serialized JointTrajectory bytes out.

It listens where the planner listens (``prrr_planner/path``, relative) and answers where the planner
answers (``prrr_controller/joint_trajectory``, relative), so a client measures it exactly as it measures
the planner; start it in its own namespace (``--ros-args -r __ns:=/floor``) next to a running planner.
It does nothing per message but hand the same bytes to DDS: what is left is rclpy's executor and DDS
on both sides, the floor under any Python node. A benchmark tool, not a node of the package's contract.

    python -m prrr_planner.tools.echo_node [--points N | --bytes FILE] [--ros-args -r __ns:=/floor]
"""

from __future__ import annotations

import argparse
import gc
import signal
import subprocess
import sys
import threading
from pathlib import Path as FilePath

import numpy as np
import rclpy
from nav_msgs.msg import Path
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from trajectory_msgs.msg import JointTrajectory

from prrr_planner.nodes.cdr import encode_joint_trajectory
from prrr_planner.nodes.common import PATHS, TRAJECTORIES

STOP_POLL_S = 0.1         # longest wait between checks for a stop signal [s]
JOINTS = ("prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3")


def fixed_trajectory(points: int) -> bytes:
    """CDR bytes of a JointTrajectory with ``points`` points of six joints (positions and velocities), 10 ms apart."""
    times = 0.01 * np.arange(1, points + 1)
    positions = np.linspace(0.0, 0.1, points)[:, None] * np.ones(len(JOINTS))
    return encode_joint_trajectory(JOINTS, times, positions, np.zeros_like(positions), "prrr_base")


class EchoNode(Node):
    """Publishes ``answer`` (CDR bytes) once for every path received; nothing else."""

    def __init__(self, answer: bytes, **kwargs):
        super().__init__("prrr_echo", **kwargs)
        self.answer = answer
        self.received = 0
        self.pub = self.create_publisher(JointTrajectory, "prrr_controller/joint_trajectory", TRAJECTORIES)
        self.sub = self.create_subscription(Path, "prrr_planner/path", self._on_path, PATHS, raw=True)
        self.get_logger().info(f"ready: paths on {self.sub.topic_name}, {len(answer)} bytes back on "
                               f"{self.pub.topic_name}")

    def _on_path(self, data: bytes) -> None:
        self.pub.publish(self.answer)
        self.received += 1


def start(domain_id: int, log, answer: FilePath | None = None, namespace: str = "/floor") -> subprocess.Popen:
    """This node as a process in ``namespace`` (output to the file ``log``), answering with ``answer``'s bytes."""
    from prrr_planner.nodes.client import ros_environment
    cmd = [sys.executable, "-m", "prrr_planner.tools.echo_node", *(["--bytes", str(answer)] if answer else []),
           "--ros-args", "-r", f"__ns:={namespace}"]
    return subprocess.Popen(cmd, env=ros_environment(domain_id), stdout=log, stderr=subprocess.STDOUT)


def parse(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="echo_node", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--points", type=int, default=300, help="points of the fixed trajectory (default 300)")
    group.add_argument("--bytes", type=FilePath, default=None, help="send this file's CDR bytes instead")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ros_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = parse(argv[1:ros_at])
    answer = args.bytes.read_bytes() if args.bytes else fixed_trajectory(args.points)
    # Our own handlers and a bounded wait, not rclpy's: with rclpy's, a SIGTERM now and then left the
    # process blocked in rcl_wait for good; a Python handler runs as soon as the wait returns.
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=[argv[0], *argv[ros_at:]], signal_handler_options=SignalHandlerOptions.NO)
    node = EchoNode(answer)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    gc.freeze()                       # start-up objects never reach a collection: no pause in the answers
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_POLL_S)
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
