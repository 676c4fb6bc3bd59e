"""The planner node's link to the robot: where it is (joint states, pose), what it was sent, whether it ran.

Joint states and the controller's pose come on demand (no callback at 100 Hz: they wait in their
subscriptions' history and are taken when a path is planned or confirmed, :mod:`.on_demand`); the
:class:`~prrr_planner.core.execution.tracker.Tracker` keeps the timeline of the trajectories sent (what
was commanded), which the joint states only check; trajectories go out as CDR bytes, each beginning
with the running motion's continuation (:func:`~prrr_planner.core.execution.handover.hand_over`); a
take-over is confirmed from the joint states (:class:`.execution_watch.ExecutionWatch`), with the
controller's answers on ``/diagnostics`` as evidence, never as proof.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from prrr_planner.core.execution.handover import HandOver, hand_over, withdrawal
from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.execution.tracker import JointReading, RestNotYetKnown, StateUnknown, Tracker, Verdict
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.nodes import protocol
from prrr_planner.nodes.cdr import encode_joint_trajectory
from prrr_planner.nodes.common import DIAGNOSTICS, TRAJECTORIES
from prrr_planner.nodes.execution_watch import ExecutionWatch, Watched, refusal_reason
from prrr_planner.nodes.joint_state_inbox import JointStateInbox, clock_problem
from prrr_planner.nodes.on_demand import LATEST, ON_DEMAND, LatestPose, OnDemand, taker, unused
from prrr_planner.nodes.planner_settings import PlannerNodeSettings


class RobotLink:
    """Joint states and pose in, trajectories out, take-overs confirmed: the planner's side of the controller.

    Parameters
    ----------
    node : rclpy.node.Node
        The planner node (its entities are created on it, in its namespace).
    robot : Robot
    settings : PlannerNodeSettings
        At start (``controller_name``, the state check); later calls take the current settings.
    report_execution : callable(seq, Execution, message, stamp_key)
        Where the execution watch reports what the robot did with a path's trajectory.
    now_ns : callable() -> int
        The planner's ROS time, ns.
    """

    def __init__(self, node, robot: Robot, settings: PlannerNodeSettings, report_execution, now_ns):
        self._node, self._robot, self._now_ns = node, robot, now_ns
        controller = settings.controller_name
        self.tracker = Tracker(robot, settings.state_check)
        on_demand = OnDemand()
        self.sub_joints = node.create_subscription(JointState, "joint_states", unused, ON_DEMAND, raw=True,
                                                   callback_group=on_demand)
        self.sub_pose = node.create_subscription(PoseStamped, f"{controller}/end_effector_pose", unused,
                                                 LATEST, raw=True, callback_group=on_demand)
        self.inbox = JointStateInbox(robot.config.joint_names, now_ns, taker(self.sub_joints), node.context.ok)
        self.last_pose = LatestPose(self.sub_pose)
        self.watch = ExecutionWatch(self.tracker, self.inbox, report_execution)
        self.pub_trajectory = node.create_publisher(JointTrajectory, f"{controller}/joint_trajectory", TRAJECTORIES)
        # The controller's answers to our trajectories (evidence for an outcome, never enough for ok).
        self._controller_status = protocol.status_name(f"{node.get_namespace().rstrip('/')}/{controller}",
                                                       protocol.EXECUTION_STATUS)
        self.answers = protocol.Answers()
        self.sub_answers = node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                                    DIAGNOSTICS)

    def _on_diagnostics(self, arr: DiagnosticArray) -> None:
        """Keep the controller's answers; a status named like one that is malformed is ignored (one warning)."""
        for st in arr.status:
            if st.name != self._controller_status:
                continue
            answer = protocol.parse_answer(protocol.values_of(st), st.message)
            if isinstance(answer, protocol.Unreadable):
                self._node.get_logger().warning(f"ignoring a status named '{st.name}' that is no answer of the "
                                                f"controller: {answer.why}", throttle_duration_sec=10.0)
            elif answer is not None:
                self.answers.put(answer)

    # -- where the robot is ---------------------------------------------------------------------------
    def readings(self, settings: PlannerNodeSettings) -> list:
        """The recent joint states (oldest first; the newest with the last pose), fresh and on a known clock.

        Raises
        ------
        StateUnknown
            None in the last ``max_state_age_s``, or their stamps off the planner's clock by more than
            ``max_clock_offset_ms``.
        """
        # The newest and, for telling rest, the rest window's worth (1.5 times, for the spacing of the stamps).
        readings = self.inbox.readings(settings.max_state_age, 1.5e-9 * self.tracker.check.rest_window_ns)
        if not readings:
            raise StateUnknown(f"no joint states on {self.sub_joints.topic_name} in the last "
                               f"{settings.max_state_age:g} s (max_state_age_s); is the controller running?")
        problem = clock_problem(self.inbox.clock_offset_ns(), settings.max_clock_offset_ns)
        if problem:
            raise StateUnknown(f"{problem} (more than max_clock_offset_ms {settings.max_clock_offset * 1e3:g}): "
                               "synchronize the clocks (or the joint states arrive that late)")
        newest = readings[-1]
        readings[-1] = JointReading(newest.stamp_ns, newest.positions, newest.velocities, self.last_pose())
        return readings

    def ready(self, settings: PlannerNodeSettings) -> bool:
        """Whether :meth:`robot_now` can answer without waiting: the robot followed, a fresh joint state at hand."""
        return self.tracker.timeline is not None and self.inbox.fresh(settings.max_state_age)

    def robot_now(self, settings: PlannerNodeSettings) -> RobotState:
        """Where the robot is now, on the commanded timeline checked by the newest joint states (StateUnknown).

        A robot still in too few joint states to tell rest (a controller that just started, or one that
        paused its stream) is given up to the rest window again for more of them before the path is refused.
        """
        deadline = time.monotonic() + 1e-9 * self.tracker.check.rest_window_ns
        while True:
            readings = self.readings(settings)
            self.watch.look(readings[-1])     # a path given up on that runs after all is reported first
            try:
                self.tracker.follow(readings)
            except RestNotYetKnown:
                left = deadline - time.monotonic()
                if left <= 0.0 or self.inbox.reading_at_or_after(readings[-1].stamp_ns + 1, left) is None:
                    raise
                continue
            return self.tracker.state_at(self._now_ns())

    # -- what it is sent --------------------------------------------------------------------------------
    def take_over(self, motion, takeover_ns: int, sent_ns: int, settings: PlannerNodeSettings) -> HandOver:
        """The hand-over of ``motion`` at ``takeover_ns``, entered in the tracker as sent at ``sent_ns``."""
        # Stamped before it can arrive, on any controller clock within max_clock_offset_ms: the controller
        # enters it mid-way, on the running motion's own continuation (no bridge).
        handover = hand_over(self._robot, self.tracker.timeline, sent_ns - settings.max_clock_offset_ns,
                             takeover_ns, motion, self.tracker.hold_pose)
        # Only what can still be sampled (joint states up to max_state_age_s old) is kept.
        self.watch.replaced()
        self.tracker.send(handover.stamp_ns, takeover_ns, handover.trajectory,
                          sent_ns - round(settings.max_state_age * 1e9))
        return handover

    def send(self, traj, stamp_ns: int, settings: PlannerNodeSettings) -> None:
        """Publish ``traj`` (time 0 at ``stamp_ns``) to the controller as CDR bytes."""
        self.pub_trajectory.publish(encode_joint_trajectory(
            self._robot.config.joint_names, traj.times, traj.positions, traj.velocities, settings.frame_id,
            stamp=divmod(stamp_ns, protocol.NS_PER_S), accelerations=traj.accelerations))

    # -- whether it ran ---------------------------------------------------------------------------------
    def confirm(self, seq: int, handover: HandOver, settings: PlannerNodeSettings) -> str | None:
        """None once the joint states show the robot on the new motion after its take-over, else the reason.

        Blocks until they tell (or ``confirm_timeout_s`` after the take-over, or after the controller came back
        from a stall across it; then the trajectory is withdrawn).
        """
        key = protocol.ns_key(handover.stamp_ns)
        wait_s = (handover.takeover_ns - self._now_ns()) * 1e-9 + settings.confirm_timeout
        sent = Watched(seq, key, handover.stamp_ns + round(handover.trajectory.duration * 1e9))
        before = self.tracker.sent.before
        try:
            verdict = self.watch.confirm(sent, handover, wait_s, lambda: self.answers.refusal(key) is not None,
                                         after_stall_s=settings.confirm_timeout)
        except protocol.ShutDown:
            raise protocol.ShutDown("its trajectory went to the controller, the joint states had not confirmed it "
                                    "yet") from None
        if verdict is Verdict.TAKEN_OVER:
            return None
        if verdict is None:
            self._withdraw(before, sent.end_ns, settings)
        return refusal_reason(verdict, self.answers.refusal(key), settings.confirm_timeout)

    def _withdraw(self, before, given_up_end_ns: int, settings: PlannerNodeSettings) -> None:
        """Send the motion without the trajectory given up on again (its continuation to its end, stamped now).

        A controller that receives both takes the newer, so the one given up on never runs after it. The
        withdrawal lasts (at rest at its end) as long as the one given up on would run: after a controller
        stall both may arrive late, together (a reliable writer resends what a stopped reader missed), and
        a JTC refuses a trajectory that ends before it arrives.
        """
        now = self._now_ns()
        stamp = now - settings.max_clock_offset_ns
        end = max(now + settings.takeover_lead_ns, given_up_end_ns)
        self.send(withdrawal(self._robot, before, stamp, now, end, self.tracker.hold_pose), stamp, settings)
