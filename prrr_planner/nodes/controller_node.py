"""controller_node (node ``prrr_controller``): Jazzy's joint_trajectory_controller over a hardware model.

Topics (relative names resolve in the node's namespace)
------
~/joint_trajectory (trajectory_msgs/JointTrajectory, in): JTC's topic interface. A message is validated
    by JTC's rules and, if valid, replaces the running trajectory at the next update, whatever its stamp.
joint_states (sensor_msgs/JointState, out): as joint_state_broadcaster publishes them, at ``update_rate``,
    stamped with the controller's clock: NaN velocities without a velocity state interface, NaN efforts.
~/end_effector_pose (geometry_msgs/PoseStamped, out): the platform pose, forward kinematics of the
    hardware's true joint positions, at ``update_rate`` while they change and 10 Hz at rest.
~/robot_markers (visualization_msgs/MarkerArray, out, latched): the robot (rails, links, platform), ~20 Hz
    while it moves.
/diagnostics (diagnostic_msgs/DiagnosticArray, out): ``<node>: execution``, an extra beside JTC's
    contract: each trajectory's answer (accepted, with the update that took it over, or refused with
    JTC's line), JTC's update-time lines (tolerance violation, goal time, command timeout), done, a
    platform that cannot be followed (forward kinematics fails, or it crosses a singularity), and 1 Hz
    with the state, the hardware model, the lowest dexterity met and the matched peers.

The controller manager's cycle runs in a thread of its own at ``update_rate``: messages that reached
the controller -> JTC ``receive`` (in arrival order), then hardware read -> JTC update -> hardware write
(``core/execution/jtc.py``, ``hardware.py``). Trajectories are decoded, reordered and validated off that
thread and handed over under a lock (``trajectory_inbox.py``), so joint_states never wait for a decode.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from prrr_planner.core.execution.assembly_monitor import AssemblyMonitor
from prrr_planner.core.execution.hardware import ControlLoop, Hardware
from prrr_planner.core.execution.jtc import JointTrajectoryController
from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.nodes import protocol
from prrr_planner.nodes.cdr import encode_joint_state, encode_pose_stamped, restamp
from prrr_planner.nodes.common import (
    COMMANDS,
    LATCHED,
    TRAJECTORIES,
    Diagnostics,
    SetupWatch,
    declare,
    help_text,
    robot_id,
)
from prrr_planner.nodes.controller_settings import (
    MS,
    PARAMETERS,
    constraint_parameters,
    controller_settings,
    joint_list,
    with_joints,
)
from prrr_planner.nodes.markers import robot_markers
from prrr_planner.nodes.spin import run
from prrr_planner.nodes.trajectory_inbox import Received, TrajectoryInbox
from prrr_planner.resources import default_robot_yaml

__all__ = ["PARAMETERS", "TOPICS", "ControllerNode", "main", "robot_markers"]
MARKER_RATE_HZ = 20.0         # robot markers while it moves
POSE_REST_RATE_HZ = 10.0      # the pose at rest (every change is published); its readers need no more

TOPICS = [("in", "~/joint_trajectory", "trajectory_msgs/JointTrajectory"),
          ("out", "joint_states", "sensor_msgs/JointState"),
          ("out", "~/end_effector_pose", "geometry_msgs/PoseStamped"),
          ("out", "~/robot_markers", "visualization_msgs/MarkerArray"),
          ("out", "/diagnostics", "diagnostic_msgs/DiagnosticArray")]


class ControllerNode(Node):
    """JTC over a hardware model; see the module docstring for its interface."""

    def __init__(self, **kwargs):
        super().__init__("prrr_controller", **kwargs)
        values = declare(self, {"robot_config": PARAMETERS["robot_config"]})
        self.robot = Robot.from_yaml(values["robot_config"] or str(default_robot_yaml()))
        names = self.robot.config.joint_names
        values.update(declare(self, with_joints({k: p for k, p in PARAMETERS.items() if k != "robot_config"}, names)))
        constraints = constraint_parameters(joint_list(values["joints"]))
        values.update(declare(self, constraints))
        self.settings = controller_settings(values, names)
        self._offset_ns = int(round(values["clock_offset_ms"] * MS))
        self._delay_ns = int(round(values["receipt_delay_ms"] * MS))
        self._frame = values["frame_id"]
        self._ros_clock = self.get_clock().handle   # rcl's clock: ROS time without rclpy's Time object per tick
        self._start_execution(values)

        self.diagnostics = Diagnostics(self, robot_id(self, values["robot_id"]))
        self.pub_joints = self.create_publisher(JointState, "joint_states", COMMANDS)
        self.pub_pose = self.create_publisher(PoseStamped, "~/end_effector_pose", COMMANDS)
        self.pub_markers = self.create_publisher(MarkerArray, "~/robot_markers", LATCHED)
        self.sub_trajectory = self.create_subscription(JointTrajectory, "~/joint_trajectory", self._on_trajectory,
                                                       TRAJECTORIES, raw=True)
        self._lock = threading.Lock()          # the counts, kept by the decoder thread and the tick thread
        self.inbox = TrajectoryInbox(self.jtc, lambda: self.get_parameter("max_waypoints").value,
                                     lambda: self._delay_ns, self._refuse, self.get_logger())
        # The controller manager's cycle runs in a thread of its own, not from an executor timer: the
        # executor also takes trajectories, parameter requests and the 1 Hz status, and nothing of that
        # may delay an update.
        self._stop = threading.Event()
        self._ticker = threading.Thread(target=self._tick_loop, name="prrr_controller_ticks", daemon=True)
        self._setup = SetupWatch(self, list(PARAMETERS) + list(constraints))
        self.create_timer(1.0, self._diagnose)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._publish_markers()
        for line in self.jtc.log:              # on_activate's warnings (cmd_timeout vs goal_time)
            self.get_logger().warning(line.text)
        self.jtc.log.clear()
        self._ticker.start()
        hw = self.settings.hardware
        self.get_logger().info(
            f"ready: joint_trajectory_controller over '{hw.model}' hardware (state interfaces "
            f"{list(hw.state_interfaces)}) at {self.settings.jtc.update_rate} Hz, home pose {self.pose.tolist()}; "
            f"trajectories on {self.sub_trajectory.topic_name}, joint states on {self.pub_joints.topic_name}")

    def _start_execution(self, values: dict) -> None:
        """The hardware at home, the JTC activated on it, and the platform followed from the home pose."""
        s = self.settings
        rest = RobotState.at_rest(self.robot)
        positions = np.empty(len(s.order))
        positions[s.order] = rest.joints       # robot.yaml's order -> the controller's joints
        rng = np.random.default_rng(s.noise_seed)
        now = self._now_ns()
        self.hardware = Hardware(s.hardware, s.jtc.joints, positions, now, rng)
        self.jtc = JointTrajectoryController(s.jtc)
        self.loop = ControlLoop(self.jtc, self.hardware, now)
        self.monitor = AssemblyMonitor(self.robot, rest.joints, rest.pose)
        self.pose = rest.pose
        self.state, self.reason = "idle", ""
        self.running: Received | None = None   # the trajectory the JTC runs (None: nothing, or JTC's own hold)
        self._done = self._ending = self._problem_reported = False
        self.accepted = self.refused = self.executed = 0
        self._ticks = 0
        self._max_error = 0.0
        self._error_seen = None                      # the JTC state error _max_error has seen last
        self._unmoved = None                         # hardware positions' bits equal to the followed joints
        self._states_key = self._pose_key = None     # what the cached encoded messages hold
        self._rest_every = max(int(round(self.settings.jtc.update_rate / POSE_REST_RATE_HZ)), 1)

    def _now_ns(self) -> int:
        """The controller's clock: ROS time + ``clock_offset_ms``."""
        with self._ros_clock:
            return self._ros_clock.get_now().nanoseconds + self._offset_ns

    def _on_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "frame_id" and (not isinstance(p.value, str) or not p.value):
                reason = "frame_id must be a non-empty frame name"
                self.get_logger().warning(f"parameter change refused: {reason}")
                self.diagnostics.report(protocol.EXECUTION_STATUS, "warn", f"parameter change refused: {reason}",
                                        self._values())
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params) -> None:
        """The runtime parameters the cycle reads, once rclpy has set them (ranges checked by rclpy)."""
        for p in params:
            if p.name == "clock_offset_ms":
                self._offset_ns = int(round(p.value * MS))
            elif p.name == "receipt_delay_ms":
                self._delay_ns = int(round(p.value * MS))
            elif p.name == "frame_id":
                self._frame = p.value

    # -- trajectories -------------------------------------------------------------------------------
    def _on_trajectory(self, data: bytes) -> None:
        self.inbox.put(self._now_ns(), data)        # CDR bytes, decoded in arrival order off this thread

    def _refuse(self, key: str, reason: str) -> None:
        with self._lock:                       # counted from the decoder thread and the tick thread
            self.refused += 1
        self.get_logger().error(reason)
        self.diagnostics.report(protocol.EXECUTION_STATUS, "error", f"trajectory refused: {reason}",
                                {**self._values(), **protocol.refused_values(key)})

    def _answer(self, due: list[Received], validations, now: int) -> None:
        """Each message's answer: refused with JTC's line, accepted by this update, or replaced within it."""
        for r, v in zip(due, validations):
            if not v.ok:
                self._refuse(r.key, v.reason)
            elif self.jtc.taken_over is r.msg:
                self.accepted += 1
                self.running, self._done, self._ending, self._problem_reported = r, False, False, False
                self.state, self.reason, self._max_error, self._error_seen = "executing", "", 0.0, None
                self.monitor.reset_figures()
                self.diagnostics.report(protocol.EXECUTION_STATUS, "ok", f"accepted {len(r.msg.points)} points, "
                                        "replaces the running trajectory", {
                                            **self._values(), **protocol.accepted_values(r.key, now, r.receipt_ns)})
            else:
                with self._lock:
                    self.refused += 1
                self.diagnostics.report(protocol.EXECUTION_STATUS, "warn", "trajectory replaced before it took "
                                        "over: a later one reached the controller before the same update",
                                        {**self._values(), **protocol.refused_values(r.key)})

    # -- the controller manager's cycle ------------------------------------------------------------------
    def _tick_loop(self) -> None:
        """Tick at ``update_rate`` on the monotonic clock until the node is destroyed (late ticks are not repeated)."""
        period, due = 1.0 / self.settings.jtc.update_rate, time.monotonic()
        stop, monotonic, sleep = self._stop, time.monotonic, time.sleep
        while not stop.is_set():
            due += period
            left = due - monotonic()
            if left > 0.0:
                sleep(left)                     # not stop.wait: a plain sleep costs the idle tick less; a stop
            else:                               # is seen within one period
                due = monotonic()               # behind (a loaded machine): the next tick is one period on
            if stop.is_set() or not self.context.ok():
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
        due = self.inbox.due(now)
        jtc = self.jtc
        cycle = self.loop.cycle(now, [(r.receipt_ns, r.msg, r.prepared, r.validation) for r in due] if due else ())
        if due or jtc.log or jtc.taken_over is not None:      # else nothing to answer or report
            before = self.running
            self._report_update(due, cycle.validations, now)
            self.inbox.retire(r for r in (*due, before) if r is not self.running)
        if self.running is not None and jtc.state_error is not self._error_seen:   # the same one at rest
            self._error_seen = jtc.state_error
            self._max_error = max(self._max_error, float(np.abs(jtc.state_error.positions).max()))
        moved = self._follow()
        self._report_done()
        self._publish_states(now)
        self._ticks += 1
        if moved and self._ticks % max(int(round(self.settings.jtc.update_rate / MARKER_RATE_HZ)), 1) == 0:
            self._publish_markers()

    def _report_update(self, due: list[Received], validations, now: int) -> None:
        """This update's answers to the messages that reached it, and JTC's update-time lines."""
        refusals = sum(not v.ok for v in validations)
        update_lines = self.jtc.log[refusals:]          # receive logged the refusals first, update the rest
        self.jtc.log.clear()
        if self.jtc.taken_over is not None and not any(r.msg is self.jtc.taken_over for r in due):
            self.running = None                          # JTC's own hold (a violation or a timeout)
        self._answer(due, validations, now)
        for line in update_lines:
            self._report_line(line)

    def _report_done(self) -> None:
        """"trajectory done" at the first reading after the last point was commanded (the pose is the end's)."""
        if self.running is None or self._done:
            return
        if self._ending:
            self._done, self.state = True, "done" if self.state == "executing" else self.state
            self.executed += 1
            self.diagnostics.report(protocol.EXECUTION_STATUS, "ok", "trajectory done", {
                **self._values(), protocol.TRAJECTORY_STAMP: self.running.key})
        self._ending = self.jtc.past_last_point

    def _report_line(self, line) -> None:
        """One of JTC's update-time lines: it holds position (or timed out), reported as an error."""
        (self.get_logger().error if line.level == "ERROR" else self.get_logger().warning)(line.text)
        self.state, self.reason = "holding", line.text
        key = {protocol.TRAJECTORY_STAMP: self.running.key} if self.running is not None else {}
        self.diagnostics.report(protocol.EXECUTION_STATUS, "error", line.text, {**self._values(), **key})

    def _follow(self) -> bool:
        """The platform at the hardware's true positions (skipped when they did not change); whether they moved."""
        positions = self.hardware.positions
        seen = positions.tobytes()
        if seen == self._unmoved:              # the same bits as when they last equalled the followed joints
            return False
        joints = positions[self.settings.order]
        if np.array_equal(joints, self.monitor.joints):
            self._unmoved = seen
            return False
        self._unmoved = None                   # the followed joints change (or FK fails): compare again
        followed = self.monitor.follow(joints)
        self.pose = followed.pose
        if followed.problem and not self._problem_reported:
            self._problem_reported = True
            self.state, self.reason = "error", followed.problem
            self.get_logger().error(followed.problem)
            key = {protocol.TRAJECTORY_STAMP: self.running.key} if self.running is not None else {}
            self.diagnostics.report(protocol.EXECUTION_STATUS, "error", followed.problem, {**self._values(), **key})
        return True

    def _publish_states(self, now: int) -> None:
        """joint_states and the pose at ``now``; a message whose content did not change is only restamped."""
        sec, nanosec = now // protocol.NS_PER_S, now % protocol.NS_PER_S
        r = self.hardware.last_reading
        key = (r.positions.tobytes(), None if r.velocities is None else r.velocities.tobytes())
        if key != self._states_key:
            js = self.hardware.joint_states()
            self._states_key = key
            self._states_bytes = encode_joint_state(js.name, js.position, js.velocity, "", (sec, nanosec), js.effort)
        self.pub_joints.publish(restamp(self._states_bytes, sec, nanosec))
        frame = self._frame
        key = (self.pose.tobytes(), frame)
        if key != self._pose_key:
            self._pose_key, self._pose_bytes = key, encode_pose_stamped(self.pose, frame)
        elif self._ticks % self._rest_every:
            return                             # at rest: the same pose at POSE_REST_RATE_HZ only
        self.pub_pose.publish(restamp(self._pose_bytes, sec, nanosec))

    def _publish_markers(self) -> None:
        joints = self.hardware.positions[self.settings.order]
        self.pub_markers.publish(robot_markers(self.robot, self.pose, joints, self._frame,
                                               self.get_clock().now().to_msg()))

    # -- diagnostics ------------------------------------------------------------------------------------
    def _values(self) -> dict:
        hw, running = self.settings.hardware, self.running     # read once: the decoder thread calls this too
        return {"state": self.state, "reason": self.reason, "pose": " ".join(f"{v:.9f}" for v in self.pose),
                "hardware": hw.model, "state_interfaces": " ".join(hw.state_interfaces),
                "running_trajectory": running.key if running is not None else "",
                "max_joint_error": f"{self._max_error:.3e}", "min_dexterity": f"{self.monitor.min_dexterity:.4f}",
                "trajectories_executed": self.executed, "trajectories_accepted": self.accepted,
                "trajectories_refused": self.refused, "clock_offset_ms": f"{self._offset_ns / MS:g}"}

    def _diagnose(self) -> None:
        """The 1 Hz status, with each endpoint's own count of matched peers (see planner_node)."""
        values = self._values()
        problems = self._setup.problems()
        level = "error" if values["state"] in ("error", "holding") else "warn" if problems else "ok"
        self.diagnostics.report(protocol.EXECUTION_STATUS, level, values["state"], {
            **values, **problems, "trajectory_publishers": self.sub_trajectory.get_publisher_count(),
            "joint_states_subscribers": self.pub_joints.get_subscription_count(),
            "pose_subscribers": self.pub_pose.get_subscription_count()})

    def destroy_node(self):
        self._stop.set()
        if self._ticker.is_alive():
            self._ticker.join(timeout=2.0)
        self.inbox.close()
        return super().destroy_node()


HELP = help_text("controller_node", "Jazzy's joint_trajectory_controller (topic interface) over a model of "
                 "ros2_control hardware ('ideal', 'lag', 'mock'), with joint_state_broadcaster's joint_states.",
                 PARAMETERS, TOPICS)


def main(args=None) -> int:
    # The tick thread gets the GIL within 1 ms of asking (Python's default: 5 ms) while the decoder thread
    # decodes or frees a long trajectory, so each tick's few waits for it stay short.
    sys.setswitchinterval(0.001)
    return run(ControllerNode, "prrr_controller", (ValueError, ParameterException, InvalidParameterTypeException),
               args, HELP)


if __name__ == "__main__":
    raise SystemExit(main())
