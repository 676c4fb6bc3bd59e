"""The planner against Jazzy's joint_trajectory_controller model over each hardware model, over DDS.

Each test starts planner_node and controller_node as processes (loopback DDS, the module's domain id),
sends a few paths and checks what the robot did with the independent execution check
(:mod:`prrr_planner.tools.execution_check`): every ok path executed as planned (joint states on the
message's motion, the end at the path's last pose by our own forward kinematics), no error path moving
the robot. Cases: each hardware model (ideal, lag 10 ms, mock velocities, position-only state), a 20 Hz
stream while moving, late arrival (``receipt_delay_ms``), a clock offset (``clock_offset_ms``) and a
controller stalled by SIGSTOP mid-motion.
"""

from __future__ import annotations

import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROBOT_YAML

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from sensor_msgs.msg import JointState  # noqa: E402

from prrr_planner.core.kinematics.config import load_robot_config  # noqa: E402
from prrr_planner.nodes import protocol  # noqa: E402
from prrr_planner.nodes.client import running_nodes  # noqa: E402
from prrr_planner.nodes.common import EVERYTHING  # noqa: E402
from prrr_planner.tools.loop_closure_fk import Geometry  # noqa: E402
from prrr_planner.tools.paths import circle  # noqa: E402
from prrr_planner.tools.soak.executed import check_recording  # noqa: E402
from prrr_planner.tools.soak.faults import controller_parameters  # noqa: E402

GEOMETRY = Geometry.from_config(load_robot_config(ROBOT_YAML))
PLANNER = ["-p", "seed:=4"]
NS = 1_000_000_000


def line(center, half: float, angle: float, n: int = 12) -> np.ndarray:
    """A straight path of length 2 ``half`` (m) through ``center`` at ``angle`` (rad), yaw 0: (n, 3)."""
    s = np.linspace(-1.0, 1.0, n)[:, None]
    xy = np.asarray(center) + s * half * np.array([np.cos(angle), np.sin(angle)])
    return np.column_stack([xy, np.zeros(n)])


class Robot:
    """The nodes, a client, and what it recorded for the execution check."""

    def __init__(self, run):
        self.run, self.client = run, run.client
        self.joint_states: list[bytes] = []
        client = self.client
        self._sub = client.node.create_subscription(JointState, f"{client.namespace}/joint_states",
                                                    self.joint_states.append, EVERYTHING, raw=True)
        self.execution_status = protocol.status_name(f"{client.namespace}/{client.planner}",
                                                     protocol.EXECUTION_STATUS)
        self.sent: dict[str, np.ndarray] = {}

    def send(self, poses) -> str:
        key = protocol.stamp_key(*self.client.publish_path(poses))
        self.sent[key] = np.asarray(poses)[-1]
        return key

    def outcome(self, key: str, timeout: float = 30.0) -> dict:
        sec, nsec = key.split(".")
        out = self.client.outcome((int(sec), int(nsec)), timeout=timeout)
        assert out is not None, f"no outcome for path {key}: {self.run.log('planner')[-3000:]}"
        return out

    def settle(self, extra_s: float = 0.6, at_most_s: float = 30.0) -> None:
        """Wait until the last trajectory published has ended, + ``extra_s``."""
        from prrr_planner.tools.execution_check import trajectory_from_message
        raw = self.client.inbox["trajectory_raw"].messages
        if raw:
            end = trajectory_from_message(raw[-1]).end_ns
            time.sleep(min(max((end - time.time_ns()) / NS + extra_s, 0.0), at_most_s))

    def recording(self):
        """What :func:`~prrr_planner.tools.soak.executed.check_recording` reads, from this client's inboxes."""
        with self.client.inbox["diagnostics"].event:
            arrays = list(self.client.inbox["diagnostics"].messages)
        outcomes, executions = {}, {}
        for arr in arrays:
            for s in arr.status:
                v = protocol.values_of(s)
                if s.name == self.client.path_status and v.get(protocol.PATH_STAMP) in self.sent:
                    outcomes.setdefault(v[protocol.PATH_STAMP], []).append((0.0, v))
                elif s.name == self.execution_status:
                    executions.setdefault(v.get(protocol.PATH_SEQ, ""), []).append(v)
        with self.client.inbox["trajectory_raw"].event:
            trajectories = [(0.0, bytes(d)) for d in self.client.inbox["trajectory_raw"].messages]
        return SimpleNamespace(sent=dict(self.sent), outcomes=outcomes, executions=executions, warm=None,
                               last_poses=dict(self.sent), trajectories=trajectories,
                               joint_states=list(self.joint_states))

    def check(self) -> dict:
        return check_recording(self.recording(), GEOMETRY)


def _robot(domain_id, tmp_path, controller_args=()):
    params = [a for p in controller_args for a in ("-p", p)]
    nodes = {"planner": ("planner_node", PLANNER), "controller": ("controller_node", params)}
    return running_nodes(nodes, domain_id=domain_id, log_dir=tmp_path)


def _all_executed(figures: dict, ok: int) -> None:
    """Every ok path executed as planned and no error path moved the robot.

    Judged by the joint states of on-time controller cycles: on this shared 2-core machine the
    controller's loop is sometimes 30-50 ms late, and its joint stands still meanwhile (a fact of the
    test machine's load, which the soak reports apart), not of the planner's plan.
    """
    assert figures["ok_outcomes"] == ok and figures["ok_checked"] == ok, figures
    assert figures["ok_executed_on_time_states"] == ok, figures["ok_failure_examples"]
    assert figures["error_paths_moved"] == 0, figures["error_moved_examples"]


@pytest.mark.parametrize("hardware", ["ideal", "lag", "mock", "position"])
def test_paths_are_executed_as_planned_on_each_hardware(domain_id, tmp_path, hardware):
    with _robot(domain_id, tmp_path, controller_parameters(hardware)) as run:
        robot = Robot(run)
        first = robot.send(line((0.60, 0.45), 0.02, 0.3))
        assert robot.outcome(first)["status"] == "ok"
        time.sleep(0.15)                                  # mid-motion: the next path takes over from it
        second = robot.send(line((0.62, 0.46), 0.02, 2.0))
        assert robot.outcome(second)["status"] == "ok", robot.outcome(second)
        robot.settle()
        figures = robot.check()
        _all_executed(figures, 2)
        assert figures["ran_to_end"] == 1 and figures["final_pose_error_max"] < 1e-4


def test_a_20hz_stream_while_moving_is_executed_as_planned(domain_id, tmp_path):
    rng = np.random.default_rng(20)
    with _robot(domain_id, tmp_path, controller_parameters("lag")) as run:
        robot = Robot(run)
        keys = []
        for _ in range(20):
            c = (rng.uniform(0.55, 0.65), rng.uniform(0.40, 0.50))
            keys.append(robot.send(line(c, rng.uniform(0.01, 0.03), rng.uniform(0, np.pi))))
            time.sleep(0.05)
        outs = [robot.outcome(k) for k in keys]
        assert {o["status"] for o in outs} <= {"ok", "superseded"}, [o.get("reason") for o in outs]
        n_ok = sum(o["status"] == "ok" for o in outs)
        assert n_ok >= 3 and outs[-1]["status"] == "ok"
        robot.settle()
        _all_executed(robot.check(), n_ok)


def test_a_late_arrival_is_still_executed_as_planned(domain_id, tmp_path):
    with _robot(domain_id, tmp_path, ["receipt_delay_ms:=40.0"]) as run:
        robot = Robot(run)
        first = robot.send(line((0.60, 0.45), 0.02, 1.0))
        assert robot.outcome(first)["status"] == "ok"
        time.sleep(0.1)
        second = robot.send(line((0.61, 0.44), 0.02, 2.5))
        assert robot.outcome(second)["status"] == "ok"
        robot.settle()
        _all_executed(robot.check(), 2)


@pytest.mark.parametrize("offset_ms, refused", [(50.0, True), (5.0, False)])
def test_a_clock_offset_is_refused_beyond_max_clock_offset(domain_id, tmp_path, offset_ms, refused):
    with _robot(domain_id, tmp_path, [f"clock_offset_ms:={offset_ms}"]) as run:
        robot = Robot(run)
        key = robot.send(line((0.60, 0.45), 0.02, 0.7))
        out = robot.outcome(key)
        if refused:
            assert out["status"] == "error" and "clock" in out["reason"], out
            assert not run.client.inbox["trajectory_raw"].messages       # nothing was sent
        else:
            assert out["status"] == "ok", out
            robot.settle()
            _all_executed(robot.check(), 1)


def test_a_controller_stalled_mid_motion(domain_id, tmp_path):
    """SIGSTOP 1.5 s mid-motion, a path meanwhile, SIGCONT, a path after: no ok path off its motion, none moved."""
    with _robot(domain_id, tmp_path, controller_parameters("ideal")) as run:
        robot = Robot(run)
        first = robot.send(circle((0.6, 0.45), 0.04, 60))
        assert robot.outcome(first)["status"] == "ok"
        time.sleep(0.5)
        pid = run.procs["controller"].pid
        os.kill(pid, signal.SIGSTOP)
        try:
            during = robot.send(line((0.62, 0.46), 0.02, 0.4))
            time.sleep(1.5)
        finally:
            os.kill(pid, signal.SIGCONT)
        robot.outcome(during)
        time.sleep(1.0)
        after = robot.send(line((0.58, 0.44), 0.02, 1.9))
        out = robot.outcome(after)
        assert "did not send" not in out.get("reason", ""), out
        robot.settle()
        figures = robot.check()
        outs = {k: robot.outcome(k) for k in (first, during, after)}
        n_ok = sum(o["status"] == "ok" for o in outs.values())
        said = [(o["status"], o.get("reason", "")[:120]) for o in outs.values()]
        assert figures["ok_executed_on_time_states"] == n_ok, (figures["ok_failure_examples"], said)
        assert figures["error_paths_moved"] == 0, (figures["error_moved_examples"], said)
