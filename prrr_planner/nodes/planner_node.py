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

A path that finds the node idle is planned and published at once on the thread that received it (waking
another thread costs 0.5-1 ms on a shared machine); the worker thread then confirms it. Paths that come
while one is in hand are queued (every path DDS delivers is kept: KEEP_ALL); the worker plans the newest
and reports the others as superseded. One path is in hand at a time, on either thread. A motion is published
only if the core's invariant holds (``RedundancyPlanner.plan_motion``: safe along the whole continuous motion, ending at
the path's last pose). It begins from the state the robot will have when it takes over: the planner
keeps the timeline of the trajectories it sent (what it commanded) and plans from it; the joint states
are a plausibility check of it (``state_tolerance``, ``state_lag_ms``; none older than
``max_state_age_s``). The trajectory begins with the continuation of the running motion, stamped
``max_clock_offset_ms`` before it is sent (``core/execution/handover.py``), so a controller that replaces
at receipt (Jazzy's joint_trajectory_controller) and one that keeps the old trajectory until the stamp
execute the same motion. A path is ok only once the joint states show the robot on its motion after the
take-over; ``<node>: execution`` then reports done or deviated.
"""

from __future__ import annotations

import time

import numpy as np
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from prrr_planner.core import jit
from prrr_planner.core.execution.handover import HandOver
from prrr_planner.core.execution.tracker import StateUnknown
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.motion import Motion, RobotState, motion_for_plan
from prrr_planner.core.planner import Plan, RedundancyPlanner
from prrr_planner.nodes import protocol
from prrr_planner.nodes.cdr import decode_path, encode_joint_state
from prrr_planner.nodes.common import (
    LATCHED,
    PATHS,
    Diagnostics,
    SetupWatch,
    declare,
    help_text,
    robot_id,
    shutdown_line,
    warm_up_kernels,
)
from prrr_planner.nodes.conversions import MessageError, poses_from_path_arrays
from prrr_planner.nodes.joint_state_inbox import IDLE_REFRESH_S, clock_problem
from prrr_planner.nodes.markers import plan_markers
from prrr_planner.nodes.path_outcome import (
    PublishedPath,
    job_values,
    ok_figures,
    peak_shares,
    plan_figures,
    shutdown_text,
)
from prrr_planner.nodes.path_turns import PathJob, PathTurns, Steps
from prrr_planner.nodes.planner_settings import (
    DECLARED,
    PARAMETERS,
    TOPICS,
    PlannerNodeSettings,
    check_values,
    settings_from,
)
from prrr_planner.nodes.robot_link import RobotLink
from prrr_planner.nodes.spin import run
from prrr_planner.resources import default_map, default_robot_yaml

__all__ = ["PARAMETERS", "TOPICS", "PlannerNode", "StartupError", "main"]
WATCH_PERIOD_S = 0.1          # how often an execution being watched is looked at while no path comes


class StartupError(RuntimeError):
    """The node cannot serve with this configuration (bad robot config or map)."""


class _Refusal(Exception):  # noqa: N818 - internal: a path refused after its plan exists
    """A path refused once planned: the reason, and the plan its outcome reports."""

    def __init__(self, reason: str, plan: Plan | None):
        super().__init__(reason)
        self.plan = plan


class PlannerNode(Node):
    """The planner node; see the module docstring for its interface."""

    def __init__(self, **kwargs):
        super().__init__("prrr_planner", **kwargs)
        try:
            values = declare(self, DECLARED)
        except (ParameterException, InvalidParameterTypeException) as exc:   # e.g. out of range
            raise StartupError(f"parameter: {exc}") from None
        # The robot first: the joint_limits.* parameters apply over its robot.yaml's limits.
        self.robot, self.map, self._map_path = self._load(values["robot_config"], values["map_file"])
        self._robot_limits = self.robot.config.motion_limits
        reason = check_values(values, self._robot_limits)
        if reason:
            raise StartupError(f"bad parameters: {reason}")
        self._values, self.settings = values, settings_from(values, self._robot_limits)
        self.planner = RedundancyPlanner(self.robot, self.map, self.settings.planner)
        # Joint states and pose in (on demand), trajectories out, take-overs confirmed.
        self.link = RobotLink(self, self.robot, self.settings, self._report_execution, self._now_ns)
        self.diagnostics = Diagnostics(self, robot_id(self, self.settings.robot_id))
        self.pub_actuators = self.create_publisher(JointState, "~/redundant_actuators", LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self.sub_path = self.create_subscription(Path, "~/path", self._on_path, PATHS, raw=True)

        self.turns = PathTurns(Steps(ready=lambda: self.link.ready(self.settings),
                                     snapshot=lambda: (self.planner, self.settings),
                                     start=lambda job, context: self._start(job, *context), finish=self._finish,
                                     supersede=self._supersede, idle=self._idle, failed=self._failed,
                                     idle_period=lambda: WATCH_PERIOD_S if self.link.watch.active else IDLE_REFRESH_S))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._setup = SetupWatch(self, DECLARED)
        self.create_timer(1.0, self._diagnose)
        self._warm_up()
        link = self.link
        self.get_logger().info(f"ready: r = {self.robot.redundancy}, map {self._map_path}, variant "
                               f"{self.planner.settings.variant}; paths on {self.sub_path.topic_name}, trajectories "
                               f"to {link.pub_trajectory.topic_name}, robot state from {link.sub_joints.topic_name}")

    # -- configuration ----------------------------------------------------------------------------
    def _warm_up(self) -> None:
        """Compile (or load from the cache) the kernels and run one plan, so the first path is as fast as the rest."""
        warm_up_kernels(self.get_logger(), RedundancyPlanner.warm_up, jit.KERNEL_CACHE_DIR, jit.prune_caches)
        start = RobotState.at_rest(self.robot)
        path = start.pose + np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.01, 0.0]])
        motion_for_plan(self.planner, self.planner.plan(path, start), start, self.settings.motion)

    @staticmethod
    def _load(robot_config: str, map_file: str) -> tuple[Robot, object, str]:
        robot_yaml = robot_config or str(default_robot_yaml())
        try:
            robot = Robot.from_yaml(robot_yaml)
            map_file = map_file or str(default_map(robot.redundancy))
            return robot, load_map(map_file, robot, robot_yaml=robot_yaml), map_file
        except ValueError as exc:
            raise StartupError(str(exc)) from None

    def _validate_parameters(self, params) -> SetParametersResult:
        """Refuse a change that would make an invalid planner (no side effects here)."""
        reason = check_values({**self._values, **{p.name: p.value for p in params}}, self._robot_limits)
        if reason:
            self.get_logger().warning(f"parameter change refused: {reason}")
            refused = protocol.Outcome.REFUSED
            self.diagnostics.report(protocol.PATH_STATUS, refused.level, f"parameter change refused: {reason}",
                                    {protocol.OUTCOME: refused.value})
        return SetParametersResult(successful=not reason, reason=reason)

    def _apply_parameters(self, params) -> None:
        with self.turns.lock:                     # swap between plans, never during one
            self._values = {**self._values, **{p.name: p.value for p in params}}
            self.settings = settings_from(self._values, self._robot_limits)
            self.link.tracker.check = self.settings.state_check
            if self.settings.planner != self.planner.settings:
                self.planner = RedundancyPlanner(self.robot, self.map, self.settings.planner,
                                                 coverer=self.planner.coverer)

    # -- inputs -----------------------------------------------------------------------------------
    def _on_path(self, data: bytes) -> None:
        self.turns.receive(data)

    # -- planning ---------------------------------------------------------------------------------
    def _idle(self) -> None:
        """While no path comes: the joint states taken ahead, the execution watched."""
        self._take_joint_states_ahead()
        if self.link.watch.active:
            self.link.watch.look()

    def _failed(self, job: PathJob | None, exc: Exception) -> None:
        """An unexpected error of a step: the path's one outcome (error), or one log line of the idle work.

        Once the node is shut down (SIGINT, SIGTERM) nothing can be published: a path in hand gets one
        line on stderr, which says what its outcome would have been where that is known.
        """
        if isinstance(exc, protocol.ShutDown) or not self.context.ok():
            if job is not None:
                shutdown_line(self, shutdown_text(job.seq, exc))
            return
        message = f"internal error {type(exc).__name__}: {exc}"
        if job is None:
            self.get_logger().error(f"watching the execution: {message}", throttle_duration_sec=10.0)
            return
        self.get_logger().error(f"path {job.seq}: {message}")
        self._report(job, protocol.Outcome.ERROR, message, None)

    def _take_joint_states_ahead(self) -> None:
        """The joint states waiting now, taken and decoded, so that the next path finds a few, not 128."""
        try:
            self.link.inbox.refresh()
        except Exception as exc:                 # e.g. the subscription going at shutdown: a plan takes them itself
            self.get_logger().warning(f"taking the joint states ahead: {type(exc).__name__}: {exc}",
                                      throttle_duration_sec=10.0)

    def _supersede(self, older: list[PathJob], newest: int) -> None:
        """One outcome for each path replaced by a newer one before it was planned (one message)."""
        message = f"superseded by path {newest} before it was planned"
        outcome = protocol.Outcome.SUPERSEDED
        statuses = [self.diagnostics.status(protocol.PATH_STATUS, outcome.level, message,
                                            job_values(job, outcome, message)) for job in older]
        with self.turns.lock:
            self.turns.answered += len(older)
        self.diagnostics.publish(statuses)
        self.get_logger().info(f"paths {older[0].seq}..{older[-1].seq} ({len(older)}) superseded by path {newest}")

    def _start(self, job: PathJob, planner: RedundancyPlanner, settings: PlannerNodeSettings) -> PublishedPath | None:
        """Decode -> where the robot is (tracker) -> plan and motion -> published; None if answered (refused)."""
        marks = [time.perf_counter()]
        try:
            poses = poses_from_path_arrays(decode_path(job.data), settings.frame_id)
            # Where the robot is now decides the side of the singularities the plan must stay on.
            now = self.link.robot_now(settings)
            marks.append(time.perf_counter())
            if self._debug:
                moving = "moving" if now.running is not None else "at rest"
                self.get_logger().debug(f"path {job.seq}: {len(poses)} poses, queued "
                                        f"{(marks[0] - job.received) * 1e3:.2f} ms; the robot {moving} at the "
                                        f"joints {np.array2string(now.joints, precision=5)}")
            plan, motion, handover = self._plan_motion(planner, poses, now, settings, marks)
            self._publish(plan, handover, settings)
            marks.append(time.perf_counter())
        except (MessageError, StateUnknown) as exc:
            self._report(job, protocol.Outcome.ERROR, str(exc), None)
            return None
        except _Refusal as exc:
            self._report(job, protocol.Outcome.ERROR, str(exc), exc.plan)
            return None
        return PublishedPath(job, planner, settings, plan, motion, handover, marks)

    def _finish(self, p: PublishedPath) -> None:
        """Confirmed from the joint states (or refused), then the one outcome of the path."""
        try:
            reason = self.link.confirm(p.job.seq, p.handover, p.settings)
        except (MessageError, StateUnknown) as exc:
            self._report(p.job, protocol.Outcome.ERROR, str(exc), None)
            return
        if reason is not None:
            self._report(p.job, protocol.Outcome.ERROR, reason, p.plan)
            return
        p.marks.append(time.perf_counter())
        limits = p.settings.motion.joint_limits                 # the limits motion_for_plan timed it under
        shares = peak_shares(p.motion.trajectory, p.planner.robot.config.motion_limits if limits is None else limits,
                             p.planner.compiled)
        extra = ok_figures(p.job, p.marks, p.motion, p.handover, shares)
        if self._debug:
            self.get_logger().debug(f"path {p.job.seq}: robot state, plan, motion, publish, confirmation "
                                    f"{extra['time_split_ms']} ms; {extra['trajectory_points_sent']} points sent, "
                                    f"taking over at {extra[protocol.TAKES_OVER_AT]}")
        self._report(p.job, protocol.Outcome.OK, p.motion.message, p.plan, extra=extra)
        try:                                     # answered: a failing picture must not answer it again
            self.pub_markers.publish(plan_markers(self.robot, p.plan, self.map.delta, p.settings.frame_id,
                                                  self.get_clock().now().to_msg()))
        except Exception as exc:                 # (after a shutdown: nothing to say, the outcome went out)
            if not self.context.ok():
                return
            self.get_logger().warning(f"path {p.job.seq}: markers not published: {type(exc).__name__}: {exc}",
                                      throttle_duration_sec=10.0)

    def _plan_motion(self, planner: RedundancyPlanner, poses, now: RobotState, settings: PlannerNodeSettings,
                     marks: list) -> tuple[Plan, Motion, HandOver]:
        """The plan from ``now``, its checked motion from the take-over, and the hand-over sent to the tracker."""
        plan = planner.plan(poses, now)
        if not plan.success:
            raise _Refusal(plan.message, plan)
        marks.append(time.perf_counter())
        # The take-over time comes after the plan, so only building and checking the trajectory and
        # its delivery to the controller have to fit into the lead.
        takeover_ns = self._now_ns() + settings.takeover_lead_ns
        try:
            start = self.link.tracker.state_at(takeover_ns)
        except StateUnknown as exc:
            raise _Refusal(str(exc), plan) from None
        motion = motion_for_plan(planner, plan, start, settings.motion)
        if not motion.success:
            raise _Refusal(motion.message, plan)
        sent_ns = self._now_ns()
        left_ms = (takeover_ns - sent_ns) / 1e6
        if left_ms < 0.2 * settings.takeover_lead * 1e3:
            raise _Refusal(f"the motion was ready only {left_ms:.1f} ms before its take-over time, too late to "
                           "arrive before it; raise takeover_lead_ms", plan)
        handover = self.link.take_over(motion.trajectory, takeover_ns, sent_ns, settings)
        marks.append(time.perf_counter())
        return plan, motion, handover

    def _publish(self, plan: Plan, handover: HandOver, settings: PlannerNodeSettings) -> None:
        cfg = self.robot.config
        free = [cfg.prismatic_joints[i] for i in self.robot.free_actuators]
        # Encoded with numpy and published as CDR bytes: building rclpy message objects costs far more.
        # The trajectory first: the controller waits for it, the actuators' setting is for the record.
        self.link.send(handover.trajectory, handover.stamp_ns, settings)
        try:
            self.pub_actuators.publish(encode_joint_state(free, plan.q_r, None, settings.frame_id,
                                                          self.get_clock().now().to_msg()))
        except Exception as exc:                 # the trajectory is out: its path goes on to its confirmation
            self.get_logger().warning(f"the redundant actuators' setting was not published: {type(exc).__name__}: "
                                      f"{exc}", throttle_duration_sec=10.0)

    def _report_execution(self, seq: int, execution: protocol.Execution, message: str, stamp_key: str) -> None:
        """One finding of what the robot did with path ``seq``'s trajectory, on ``<node>: execution``."""
        if not self.context.ok():               # nowhere to go; the path's own outcome says it once (_failed)
            return
        values = {protocol.PATH_SEQ: seq, protocol.EXECUTION: execution.value, protocol.TRAJECTORY_STAMP: stamp_key}
        if execution.level != "ok":
            self.get_logger().warning(f"path {seq}: {execution.value}: {message}")
        self.diagnostics.report(protocol.EXECUTION_STATUS, execution.level, f"path {seq}: {message}", values)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    @property
    def _debug(self) -> bool:
        """Whether this node logs at debug level (``--log-level <node>:=debug``, ``log_level:=debug``)."""
        return self.get_logger().is_enabled_for(LoggingSeverity.DEBUG)

    # -- outputs ----------------------------------------------------------------------------------
    def _diagnose(self) -> None:
        """Publish the 1 Hz node status, with each of the node's endpoints' own count of matched peers.

        The counts let a client tell that the planner hears its path publisher, which its own view of
        the planner's subscription does not prove (DDS discovery is not symmetric in time).
        """
        with self.turns.lock:
            state = "planning" if self.turns.planning else "idle"
            values = {"state": state, "paths_received": self.turns.received, "paths_answered": self.turns.answered,
                      "variant": self.planner.settings.variant}
        values.update({"path_publishers": self.sub_path.get_publisher_count(),
                       "joint_states_publishers": self.link.sub_joints.get_publisher_count(),
                       "trajectory_subscribers": self.link.pub_trajectory.get_subscription_count(),
                       "actuators_subscribers": self.pub_actuators.get_subscription_count(),
                       "diagnostics_subscribers": self.diagnostics.publisher.get_subscription_count()})
        offset = self.link.inbox.clock_offset_ns()
        if offset is not None:
            values["joint_states_behind_ms"] = f"{offset / 1e6:.1f}"    # clock offset + shortest delivery
        problems = self._setup.problems()
        problem = clock_problem(offset, self.settings.max_clock_offset_ns)
        if problem:
            problems["clock_offset"] = problem
        values.update(problems)
        self.diagnostics.report(protocol.NODE_STATUS, "warn" if problems else "ok", state, values)

    def _report(self, job: PathJob, outcome: protocol.Outcome, message: str, plan: Plan | None, extra=None) -> None:
        """The one outcome of path ``job``: diagnostics and one log line."""
        if not self.context.ok():                # neither the log line's /rosout copy nor the status can go out
            raise protocol.ShutDown(f"{outcome.value}: {message}")
        values = job_values(job, outcome, "" if outcome is protocol.Outcome.OK else message)
        if plan is not None:
            values.update(plan_figures(plan))
        values.update(extra or {})
        if outcome is protocol.Outcome.OK:
            self.get_logger().info(f"path {job.seq} ok: q_r = [{values['q_r']}] m, planning "
                                   f"{values['planning_time_ms']} ms, {plan.evaluations} FEs, "
                                   f"F = {plan.objective:.4f}; {message}")
        else:
            self.get_logger().error(f"path {job.seq} refused: {message}")
        with self.turns.lock:
            self.turns.answered += 1
        try:
            self.diagnostics.report(protocol.PATH_STATUS, outcome.level, message, values)
        except protocol.ShutDown:                # shut down since the check above: the log line went out
            raise protocol.ShutDown(f"{outcome.value}, as logged above") from None

    def destroy_node(self):
        left = self.turns.stop()
        if left is not None:                     # still planning or confirming: the process ends without it
            shutdown_line(self, shutdown_text(left.seq, protocol.ShutDown(protocol.ShutDown.GENERIC)))
        return super().destroy_node()


HELP = help_text("planner_node", "Plans the redundant actuators q_r of the 3(P)RRR for each path (Niemann et al., "
                 "AIM 2013) and sends the joint trajectory to the controller.", DECLARED, TOPICS)


def main(args=None) -> int:
    return run(PlannerNode, "prrr_planner", (StartupError,), args, HELP)


if __name__ == "__main__":
    raise SystemExit(main())
