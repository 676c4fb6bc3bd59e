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
stalls: names, sizes, finite values, times, limits, then the continuous motion as it will be executed
(every waypoint and the interpolation between them assemble, in the working mode, without crossing
a singularity; see ``core/execution/motion_check.py``). A valid one takes over at its stamp, as
joint_trajectory_controller does: the motion running until then goes on. Its first point must be the
state at that time (else its first point is reached from there). If execution ever fails the robot
holds its last assembled state, and the next valid trajectory is accepted from there.
"""

from __future__ import annotations

import queue
import threading

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from prrr_planner.core import jit
from prrr_planner.core.execution import motion_check
from prrr_planner.core.execution.motion_check import BRANCH_TOLERANCE, check_motion, pose_distance_to_segment
from prrr_planner.core.execution.timeline import Timeline
from prrr_planner.core.execution.trajectory import JointTrajectory as CoreTrajectory
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.nodes.cdr import decode_joint_trajectory, encode_joint_state, header_stamp
from prrr_planner.nodes.common import COMMANDS, LATCHED, TRAJECTORIES, Diagnostics, Param, declare, help_text, robot_id
from prrr_planner.nodes.conversions import MessageError, pose_msg
from prrr_planner.nodes.spin import run
from prrr_planner.resources import default_robot_yaml

STATUS = "execution"
START_TOLERANCE = 1e-4        # m / rad: a trajectory's first point against the state where it takes over
NOW_LEAD_NS = 50_000_000      # a stamp-0 trajectory for a moving robot takes over this far ahead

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
CHAIN_COLOURS = ((0.85, 0.2, 0.2), (0.2, 0.7, 0.2), (0.2, 0.35, 0.9))


def robot_markers(robot: Robot, pose, joints, frame_id: str, stamp) -> MarkerArray:
    """The robot as markers: per chain the rail, G-M-P (one colour per chain), and the platform triangle."""
    cfg = robot.config
    link = robot.linkage(np.asarray(pose)[None], joints[:3], joints[3:][None])
    out = []

    def marker(ns: str, mid: int, kind: int, colour, width: float, points) -> Marker:
        m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
        m.header.frame_id, m.header.stamp = frame_id, stamp
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = width
        m.color.r, m.color.g, m.color.b, m.color.a = (*colour, 1.0)
        m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in points]
        return m

    for i, colour in enumerate(CHAIN_COLOURS):
        g0 = cfg.base_joints[i]
        rail = [g0 + cfg.stroke_min[i] * cfg.rail_directions[i], g0 + cfg.stroke_max[i] * cfg.rail_directions[i]]
        out.append(marker("rails", i, Marker.LINE_LIST, (0.5, 0.5, 0.5), 0.004, rail))
        out.append(marker("chains", i, Marker.LINE_STRIP, colour, 0.008,
                          [link.base[0, i], link.elbow[0, i], link.platform[0, i]]))
        out.append(marker("joints", i, Marker.SPHERE_LIST, colour, 0.02,
                          [link.base[0, i], link.elbow[0, i], link.platform[0, i]]))
    tri = link.platform[0]
    out.append(marker("platform", 0, Marker.LINE_STRIP, (0.1, 0.1, 0.1), 0.008, [tri[0], tri[1], tri[2], tri[0]]))
    return MarkerArray(markers=out)


class ControllerNode(Node):
    """The simulated controller; see the module docstring for its interface."""

    def __init__(self, **kwargs):
        super().__init__("prrr_controller", **kwargs)
        values = declare(self, PARAMETERS)
        self.robot = Robot.from_yaml(values["robot_config"] or str(default_robot_yaml()))
        cfg = self.robot.config
        self.names = cfg.joint_names
        self.lower, self.upper = cfg.joint_limits()
        self.pose = cfg.home_pose.copy()
        theta = self.robot.inverse_kinematics(self.pose[None], np.zeros(3)).theta[0]
        self.joints = np.r_[np.zeros(3), theta]
        self.velocity = np.zeros(6)
        self.timeline = Timeline(self.joints)
        self._lock = threading.Lock()          # timeline and state: tick thread vs validation thread
        self._running_segment = None           # the segment the last tick executed
        self.state, self.reason = "idle", ""
        self.max_tracking_error = 0.0
        self.min_dexterity = float(self.robot.dexterity(self.pose[None], np.zeros(3))[0])
        self.executed = self.accepted = self.refused = 0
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
        self.create_timer(1.0 / self.rate_hz, self._tick)
        self.create_timer(1.0, self._diagnose)
        self.add_on_set_parameters_callback(self._on_parameters)
        self._publish_markers()
        if jit.available():            # compile (first start) or load the validation kernels now
            motion_check.warm_up()
        self.get_logger().info(f"ready: {len(self.names)} joints, home pose {self.pose.tolist()}; trajectories on "
                               f"{self.sub_trajectory.topic_name}, joint states on {self.pub_joints.topic_name}")

    def _on_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "frame_id" and (not isinstance(p.value, str) or not p.value):
                reason = "frame_id must be a non-empty frame name"
                self.get_logger().warning(f"parameter change refused: {reason}")
                self.diagnostics.report(STATUS, "warn", f"parameter change refused: {reason}", self._values())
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
            except MessageError as exc:
                self._refuse(data, str(exc))
            except Exception as exc:            # never let one message take the controller down
                self._refuse(data, f"internal error {type(exc).__name__}: {exc}")

    def _refuse(self, data: bytes, reason: str) -> None:
        self.refused += 1
        self.get_logger().error(f"trajectory refused: {reason}")
        self.diagnostics.report(STATUS, "error", f"trajectory refused: {reason}",
                                {**self._values(), "refused": "true", "trajectory_stamp": _stamp(data)})

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _accept(self, data: bytes) -> None:
        cmd = decode_joint_trajectory(data, self.names, self.lower, self.upper,
                                      self.get_parameter("max_waypoints").value)
        given = ~np.isnan(cmd.velocities).all(axis=1)
        if given.any() and not given.all():
            raise MessageError("give velocities for every point or for none")
        stamp_ns = cmd.stamp[0] * 1_000_000_000 + cmd.stamp[1]
        with self._lock:
            now = self._now_ns()
            resting = self.timeline.at_rest_after(now)
            if stamp_ns == 0:                  # start now: for a moving robot, a little ahead of now
                start = now if resting else now + NOW_LEAD_NS
            elif stamp_ns < now:
                if not resting:
                    raise MessageError(f"its start time passed {(now - stamp_ns) / 1e6:.1f} ms before it "
                                       "arrived while the robot moves; stamp it later")
                start = now                    # at rest nothing has happened since: start now
            else:
                start = stamp_ns
            ref = self.timeline.sample(start)
            ref_pose = self._pose_at(ref) if ref.segment is not None else self.pose.copy()
        times, pos = cmd.times, cmd.positions
        vel = cmd.velocities if given.all() else None
        if times[0] == 0.0:
            off = np.abs(pos[0] - ref.positions).max()
            if off > START_TOLERANCE:
                raise MessageError(f"its first point (time 0) is not the joint state where it takes over (off by "
                                   f"{off:.4g}); start it later or from there")
            pos = pos.copy()
            pos[0] = ref.positions             # exactly, so the motion is continuous
        else:                                  # reach the first point from the state at the take-over
            times, pos = np.r_[0.0, times], np.vstack([ref.positions, pos])
            if vel is not None:
                vel = np.vstack([ref.velocities, vel])
        trajectory = CoreTrajectory(times, pos, vel)
        check = check_motion(self.robot, trajectory, start_pose=ref_pose, min_dexterity=0.0)
        if not check.ok:
            raise MessageError(check.reason)
        trajectory = CoreTrajectory(times, pos, vel, check.poses, 0, check.min_dexterity)
        trajectory.sample(0.0)                 # build its spline here, not in the first tick of the execution
        with self._lock:
            now = self._now_ns()
            if start < now and not self.timeline.at_rest_after(now):
                raise MessageError(f"validation ended {(now - start) / 1e6:.1f} ms after its start time while the "
                                   "robot moves; stamp it later")
            start = max(start, now)
            self.timeline.switch(start, trajectory)
            self.accepted += 1
        self.diagnostics.report(STATUS, "ok", f"accepted {len(times)} waypoints over {times[-1]:.3f} s",
                                {**self._values(), "accepted": "true", "trajectory_stamp": _stamp(data),
                                 "takes_over_at": f"{start // 1_000_000_000}.{start % 1_000_000_000:09d}",
                                 "starts_in_s": f"{(start - now) * 1e-9:.4f}"})

    def _pose_at(self, sample) -> np.ndarray:
        """Platform pose of a timeline sample, by FK from its segment's waypoint poses."""
        guess, _ = sample.between_waypoints(self.robot.config.characteristic_length)
        fk = self.robot.forward_kinematics(sample.positions[3:], sample.positions[:3], guess)
        return fk.pose if fk.converged else guess

    # -- execution --------------------------------------------------------------------------------
    def _tick(self) -> None:
        now = self._now_ns()
        with self._lock:
            sample = self.timeline.sample(now)
            self.timeline.prune(now)
            segment = sample.segment
            if segment is not None:
                self._advance(sample)
            joints, velocity, pose = self.joints.copy(), self.velocity.copy(), self.pose.copy()
        stamp = _time_msg(now)
        self.pub_joints.publish(encode_joint_state(self.names, joints, velocity, "", stamp))
        ps = PoseStamped(pose=pose_msg(pose))
        ps.header.stamp, ps.header.frame_id = stamp, self.get_parameter("frame_id").value
        self.pub_pose.publish(ps)
        self._ticks += 1
        if self.state == "executing" and self._ticks % max(int(round(self.rate_hz / 20.0)), 1) == 0:
            self._publish_markers()

    def _advance(self, sample) -> None:
        """Move to ``sample`` (tick thread, under the lock): FK from the last pose, tracking error, done."""
        segment = sample.segment
        if segment is not self._running_segment:
            self._running_segment = segment
            self.state, self.reason = "executing", ""
            self.max_tracking_error, self.min_dexterity = 0.0, float("inf")
        if self.state != "executing":
            return
        target = sample.positions
        # The platform follows by FK; Newton starts between the waypoint poses that the validation
        # assembled, so it finds the same assembly (a jump beyond the step would be another one).
        guess, step = sample.between_waypoints(self.robot.config.characteristic_length)
        fk = self.robot.forward_kinematics(target[3:], target[:3], guess)
        L = self.robot.config.characteristic_length
        if not fk.converged or np.linalg.norm((fk.pose - guess) * [1, 1, L]) > step + BRANCH_TOLERANCE:
            # Hold the last assembled state: the next valid trajectory starts from it.
            self.timeline.hold(self.joints)
            self._running_segment = None
            self.velocity = np.zeros(6)
            self.state, self.reason = "error", "forward kinematics failed during execution; holding the last pose"
            self.get_logger().error(self.reason)
            self.diagnostics.report(STATUS, "error", self.reason, self._values())
            return
        self.joints, self.velocity, self.pose = target.copy(), sample.velocities.copy(), fk.pose
        poses = segment.trajectory.poses
        i = sample.waypoint
        error = pose_distance_to_segment(self.pose, poses[i], poses[min(i + 1, len(poses) - 1)], L)
        self.max_tracking_error = max(self.max_tracking_error, error)
        self.min_dexterity = min(self.min_dexterity, float(self.robot.dexterity(self.pose[None], self.joints[:3])[0]))
        if sample.finished:
            self.state = "done"
            self.executed += 1
            self.diagnostics.report(STATUS, "ok", "trajectory done", self._values())
            self._publish_markers()

    def _publish_markers(self) -> None:
        self.pub_markers.publish(robot_markers(self.robot, self.pose, self.joints, self.get_parameter("frame_id").value,
                                               self.get_clock().now().to_msg()))

    def _values(self) -> dict:
        return {"state": self.state, "reason": self.reason, "pose": " ".join(f"{v:.9f}" for v in self.pose),
                "max_tracking_error_m": f"{self.max_tracking_error:.3e}",
                "min_dexterity": f"{self.min_dexterity:.4f}", "trajectories_executed": self.executed,
                "trajectories_accepted": self.accepted, "trajectories_refused": self.refused}

    def _diagnose(self) -> None:
        """The 1 Hz status, with each endpoint's own count of matched peers (see planner_node)."""
        level = "error" if self.state == "error" else "ok"
        self.diagnostics.report(STATUS, level, self.state, {
            **self._values(), "trajectory_publishers": self.sub_trajectory.get_publisher_count(),
            "joint_states_subscribers": self.pub_joints.get_subscription_count(),
            "pose_subscribers": self.pub_pose.get_subscription_count()})

    def destroy_node(self):
        self._inbox.put(None)
        self._validator.join(timeout=2.0)
        return super().destroy_node()


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _stamp(data: bytes) -> str:
    stamp = header_stamp(data)
    return "" if stamp is None else f"{stamp[0]}.{stamp[1]:09d}"


HELP = help_text("controller_node", "A simulated 3(P)RRR that executes joint trajectories like a "
                 "joint_trajectory_controller (validated, stamped take-over).", PARAMETERS, TOPICS)


def main(args=None) -> int:
    return run(ControllerNode, "prrr_controller", (ValueError, ParameterException, InvalidParameterTypeException),
               args, HELP)


if __name__ == "__main__":
    raise SystemExit(main())
