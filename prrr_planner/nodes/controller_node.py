"""controller_node (node ``prrr_controller``): a simulated 3(P)RRR with the joint_trajectory_controller contract.

Topics (relative names resolve in the node's namespace)
------
~/joint_trajectory (trajectory_msgs/JointTrajectory, in): all six joints, strictly increasing times; a
    header stamp > 0 is the absolute time it takes over, 0 = now.
joint_states (sensor_msgs/JointState, out): all six joints at ``rate_hz``, stamped with the time they hold at.
~/end_effector_pose (geometry_msgs/PoseStamped, out): the platform pose by forward kinematics.
~/robot_markers (visualization_msgs/MarkerArray, out, latched): the robot (rails, links, platform), ~20 Hz
    while it moves.
/diagnostics (diagnostic_msgs/DiagnosticArray, out): ``<node>: execution`` — one status per trajectory
    (accepted or refused, with its stamp and reason), one when it is done, and 1 Hz with state, tracking
    error, lowest dexterity met and the matched peers on every topic.

Trajectories are validated off the executor thread, in arrival order, so ``joint_states`` never
stalls: names, sizes, finite values, times, limits (here), then the take-over rule and the continuous
motion as it will be executed (``core/execution/simulated_robot.py``, which also holds the execution
step). A valid one takes over at its stamp and the motion running until then goes on (the keep-until-stamp
rule of ROS 1 and of Rolling's ``allow_trajectory_replacement``; Jazzy's joint_trajectory_controller
replaces at receipt instead, see README "Next to a real robot"). If execution ever fails the robot holds
its last assembled state, and the next valid trajectory is accepted from there.
"""

from __future__ import annotations

import queue
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from prrr_planner.core.execution.simulated_robot import Refused, SimulatedRobot, Snapshot, Step
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.nodes import protocol
from prrr_planner.nodes.cdr import decode_joint_trajectory, encode_joint_state
from prrr_planner.nodes.common import (
    COMMANDS,
    LATCHED,
    TRAJECTORIES,
    Diagnostics,
    Param,
    SetupWatch,
    declare,
    help_text,
    robot_id,
    stamp_key_of,
    warm_up_kernels,
)
from prrr_planner.nodes.conversions import MessageError, pose_msg
from prrr_planner.nodes.markers import robot_markers
from prrr_planner.nodes.spin import run
from prrr_planner.resources import default_robot_yaml

__all__ = ["PARAMETERS", "TOPICS", "ControllerNode", "main", "robot_markers"]
MARKER_RATE_HZ = 20.0         # robot markers while it moves

PARAMETERS = {
    "robot_config": Param("", "robot.yaml path; '' = the shipped one", read_only=True),
    "rate_hz": Param(100.0, "execution and joint_states rate [Hz]", 1.0, 1000.0, read_only=True),
    "frame_id": Param("prrr_base", "frame of the pose and marker outputs"),
    "max_waypoints": Param(25_000, "longest accepted trajectory [points]; bounds the validation work", 2,
                           10_000_000),
    "robot_id": Param("", "this robot's name in diagnostics (hardware_id); '' = the namespace, or 'prrr'",
                      read_only=True),
}
TOPICS = [("in", "~/joint_trajectory", "trajectory_msgs/JointTrajectory"),
          ("out", "joint_states", "sensor_msgs/JointState"),
          ("out", "~/end_effector_pose", "geometry_msgs/PoseStamped"),
          ("out", "~/robot_markers", "visualization_msgs/MarkerArray"),
          ("out", "/diagnostics", "diagnostic_msgs/DiagnosticArray")]


class ControllerNode(Node):
    """The simulated controller; see the module docstring for its interface."""

    def __init__(self, **kwargs):
        super().__init__("prrr_controller", **kwargs)
        values = declare(self, PARAMETERS)
        self.robot = Robot.from_yaml(values["robot_config"] or str(default_robot_yaml()))
        self.sim = SimulatedRobot(self.robot)
        self.names = self.robot.config.joint_names
        self.lower, self.upper = self.robot.config.joint_limits()
        self.refused = 0
        self._ticks = 0

        self.diagnostics = Diagnostics(self, robot_id(self, values["robot_id"]))
        self.pub_joints = self.create_publisher(JointState, "joint_states", COMMANDS)
        self.pub_pose = self.create_publisher(PoseStamped, "~/end_effector_pose", COMMANDS)
        self.pub_markers = self.create_publisher(MarkerArray, "~/robot_markers", LATCHED)
        self.sub_trajectory = self.create_subscription(JointTrajectory, "~/joint_trajectory", self._on_trajectory,
                                                       TRAJECTORIES, raw=True)
        self._inbox: queue.Queue = queue.Queue()
        self._validator = threading.Thread(target=self._validate_loop, name="prrr_controller_validator", daemon=True)
        self._validator.start()
        self.rate_hz = values["rate_hz"]
        # Joint states come from a thread of their own, not from an executor timer: the executor also
        # takes trajectories, parameter requests and the 1 Hz status, and nothing of that may delay a tick.
        self._stop = threading.Event()
        self._ticker = threading.Thread(target=self._tick_loop, name="prrr_controller_ticks", daemon=True)
        self._setup = SetupWatch(self, PARAMETERS)
        self.create_timer(1.0, self._diagnose)
        self.add_on_set_parameters_callback(self._on_parameters)
        self._publish_markers(self.sim.snapshot())
        # The validation runs the planner's motion-check kernels: compile (first start) or load them now.
        warm_up_kernels(self.get_logger(), RedundancyPlanner.warm_up)
        self._ticker.start()
        self.get_logger().info(f"ready: {len(self.names)} joints, home pose {self.sim.pose.tolist()}; trajectories "
                               f"on {self.sub_trajectory.topic_name}, joint states on {self.pub_joints.topic_name}")

    def _on_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "frame_id" and (not isinstance(p.value, str) or not p.value):
                reason = "frame_id must be a non-empty frame name"
                self.get_logger().warning(f"parameter change refused: {reason}")
                self.diagnostics.report(protocol.EXECUTION_STATUS, "warn", f"parameter change refused: {reason}",
                                        self._values())
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # -- commands ---------------------------------------------------------------------------------
    def _on_trajectory(self, data: bytes) -> None:
        self._inbox.put(data)                  # CDR bytes, decoded and validated in arrival order off this thread

    def _validate_loop(self) -> None:
        while True:
            data = self._inbox.get()
            if data is None:
                return
            try:
                self._accept(data)
            except (MessageError, Refused) as exc:
                self._refuse(data, str(exc))
            except Exception as exc:            # never let one message take the controller down
                self._refuse(data, f"internal error {type(exc).__name__}: {exc}")

    def _refuse(self, data: bytes, reason: str) -> None:
        self.refused += 1
        self.get_logger().error(f"trajectory refused: {reason}")
        self.diagnostics.report(protocol.EXECUTION_STATUS, "error", f"trajectory refused: {reason}",
                                {**self._values(), **protocol.refused_values(stamp_key_of(data))})

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _accept(self, data: bytes) -> None:
        cmd = decode_joint_trajectory(data, self.names, self.lower, self.upper,
                                      self.get_parameter("max_waypoints").value)
        given = ~np.isnan(cmd.velocities).all(axis=1)
        if given.any() and not given.all():
            raise MessageError("give velocities for every point or for none")
        with_acc = ~np.isnan(cmd.accelerations).all(axis=1)
        if with_acc.any() and not (with_acc.all() and given.all()):
            raise MessageError("give accelerations for every point (with velocities) or for none")
        accepted = self.sim.accept(cmd.stamp[0] * protocol.NS_PER_S + cmd.stamp[1], cmd.times, cmd.positions,
                                   cmd.velocities if given.all() else None, self._now_ns,
                                   accelerations=cmd.accelerations if with_acc.all() else None)
        times = accepted.trajectory.times
        answer = protocol.accepted_values(stamp_key_of(data), accepted.start_ns, accepted.now_ns)
        self.diagnostics.report(protocol.EXECUTION_STATUS, "ok", f"accepted {len(times)} waypoints over "
                                f"{times[-1]:.3f} s", {**self._values(), **answer})

    # -- execution --------------------------------------------------------------------------------
    def _tick_loop(self) -> None:
        """Tick at ``rate_hz`` on the monotonic clock until the node is destroyed (late ticks are not repeated)."""
        period, due = 1.0 / self.rate_hz, time.monotonic()
        while not self._stop.is_set():
            due += period
            left = due - time.monotonic()
            if left > 0.0:
                self._stop.wait(left)
            else:
                due = time.monotonic()          # behind (a loaded machine): the next tick is one period on
            if self._stop.is_set() or not self.context.ok():
                return
            try:
                self._tick()
            except Exception as exc:            # a tick that fails must not end the joint states
                if not self.context.ok():       # shutting down: publishing on a closed context fails
                    return
                self.get_logger().error(f"tick: internal error {type(exc).__name__}: {exc}",
                                        throttle_duration_sec=5.0)

    def _tick(self) -> None:
        now = self._now_ns()
        step = self.sim.step(now)
        snap = self.sim.snapshot()
        if step is Step.FAILED:
            self.get_logger().error(snap.reason)
            self.diagnostics.report(protocol.EXECUTION_STATUS, "error", snap.reason, self._values(snap))
        elif step is Step.DONE:
            self.diagnostics.report(protocol.EXECUTION_STATUS, "ok", "trajectory done", self._values(snap))
            self._publish_markers(snap)
        stamp = Time(sec=now // protocol.NS_PER_S, nanosec=now % protocol.NS_PER_S)
        self.pub_joints.publish(encode_joint_state(self.names, snap.joints, snap.velocities, "", stamp))
        ps = PoseStamped(pose=pose_msg(snap.pose))
        ps.header.stamp, ps.header.frame_id = stamp, self.get_parameter("frame_id").value
        self.pub_pose.publish(ps)
        self._ticks += 1
        if snap.state == "executing" and self._ticks % max(int(round(self.rate_hz / MARKER_RATE_HZ)), 1) == 0:
            self._publish_markers(snap)

    def _publish_markers(self, snap: Snapshot) -> None:
        self.pub_markers.publish(robot_markers(self.robot, snap.pose, snap.joints, self.get_parameter("frame_id").value,
                                               self.get_clock().now().to_msg()))

    def _values(self, snap: Snapshot | None = None) -> dict:
        s = self.sim.snapshot() if snap is None else snap
        return {"state": s.state, "reason": s.reason, "pose": " ".join(f"{v:.9f}" for v in s.pose),
                "max_tracking_error_m": f"{s.max_tracking_error:.3e}", "min_dexterity": f"{s.min_dexterity:.4f}",
                "trajectories_executed": s.executed, "trajectories_accepted": s.accepted,
                "trajectories_refused": self.refused}

    def _diagnose(self) -> None:
        """The 1 Hz status, with each endpoint's own count of matched peers (see planner_node)."""
        values = self._values()
        problems = self._setup.problems()
        level = "error" if values["state"] == "error" else "warn" if problems else "ok"
        self.diagnostics.report(protocol.EXECUTION_STATUS, level, values["state"], {
            **values, **problems, "trajectory_publishers": self.sub_trajectory.get_publisher_count(),
            "joint_states_subscribers": self.pub_joints.get_subscription_count(),
            "pose_subscribers": self.pub_pose.get_subscription_count()})

    def destroy_node(self):
        self._stop.set()
        self._inbox.put(None)
        if self._ticker.is_alive():
            self._ticker.join(timeout=2.0)
        self._validator.join(timeout=2.0)
        return super().destroy_node()


HELP = help_text("controller_node", "A simulated 3(P)RRR that executes joint trajectories like a "
                 "joint_trajectory_controller (validated, stamped take-over).", PARAMETERS, TOPICS)


def main(args=None) -> int:
    return run(ControllerNode, "prrr_controller", (ValueError, ParameterException, InvalidParameterTypeException),
               args, HELP)


if __name__ == "__main__":
    raise SystemExit(main())
