"""planner_node (node ``prrr_planner``): nav_msgs/Path in, redundant actuator setting and trajectory out.

Topics (relative names resolve in the node's namespace)
------
~/path (nav_msgs/Path, in): x, y and yaw of each pose; z, roll and pitch must be ~0.
~/redundant_actuators (sensor_msgs/JointState, out, transient local): the free prismatic joints at q_r.
<controller_name>/joint_trajectory (trajectory_msgs/JointTrajectory, out): reconfiguration, then the path,
    stamped with the absolute time it takes over from the running motion.
/diagnostics (diagnostic_msgs/DiagnosticArray, out): ``<node>: path`` — exactly one status per received path
    (ok, error or superseded, with its reason); ``<node>: node`` at 1 Hz (idle/planning, paths received and
    answered, matched peers on every topic).
~/markers (visualization_msgs/MarkerArray, out): path, optimization points with discs, robot at the first pose.
joint_states and <controller_name>/end_effector_pose (in): where the robot is.

The subscription callback only enqueues (every path DDS delivers is kept: KEEP_ALL); a worker thread
plans the newest path and reports the others as superseded. A motion is published only if the core's
invariant holds (``RedundancyPlanner.plan_motion``: safe along the whole continuous motion, ending at
the path's last pose). It begins from the state the robot will have when it takes over: the planner
keeps the timeline of the trajectories it sent and checks it against the controller's joint states;
state older than ``max_state_age_s`` is never used.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from prrr_planner.core import jit
from prrr_planner.core.execution import motion_check
from prrr_planner.core.execution.timeline import Timeline
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.motion import MotionSettings, RobotState, motion_for_plan
from prrr_planner.core.planner import Plan, PlannerSettings, RedundancyPlanner
from prrr_planner.nodes.cdr import decode_path, encode_joint_state, encode_joint_trajectory, header_stamp
from prrr_planner.nodes.common import (
    COMMANDS,
    DIAGNOSTICS,
    LATCHED,
    PATHS,
    TRAJECTORIES,
    Diagnostics,
    Param,
    declare,
    help_text,
    robot_id,
)
from prrr_planner.nodes.conversions import MessageError, poses_from_path_arrays, yaw_from_quaternion
from prrr_planner.nodes.spin import run
from prrr_planner.resources import default_map, default_robot_yaml

PATH_STATUS, NODE_STATUS = "path", "node"
MATCH_TOLERANCE = 1e-6       # m / rad: joint states against the timeline of the trajectories sent
REST_SPEED = 1e-9            # m/s / rad/s: a robot slower than this is at rest

PARAMETERS = {
    "robot_config": Param("", "robot.yaml path; '' = the shipped one", read_only=True),
    "map_file": Param("", "radius map .npz; '' = shipped map for the config's r", read_only=True),
    "variant": Param("c/m", "u/s, c/s, u/m or c/m (unchanged/early-terminating fitness over all/optimization "
                            "points)"),
    "swarm_size": Param(40, "SPSO particles", 2, 1000),
    "max_evaluations": Param(50_000, "criterion evaluations (FEs) per plan", 1, 100_000_000),
    "time_budget_ms": Param(50.0, "optimizer wall-clock budget per plan [ms]", 1.0, 60_000.0),
    "stagnation": Param(8, "stop after this many iterations without improvement; 0 = off", 0, 100_000),
    "stagnation_tolerance": Param(1e-2, "smallest improvement of F that counts for 'stagnation'", 0.0, 1.0),
    "seed": Param(0, "seed of the optimizer's random generator (same seed, same plan)", 0, 2**31 - 1),
    "cartesian_speed_mps": Param(0.1, "platform speed along the path [m/s]", 1e-3, 5.0),
    "reconfiguration_speed_mps": Param(0.05, "largest prismatic speed while reconfiguring [m/s]", 1e-3, 2.0),
    "min_dexterity": Param(0.05, "motions below this dexterity anywhere are refused [0..1]", 0.0, 1.0),
    "motion_substeps": Param(4, "samples of the continuous motion checked between waypoints", 1, 100),
    "reconfiguration_budget_ms": Param(50.0, "time for the search of a safe reconfiguration when no straight "
                                             "line to the path start is safe [ms]", 1.0, 10_000.0),
    "takeover_lead_ms": Param(100.0, "a new trajectory takes over this long after it is planned [ms]", 1.0,
                              10_000.0),
    "max_state_age_s": Param(0.5, "joint states older than this are never used [s]", 0.01, 60.0),
    "confirm_with_controller": Param(True, "report ok only once the controller's diagnostics accept the "
                                           "trajectory; false next to a controller that publishes none "
                                           "(ros2_control's joint_trajectory_controller)"),
    "controller_name": Param("prrr_controller", "controller node name; trajectories go to "
                                                "<name>/joint_trajectory (relative)", read_only=True),
    "frame_id": Param("prrr_base", "frame id paths must be given in"),
    "max_poses": Param(10_000, "longest accepted path [poses]", 2, 1_000_000),
    "max_path_length_m": Param(100.0, "longest accepted path [m]; bounds the planning work", 0.01, 1_000.0),
    "robot_id": Param("", "this robot's name in diagnostics (hardware_id); '' = the namespace, or 'prrr'",
                      read_only=True),
}
TOPICS = [("in", "~/path", "nav_msgs/Path"), ("out", "~/redundant_actuators", "sensor_msgs/JointState"),
          ("out", "<controller_name>/joint_trajectory", "trajectory_msgs/JointTrajectory"),
          ("out", "~/markers", "visualization_msgs/MarkerArray"),
          ("out", "/diagnostics", "diagnostic_msgs/DiagnosticArray"),
          ("in", "joint_states", "sensor_msgs/JointState"),
          ("in", "<controller_name>/end_effector_pose", "geometry_msgs/PoseStamped")]


class StartupError(RuntimeError):
    """The node cannot serve with this configuration (bad robot config or map)."""


def planner_settings(v: dict) -> PlannerSettings:
    """PlannerSettings from parameter values (raises ValueError when they are invalid)."""
    return PlannerSettings(variant=v["variant"], swarm_size=v["swarm_size"], max_evaluations=v["max_evaluations"],
                           time_budget=v["time_budget_ms"] / 1e3, stagnation=v["stagnation"] or None,
                           stagnation_tol=v["stagnation_tolerance"], seed=v["seed"], min_dexterity=v["min_dexterity"],
                           max_poses=v["max_poses"], max_path_length=v["max_path_length_m"])


def motion_settings(v: dict) -> MotionSettings:
    return MotionSettings(cartesian_speed=v["cartesian_speed_mps"],
                          reconfiguration_speed=v["reconfiguration_speed_mps"], substeps=v["motion_substeps"],
                          reconfiguration_budget=v["reconfiguration_budget_ms"] / 1e3, seed=v["seed"])


def check_values(v: dict) -> str:
    """'' if the parameter values make a valid planner, else the reason."""
    if not isinstance(v["frame_id"], str) or not v["frame_id"]:
        return "frame_id must be a non-empty frame name"
    try:
        planner_settings(v)
        motion_settings(v)
    except (ValueError, TypeError) as exc:
        return str(exc)
    return ""


class PlannerNode(Node):
    """The planner node; see the module docstring for its interface."""

    def __init__(self, **kwargs):
        super().__init__("prrr_planner", **kwargs)
        try:
            values = declare(self, PARAMETERS)
        except (ParameterException, InvalidParameterTypeException) as exc:   # e.g. out of range
            raise StartupError(f"parameter: {exc}") from None
        reason = check_values(values)
        if reason:
            raise StartupError(f"bad parameters: {reason}")
        self.robot, self.map, self._map_path = self._load(values)
        self.planner = RedundancyPlanner(self.robot, self.map, planner_settings(values))
        self._values = values

        controller = values["controller_name"]
        self.diagnostics = Diagnostics(self, robot_id(self, values["robot_id"]))
        self.pub_actuators = self.create_publisher(JointState, "~/redundant_actuators", LATCHED)
        self.pub_trajectory = self.create_publisher(JointTrajectory, f"{controller}/joint_trajectory", TRAJECTORIES)
        self.pub_markers = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self.sub_path = self.create_subscription(Path, "~/path", self._on_path, PATHS, raw=True)
        self.sub_joints = self.create_subscription(JointState, "joint_states", self._on_joint_states, COMMANDS)
        self.sub_pose = self.create_subscription(PoseStamped, f"{controller}/end_effector_pose", self._on_pose,
                                                 COMMANDS)
        # The controller's answers to our trajectories (accepted, and when it takes over; or refused).
        self._controller_status = f"{self.get_namespace().rstrip('/')}/{controller}: execution"
        self._answers: dict[str, tuple[bool, int, str]] = {}
        self.sub_answers = self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                                    DIAGNOSTICS)

        self._state = threading.Condition()      # the robot's last reported state
        self._joints = None                      # (stamp_ns, positions (6,), velocities (6,), received monotonic)
        self._pose = None                        # (3,) last reported platform pose
        self._sent = None                        # Timeline of the trajectories this planner sent
        self._hold_pose = self.robot.config.home_pose.copy()      # platform pose of the timeline's held state
        self._unconfirmed = None                 # the timeline with a trajectory the controller never answered
        self._cond = threading.Condition()
        self._pending = []                       # (sequence, raw bytes) not yet planned, oldest first
        self._sequence = 0
        self._answered = 0
        self._busy = False
        self._running = True
        self._worker = threading.Thread(target=self._work, name="prrr_planner_worker", daemon=True)
        self._worker.start()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_timer(1.0, self._diagnose)
        self._warm_up(values)
        self.get_logger().info(f"ready: r = {self.robot.redundancy}, map {self._map_path}, variant "
                               f"{self.planner.settings.variant}; paths on {self.sub_path.topic_name}, trajectories "
                               f"to {self.pub_trajectory.topic_name}, robot state from {self.sub_joints.topic_name}")

    # -- configuration ----------------------------------------------------------------------------
    def _warm_up(self, values: dict) -> None:
        """Compile (or load from the cache) the kernels and run one plan, so the first path is as fast as the rest."""
        if jit.available():
            where = jit.CACHE_DIR or "no cache: every start compiles"
            self.get_logger().info(f"compiling kernels, first start only (cache: {where})")
            t0 = time.perf_counter()
            RedundancyPlanner.warm_up()
            motion_check.warm_up()
            self.get_logger().info(f"kernels ready in {time.perf_counter() - t0:.1f} s")
        home = self.robot.config.home_pose
        start = RobotState(home, np.r_[np.zeros(3), self.robot.inverse_kinematics(home[None], np.zeros(3)).theta[0]])
        path = home + np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.01, 0.0]])
        motion_for_plan(self.planner, self.planner.plan(path, start), start, motion_settings(values))

    @staticmethod
    def _load(values: dict) -> tuple[Robot, object, str]:
        robot_yaml = values["robot_config"] or str(default_robot_yaml())
        try:
            robot = Robot.from_yaml(robot_yaml)
            map_file = values["map_file"] or str(default_map(robot.redundancy))
            return robot, load_map(map_file, robot, robot_yaml=robot_yaml), map_file
        except ValueError as exc:
            raise StartupError(str(exc)) from None

    def _validate_parameters(self, params) -> SetParametersResult:
        """Refuse a change that would make an invalid planner (no side effects here)."""
        reason = check_values({**self._values, **{p.name: p.value for p in params}})
        if reason:
            self.get_logger().warning(f"parameter change refused: {reason}")
            self.diagnostics.report(PATH_STATUS, "warn", f"parameter change refused: {reason}", {"status": "refused"})
        return SetParametersResult(successful=not reason, reason=reason)

    def _apply_parameters(self, params) -> None:
        with self._cond:                          # swap between plans, never during one
            self._values = {**self._values, **{p.name: p.value for p in params}}
            settings = planner_settings(self._values)
            if settings != self.planner.settings:
                self.planner = RedundancyPlanner(self.robot, self.map, settings, coverer=self.planner.coverer)

    # -- inputs -----------------------------------------------------------------------------------
    def _on_joint_states(self, msg: JointState) -> None:
        names = list(msg.name)
        wanted = self.robot.config.joint_names
        if len(msg.position) != len(names) or not set(wanted) <= set(names):
            return                                # someone else's joints
        order = [names.index(n) for n in wanted]
        pos = np.asarray(msg.position, dtype=np.float64)[order]
        vel = (np.asarray(msg.velocity, dtype=np.float64)[order] if len(msg.velocity) == len(names)
               else np.zeros(6))
        if np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)):
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            with self._state:
                self._joints = (stamp, pos, vel, time.monotonic())
                self._state.notify_all()

    def _on_pose(self, msg: PoseStamped) -> None:
        pose = np.array([msg.pose.position.x, msg.pose.position.y, yaw_from_quaternion(msg.pose.orientation)])
        if np.all(np.isfinite(pose)):
            with self._state:
                self._pose = pose

    def _on_diagnostics(self, arr: DiagnosticArray) -> None:
        for st in arr.status:
            if st.name != self._controller_status:
                continue
            v = {kv.key: kv.value for kv in st.values}
            key = v.get("trajectory_stamp")
            if not key or not (v.get("accepted") == "true" or v.get("refused") == "true"):
                continue
            sec, _, nsec = v.get("takes_over_at", "0.0").partition(".")
            answer = (v.get("accepted") == "true", int(sec) * 1_000_000_000 + int(nsec or 0), st.message)
            with self._state:
                self._answers[key] = answer
                while len(self._answers) > 256:
                    self._answers.pop(next(iter(self._answers)))
                self._state.notify_all()

    def _answer(self, key: str, timeout: float):
        """The controller's answer to the trajectory stamped ``key``: (accepted, takes over at [ns], message)."""
        with self._state:
            self._state.wait_for(lambda: key in self._answers, timeout=timeout)
            return self._answers.pop(key, None)

    def _on_path(self, data: bytes) -> None:
        with self._cond:                          # only enqueue: the worker decodes and plans
            self._sequence += 1
            self._pending.append((self._sequence, data, time.perf_counter()))
            self._cond.notify()

    # -- planning ---------------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._pending and self._running:
                    self._cond.wait()
                if not self._running:
                    return
                batch, self._pending = self._pending, []
                planner, values = self.planner, self._values
                self._busy = True
            try:
                if len(batch) > 1:
                    self._supersede(batch[:-1], batch[-1][0])
                self._handle(*batch[-1][:2], planner, values, received=batch[-1][2])
            except Exception as exc:             # never let one path take the node down
                self.get_logger().error(f"path {batch[-1][0]}: internal error {type(exc).__name__}: {exc}")
                self._report(batch[-1][0], _stamp_of(batch[-1][1]), "error", f"internal error {type(exc).__name__}: "
                             f"{exc}", None)
            finally:
                with self._cond:
                    self._busy = False

    def _supersede(self, older: list, newest: int) -> None:
        """One outcome for each path replaced by a newer one before it was planned (one message)."""
        message = f"superseded by path {newest} before it was planned"
        statuses = [self.diagnostics.status(PATH_STATUS, "warn", message, self._outcome(seq, _stamp_of(data),
                                                                                         "superseded", message))
                    for seq, data, _ in older]
        with self._cond:
            self._answered += len(older)
        self.diagnostics.publish(statuses)
        self.get_logger().info(f"paths {older[0][0]}..{older[-1][0]} ({len(older)}) superseded by path {newest}")

    def _robot_timeline(self, values: dict) -> tuple[Timeline | None, str]:
        """The timeline the robot follows, checked against its latest joint state, or (None, why not).

        The timeline of the trajectories this planner sent, if the controller's latest joint state
        agrees with it (if the controller never answered the last trajectory: whichever of the two
        timelines, without it or with it, the joint states follow); else the joint state held, if the
        robot is at rest there.
        """
        max_age = values["max_state_age_s"]
        with self._state:
            fresh = self._state.wait_for(lambda: self._joints is not None
                                         and time.monotonic() - self._joints[3] <= max_age, timeout=max_age)
            if not fresh:
                return None, (f"no joint states on {self.sub_joints.topic_name} in the last {max_age:g} s "
                              "(max_state_age_s); is the controller running?")
            stamp, pos, vel, _ = self._joints
            reported_pose = self._pose
        for sent in (self._sent, self._unconfirmed):
            if sent is not None and np.abs(sent.sample(stamp).positions - pos).max() <= MATCH_TOLERANCE:
                self._sent, self._unconfirmed = sent, None
                return sent, ""
        if np.abs(vel).max() > REST_SPEED:
            return None, ("the robot is moving on a motion this planner did not send (its joint states differ "
                          "from the trajectories sent); send the path again once it is at rest")
        fk = self.robot.forward_kinematics(pos[3:], pos[:3], reported_pose if reported_pose is not None
                                           else self._hold_pose)
        if not fk.converged:
            return None, "the robot's joint state cannot be assembled by forward kinematics"
        self._sent, self._unconfirmed = Timeline(pos), None     # at rest: it stays there until commanded
        self._hold_pose = fk.pose
        return self._sent, ""

    def _state_at(self, timeline: Timeline, at_ns: int) -> tuple[RobotState | None, str]:
        """The robot's state on ``timeline`` at ``at_ns`` (pose by FK near its waypoint poses), or (None, why)."""
        state = timeline.sample(at_ns)
        near = state.between_waypoints(self.robot.config.characteristic_length)
        fk = self.robot.forward_kinematics(state.positions[3:], state.positions[:3],
                                           self._hold_pose if near is None else near[0])
        if not fk.converged:
            return None, "the robot's joint state cannot be assembled by forward kinematics"
        return RobotState(fk.pose, state.positions, state.velocities), ""

    def _handle(self, seq: int, data: bytes, planner: RedundancyPlanner, values: dict, received: float) -> None:
        t0 = time.perf_counter()
        stamp = _stamp_of(data)
        try:
            arrays = decode_path(data)
        except MessageError as exc:
            self._report(seq, stamp, "error", str(exc), None)
            return
        try:
            poses = poses_from_path_arrays(arrays, values["frame_id"])
        except MessageError as exc:
            self._report(seq, stamp, "error", str(exc), None)
            return
        # Where the robot is now decides the side of the singularities the plan must stay on.
        timeline, reason = self._robot_timeline(values)
        now, reason = self._state_at(timeline, self.get_clock().now().nanoseconds) if timeline else (None, reason)
        if now is None:
            self._report(seq, stamp, "error", reason, None)
            return
        t_state = time.perf_counter()
        plan = planner.plan(poses, now)
        if not plan.success:
            self._report(seq, stamp, "error", plan.message, plan)
            return
        t_plan = time.perf_counter()
        # The take-over time comes after the plan, so only building and checking the trajectory, its
        # delivery and the controller's validation have to fit into the lead.
        start_ns = self.get_clock().now().nanoseconds + int(values["takeover_lead_ms"] * 1e6)
        start, reason = self._state_at(timeline, start_ns)
        if start is None:
            self._report(seq, stamp, "error", reason, plan)
            return
        motion = motion_for_plan(planner, plan, start, motion_settings(values))
        if not motion.success:
            self._report(seq, stamp, "error", motion.message, plan)
            return
        left_ms = (start_ns - self.get_clock().now().nanoseconds) / 1e6
        if left_ms < 0.2 * values["takeover_lead_ms"]:
            self._report(seq, stamp, "error", f"the motion was ready only {left_ms:.1f} ms before its take-over "
                         "time; raise takeover_lead_ms", plan)
            return
        traj = motion.trajectory
        # Only what can still be sampled (joint states up to max_state_age_s old) is kept.
        self._sent.prune(self.get_clock().now().nanoseconds - int(values["max_state_age_s"] * 1e9))
        before = self._sent.copy()
        self._sent.switch(start_ns, traj)
        t_motion = time.perf_counter()
        self._publish(plan, traj, start_ns, values)
        t_published = time.perf_counter()
        if values["confirm_with_controller"]:
            answer = self._answer(_ns_key(start_ns), timeout=values["takeover_lead_ms"] / 1e3 + 1.0)
            if answer is None:                    # the joint states will tell which timeline it follows
                self._sent, self._unconfirmed = before, self._sent
                self._report(seq, stamp, "error", "the controller did not answer the trajectory (is it running? "
                             "next to a controller without diagnostics set confirm_with_controller:=false)", plan)
                return
            accepted, takes_over, message = answer
            if not accepted:
                self._sent = before
                self._report(seq, stamp, "error", f"the controller refused the trajectory: {message}", plan)
                return
            if takes_over != start_ns:            # it started late (it was at rest): follow its clock
                self._sent = before
                self._sent.switch(takes_over, traj)
        t_end = time.perf_counter()
        self._report(seq, stamp, "ok", motion.message, plan, extra={
            "handling_time_ms": f"{(t_end - t0) * 1e3:.3f}", "queued_ms": f"{(t0 - received) * 1e3:.3f}",
            # where the time went: message in -> robot state -> plan -> motion -> published -> controller's answer
            "time_split_ms": " ".join(f"{(b - a) * 1e3:.2f}" for a, b in
                                      zip((t0, t_state, t_plan, t_motion, t_published),
                                          (t_state, t_plan, t_motion, t_published, t_end))),
            "trajectory_points_sent": len(traj.times),
            "trajectory_duration_s": f"{traj.duration:.3f}", "trajectory_stamp": _ns_key(start_ns),
            "motion_min_dexterity": f"{motion.check.min_dexterity:.4f}"})
        self.pub_markers.publish(self._markers(plan, values["frame_id"]))

    def _publish(self, plan: Plan, traj, start_ns: int, values: dict) -> None:
        cfg = self.robot.config
        free = [cfg.prismatic_joints[i] for i in self.robot.free_actuators]
        # Encoded with numpy and published as CDR bytes: rclpy's message objects cost ~40x more.
        self.pub_actuators.publish(encode_joint_state(free, plan.q_r, None, values["frame_id"],
                                                      self.get_clock().now().to_msg()))
        self.pub_trajectory.publish(encode_joint_trajectory(cfg.joint_names, traj.times, traj.positions,
                                                            traj.velocities, values["frame_id"],
                                                            stamp=(start_ns // 1_000_000_000,
                                                                   start_ns % 1_000_000_000)))

    # -- outputs ----------------------------------------------------------------------------------
    def _diagnose(self) -> None:
        """Publish the 1 Hz node status, with each of the node's endpoints' own count of matched peers.

        The counts let a client tell that the planner hears its path publisher, which its own view of
        the planner's subscription does not prove (DDS discovery is not symmetric in time).
        """
        with self._cond:
            state = "planning" if self._busy or self._pending else "idle"
            values = {"state": state, "paths_received": self._sequence, "paths_answered": self._answered,
                      "variant": self.planner.settings.variant}
        values.update({"path_publishers": self.sub_path.get_publisher_count(),
                       "joint_states_publishers": self.sub_joints.get_publisher_count(),
                       "trajectory_subscribers": self.pub_trajectory.get_subscription_count(),
                       "actuators_subscribers": self.pub_actuators.get_subscription_count(),
                       "diagnostics_subscribers": self.diagnostics.publisher.get_subscription_count()})
        self.diagnostics.report(NODE_STATUS, "ok", state, values)

    @staticmethod
    def _outcome(seq: int, stamp: str, status: str, reason: str) -> dict:
        return {"path_seq": seq, "path_stamp": stamp, "status": status, "reason": reason}

    def _report(self, seq: int, stamp: str, level: str, message: str, plan: Plan | None, extra=None) -> None:
        """The one outcome of path ``seq``: diagnostics and one log line."""
        values = self._outcome(seq, stamp, level, "" if level == "ok" else message)
        if plan is not None:
            values.update({"planning_time_ms": f"{plan.elapsed_s * 1e3:.3f}", "evaluations": plan.evaluations,
                           "iterations": plan.iterations, "optimization_points": len(plan.optimization_points),
                           "trajectory_points": len(plan.trajectory_points),
                           "reduced_objective": f"{plan.reduced_objective:.6f}", "objective": f"{plan.objective:.6f}",
                           "q_r": " ".join(f"{v:.6f}" for v in plan.q_r), "variant": plan.variant})
        values.update(extra or {})
        if level == "ok":
            self.get_logger().info(f"path {seq} ok: q_r = [{values['q_r']}] m, planning "
                                   f"{values['planning_time_ms']} ms, {plan.evaluations} FEs, "
                                   f"F = {plan.objective:.4f}; {message}")
        else:
            self.get_logger().error(f"path {seq} refused: {message}")
        with self._cond:
            self._answered += 1
        self.diagnostics.report(PATH_STATUS, level, message, values)

    def _markers(self, plan: Plan, frame: str) -> MarkerArray:
        stamp = self.get_clock().now().to_msg()
        out = MarkerArray(markers=[Marker(action=Marker.DELETEALL)])

        def marker(ns, kind, mid=0, **kw):
            m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD, **kw)
            m.header.frame_id, m.header.stamp = frame, stamp
            m.pose.orientation.w = 1.0
            return m

        def pts(xy):
            return [Point(x=float(a), y=float(b), z=0.0) for a, b in xy]

        path = marker("path", Marker.LINE_STRIP, points=pts(plan.trajectory_points[:, :2]))
        path.scale.x, path.color.g, path.color.a = 0.003, 0.8, 1.0
        opt = marker("optimization_points", Marker.SPHERE_LIST, points=pts(plan.optimization_points[:, :2]))
        opt.scale.x = opt.scale.y = opt.scale.z = 0.008
        opt.color.r, opt.color.a = 1.0, 1.0
        out.markers += [path, opt]
        for i, ((x, y, _), rho) in enumerate(zip(plan.optimization_points, plan.optimization_radii)):
            disc = marker("discs", Marker.CYLINDER, mid=i)
            disc.pose.position.x, disc.pose.position.y = float(x), float(y)
            disc.scale.x = disc.scale.y = float(max(2 * rho, self.map.delta))
            disc.scale.z, disc.color.b, disc.color.a = 0.001, 1.0, 0.25
            out.markers.append(disc)
        link = self.robot.linkage(plan.trajectory_points[:1], plan.lambdas, plan.theta[:1])
        lines = []
        for i in range(3):
            lines += [link.base[0, i], link.elbow[0, i], link.elbow[0, i], link.platform[0, i],
                      link.platform[0, i], link.platform[0, (i + 1) % 3]]
        robot = marker("robot", Marker.LINE_LIST, points=pts(lines))
        robot.scale.x, robot.color.r, robot.color.g, robot.color.b, robot.color.a = 0.006, 0.3, 0.3, 0.3, 1.0
        out.markers.append(robot)
        return out

    def destroy_node(self):
        with self._cond:
            self._running = False
            self._cond.notify()
        self._worker.join(timeout=2.0)
        return super().destroy_node()


def _stamp_of(data: bytes) -> str:
    """The header stamp of a serialized path as 'sec.nanosec', which its outcome names; '' if garbled."""
    stamp = header_stamp(data)
    return "" if stamp is None else f"{stamp[0]}.{stamp[1]:09d}"


def _ns_key(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


HELP = help_text("planner_node", "Plans the redundant actuators q_r of the 3(P)RRR for each path (Niemann et al., "
                 "AIM 2013) and sends the joint trajectory to the controller.", PARAMETERS, TOPICS)


def main(args=None) -> int:
    return run(PlannerNode, "prrr_planner", (StartupError,), args, HELP)


if __name__ == "__main__":
    raise SystemExit(main())
