"""The planner and controller nodes as real processes over real DDS (loopback, own domain id).

What is checked is what the robot does: the trajectories on the wire, the controller's own answers,
its joint states (stamped with the time they hold at) and the platform pose by kinematics written in
the tests (test/independent.py).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from builtin_interfaces.msg import Duration  # noqa: E402
from independent import independent_fk  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from prrr_planner.core.execution.limit_check import limit_ratios  # noqa: E402
from prrr_planner.core.execution.trajectory import JointTrajectory as CoreTrajectory  # noqa: E402
from prrr_planner.core.kinematics.robot import Robot  # noqa: E402
from prrr_planner.core.motion import RobotState  # noqa: E402
from prrr_planner.core.planner import RedundancyPlanner  # noqa: E402
from prrr_planner.nodes import protocol  # noqa: E402
from prrr_planner.nodes.client import ros_environment, running_nodes, start_node  # noqa: E402
from prrr_planner.tools.paths import circle  # noqa: E402

FAST = ["-p", "time_budget_ms:=20000.0", "-p", "stagnation:=25", "-p", "seed:=4", "-p", "max_poses:=500",
        "-p", "cartesian_speed_mps:=1.0", "-p", "reconfiguration_speed_mps:=0.5"]
JOINTS = ["prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3"]
ROBOT = Robot.from_yaml(ROBOT_YAML)
NS = 1_000_000_000



@pytest.fixture(scope="module")
def running(domain_id, tmp_path_factory, request):
    failed_before = request.session.testsfailed
    nodes = {"planner": ("planner_node", FAST), "controller": ("controller_node", [])}
    with running_nodes(nodes, domain_id=domain_id, log_dir=tmp_path_factory.mktemp("logs")) as run:
        yield run
    if request.session.testsfailed > failed_before:   # a failure here is only diagnosable with the nodes' side
        report = request.config.pluginmanager.getplugin("terminalreporter")
        for name in nodes:
            report.write_line(f"----- {name} -----\n{run.log(name)}")
    # Both nodes survived every bad input and stopped cleanly on SIGTERM.
    assert run.codes == {"planner": 0, "controller": 0}, (run.codes, run.log("planner"), run.log("controller"))


@pytest.fixture(scope="module")
def system(running):
    return running.client


def core_planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz",
                                        time_budget=20.0, stagnation=25, seed=4, max_poses=500, min_dexterity=0.05)


def wait_idle(client, timeout=30.0):
    """Wait until the controller is not executing, so the next trajectory starts from rest."""
    return client.controller_status(lambda v: v.get("state") in ("idle", "done"), timeout, since=client.mark())


def joints_now(client) -> np.ndarray:
    msg = client.inbox["joint_states"].wait_for(lambda m: True, 5.0, since=len(client.inbox["joint_states"].messages))
    return np.array(msg.position)


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def trajectory_for(client, out, since: int):
    """The trajectory the planner published for outcome ``out`` (matched by its header stamp)."""
    key = out["trajectory_stamp"]
    return client.inbox["trajectory"].wait_for(
        lambda m: f"{m.header.stamp.sec}.{m.header.stamp.nanosec:09d}" == key, 10.0, since=since)


def run_path(client, path, timeout=60.0):
    """Send a path from rest; return (outcome, the controller's 'done' status, final joint state)."""
    assert wait_idle(client) is not None
    mark = client.mark()
    out = client.outcome(client.publish_path(path), timeout=30.0)
    assert out is not None and out["status"] == "ok", out
    accepted = client.controller_status(lambda v: v.get("trajectory_stamp") == out["trajectory_stamp"], 10.0, mark)
    assert accepted is not None and accepted.get("accepted") == "true", accepted
    done = client.controller_status(lambda v: v["message"] == "trajectory done", timeout, since=mark)
    assert done is not None
    return out, done, joints_now(client)


def test_path_gives_actuators_and_trajectory_that_agree_with_the_core(system):
    path = circle((0.55, 0.45), 0.08, 60)
    assert wait_idle(system) is not None
    here = joints_now(system)
    n_traj = len(system.inbox["trajectory"].messages)
    before = time.time_ns()
    out = system.outcome(system.publish_path(path), timeout=30.0)
    assert out is not None and out["status"] == "ok", out
    # The node plans on the robot's side of the singularities: the same call with the robot's state.
    pose = independent_fk(ROBOT.config, here[None], ROBOT.config.home_pose)[0]
    expected = core_planner().plan(path, RobotState(pose, here))
    assert expected.success
    js = system.inbox["actuators"].wait_for(lambda m: True, 5.0)
    assert list(js.name) == ["prismatic_1", "prismatic_2", "prismatic_3"]
    np.testing.assert_allclose(js.position, expected.q_r, atol=1e-12)
    assert out["q_r"] == " ".join(f"{v:.6f}" for v in expected.q_r)
    assert int(out["evaluations"]) == expected.evaluations
    assert float(out["objective"]) == pytest.approx(expected.objective, abs=1e-6)
    assert int(out["optimization_points"]) == len(expected.optimization_points)
    traj = trajectory_for(system, out, n_traj)
    assert traj is not None and list(traj.joint_names) == JOINTS
    # Stamped before it was published (max_clock_offset_ms), so it begins with the robot's own motion (at rest
    # here) and the new motion takes over at an absolute time after the path was sent.
    takes_over = protocol.parse_stamp_key(out["takes_over_at"])
    assert before - 20_000_000 < stamp_ns(traj) < before + 20_000_000 < takes_over
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in traj.points])
    assert t[0] == 0 and np.all(np.diff(t) > 0)
    np.testing.assert_array_equal(traj.points[0].positions, here)      # begins where the robot is
    head = int(out["continuation_points"])
    assert t[head - 1] == pytest.approx((takes_over - stamp_ns(traj)) * 1e-9, abs=1e-9)
    for p in traj.points[:head]:                                       # holds there until the take-over
        np.testing.assert_array_equal(p.positions, here)
    last = np.array(traj.points[-1].positions)
    np.testing.assert_allclose(last[:3], expected.lambdas, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (last[3:] - expected.theta[-1]))), 0, atol=1e-9)
    assert all(len(p.velocities) == 6 for p in traj.points)
    # The peak shares of the limits it reports are those of the trajectory it sent (timed within the limits).
    q, v, a = (np.array([getattr(p, k) for p in traj.points]) for k in ("positions", "velocities", "accelerations"))
    sent = CoreTrajectory(t, q, v, accelerations=a)
    peaks = limit_ratios(sent, ROBOT.config.motion_limits).max(axis=1)
    for key, peak in zip(("peak_velocity_share", "peak_acceleration_share"), peaks):
        assert 0 < float(out[key]) <= 1 and float(out[key]) == pytest.approx(peak, abs=1e-4), (key, out[key], peak)


def assert_executed_as_sent(client, out, since: int, tolerance: float = 1e-4):
    """Every joint state from the stamp of ``out``'s trajectory to its end lies on it (ideal hardware).

    Allowing a controller cycle either way (the JTC commands one cycle ahead and ticks with jitter).
    """
    traj = trajectory_for(client, out, since)
    s0 = stamp_ns(traj)
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in traj.points])
    q, v, a = (np.array([getattr(p, k) for p in traj.points]) for k in ("positions", "velocities", "accelerations"))
    sent = CoreTrajectory(t, q, v, accelerations=a)
    states = [m for m in client.inbox["joint_states"].messages if s0 <= stamp_ns(m) <= s0 + round(t[-1] * NS)]
    assert len(states) > 10
    for m in states:
        window = sent.sample((stamp_ns(m) - s0) * 1e-9 + np.linspace(-0.012, 0.012, 25)).positions
        off = np.maximum(window.min(axis=0) - m.position, np.asarray(m.position) - window.max(axis=0)).max()
        assert off <= tolerance, (off, (stamp_ns(m) - s0) * 1e-9)


def assert_ends_at(client, path, joints):
    """The final joint state puts the platform at the path's last pose (independent FK), within 1e-6."""
    end = independent_fk(ROBOT.config, joints[None], path[-1])[0]
    assert np.hypot(*(end[:2] - path[-1, :2])) < 1e-6, end
    assert abs(np.angle(np.exp(1j * (end[2] - path[-1, 2])))) < 1e-6, end


def test_controller_ends_at_the_last_path_pose(system):
    path = circle((0.62, 0.5), 0.06, 40, closed=False)
    out, done, joints = run_path(system, path)
    end = np.array(done["pose"].split(), dtype=float)
    assert np.hypot(*(end[:2] - path[-1, :2])) < 1e-6 and abs(end[2] - path[-1, 2]) < 1e-6
    assert_ends_at(system, path, joints)
    pose = system.inbox["pose"].wait_for(
        lambda m: np.hypot(m.pose.position.x - path[-1, 0], m.pose.position.y - path[-1, 1]) < 1e-6, 5.0)
    assert pose is not None and pose.header.frame_id == "prrr_base"
    assert float(done["min_dexterity"]) >= 0.05
    assert_executed_as_sent(system, out, 0)


def test_in_place_rotations_end_turned(system):
    """Turns of 0.3, 0.6 and 1.0 rad on the spot, each from where the last one ended, then back to 0."""
    for a, b in [(0.0, 0.3), (0.3, -0.3), (-0.3, 0.7), (0.7, 0.0)]:
        path = np.array([[0.6, 0.45, a], [0.6, 0.45, b]])
        out, done, joints = run_path(system, path)
        assert_ends_at(system, path, joints)
        assert_executed_as_sent(system, out, 0)


def test_straight_line_that_once_went_back_in_time(system):
    path = np.column_stack([np.linspace(0.46380, 0.37134, 8), np.linspace(0.39371, 0.40480, 8), np.zeros(8)])
    out, done, joints = run_path(system, path)
    assert_ends_at(system, path, joints)


def sentinel(client, n_traj: int) -> None:
    """A good path after a bad one: once its trajectory arrives, nothing else may have come before it."""
    out = client.outcome(client.publish_path(circle((0.6, 0.45), 0.05, 30)), timeout=30.0)
    assert out is not None and out["status"] == "ok", out
    assert trajectory_for(client, out, n_traj) is not None
    assert len(client.inbox["trajectory"].messages) == n_traj + 1    # the same topic is ordered


BAD_PATHS = [
    ("empty", lambda c: c.publish_path(np.zeros((0, 3))), "path is empty"),
    ("nan", lambda c: c.publish_path(np.array([[0.5, 0.4, 0.0], [np.nan, 0.4, 0.0]])), "non-finite"),
    ("wrong frame", lambda c: c.publish_path(circle((0.6, 0.45), 0.05, 10), frame_id="map"),
     "frame_id 'map' is not the expected 'prrr_base'"),
    ("unreachable", lambda c: c.publish_path(circle((0.05, 1.05), 0.03, 20, phi=2.0)),
     "no actuator setting found that reaches every pose"),
    ("too long", lambda c: c.publish_path(circle((0.6, 0.45), 0.05, 600)), "more than the maximum of 500"),
    ("too long a way", lambda c: c.publish_path([[0.4 + 0.4 * (i % 2), 0.45, 0.0] for i in range(400)]),
     "more than max_path_length = 100 m"),
    ("outside", lambda c: c.publish_path(np.array([[0.5, 0.4, 0.0], [2.0, 0.4, 0.0]])), "outside the workspace"),
]


@pytest.mark.parametrize("name, send, reason", BAD_PATHS, ids=[b[0] for b in BAD_PATHS])
def test_bad_path_is_refused_and_the_next_one_served(system, name, send, reason):
    assert wait_idle(system) is not None
    n_traj = len(system.inbox["trajectory"].messages)
    stamp = send(system)
    out = system.outcome(stamp, timeout=15.0)
    assert out is not None, name
    assert out["status"] == "error" and out["level"] == b"\x02" and reason in out["reason"], out
    sentinel(system, n_traj)
    assert len(system.outcomes(stamp)) == 1


def test_non_planar_pose_is_refused(system):
    from prrr_planner.nodes.conversions import poses_to_path
    msg = poses_to_path(circle((0.6, 0.45), 0.05, 10), "prrr_base")
    msg.poses[3].pose.orientation.x, msg.poses[3].pose.orientation.w = 0.0998, 0.995   # ~0.2 rad roll
    msg.header.stamp.sec = 777
    n_traj = len(system.inbox["trajectory"].messages)
    system.path_pub.publish(msg)
    out = system.outcome((777, 0), timeout=15.0)
    assert out["status"] == "error" and "pose 3 is not planar" in out["reason"], out
    sentinel(system, n_traj)


def set_params(client, node: str, **values):
    """Set parameters of ``node`` with rclpy's AsyncParameterClient; the results, one per parameter."""
    pc = AsyncParameterClient(client.node, node)
    assert pc.wait_for_services(timeout_sec=15.0), f"no parameter services of {node}"
    # Idempotent: a request lost to one-sided discovery (the server not yet seeing our reply reader) is sent again.
    for _ in range(3):
        future = pc.set_parameters([Parameter(name, value=v) for name, v in values.items()])
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        if future.done():
            return future.result().results
    raise AssertionError(f"no answer from {node} to {values}")


def test_newest_path_wins_while_the_planner_is_busy(system):
    assert wait_idle(system) is not None
    # Keep the planner busy: the unchanged fitness with no stagnation stop runs for its whole budget.
    assert all(r.successful for r in set_params(system, "prrr_planner", variant="u/s", stagnation=0,
                                                 time_budget_ms=1500.0, max_evaluations=100_000_000))
    try:
        busy = system.publish_path(circle((0.6, 0.45), 0.1, 200))
        started = system.status(system.node_status, lambda v: v["state"] == "planning", 10.0, system.mark())
        assert started is not None
        stamps = [system.publish_path(circle((0.6, 0.45), 0.04 + 0.01 * i, 40)) for i in range(5)]
        outs = [system.outcome(s, timeout=30.0) for s in [busy] + stamps]
        assert all(o is not None for o in outs)
        assert outs[0]["status"] == "ok"
        assert [o["status"] for o in outs[1:-1]] == ["superseded"] * 4, [o["status"] for o in outs]
        assert all(f"superseded by path {outs[-1]['path_seq']}" in o["reason"] for o in outs[1:-1])
        assert outs[-1]["status"] == "ok"
        for s in [busy] + stamps:
            assert len(system.outcomes(s)) == 1
    finally:
        assert all(r.successful for r in set_params(system, "prrr_planner", variant="c/m", stagnation=25,
                                                     time_budget_ms=20000.0, max_evaluations=50_000))


def rss_kib(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_a_burst_of_1000_paths_gets_1000_outcomes(running):
    client = running.client
    assert wait_idle(client) is not None
    planner = running.procs["planner"]
    before = rss_kib(planner.pid)
    mark = client.mark()
    stamps = [client.publish_path(np.array([[0.58, 0.45, 0.0], [0.58 + 0.0001 * (i % 50 + 1), 0.45, 0.0]]))
              for i in range(1000)]
    keys = {f"{s[0]}.{s[1]:09d}" for s in stamps}
    seen: dict[str, int] = {}

    def counted(arr):
        for st in arr.status:
            if st.name == client.path_status:
                key = next((kv.value for kv in st.values if kv.key == "path_stamp"), None)
                if key in keys:
                    seen[key] = seen.get(key, 0) + 1
        return len(seen) == len(keys)

    assert client.inbox["diagnostics"].wait_for(counted, 120.0, since=mark) is not None, len(seen)
    # Outcomes leave the planner in order: once a later path's outcome is in, no duplicate can follow.
    sentinel_stamp = client.publish_path(circle((0.6, 0.45), 0.05, 30))
    assert client.outcome(sentinel_stamp, timeout=30.0)["status"] == "ok"
    counts = {}
    for arr in client.inbox["diagnostics"].messages[mark:]:
        for st in arr.status:
            key = next((kv.value for kv in st.values if kv.key == "path_stamp"), None)
            if st.name == client.path_status and key in keys:
                counts[key] = counts.get(key, 0) + 1
    assert len(counts) == 1000 and set(counts.values()) == {1}
    assert planner.poll() is None and running.procs["controller"].poll() is None
    assert rss_kib(planner.pid) - before < 50_000, (before, rss_kib(planner.pid))


def test_stream_of_paths_while_the_robot_moves_is_accepted(system):
    """20 Hz of paths with the controller executing: every trajectory reported ok is accepted and executed.

    The planner confirms each take-over from the joint states before it plans the next path, so most
    paths of a 20 Hz stream are superseded; none is refused as a motion it did not send.
    """
    assert wait_idle(system) is not None
    mark = system.mark()
    rng = np.random.default_rng(7)
    stamps = []
    for _ in range(40):
        stamps.append(system.publish_path(circle((rng.uniform(0.55, 0.65), rng.uniform(0.42, 0.5)),
                                                 rng.uniform(0.03, 0.06), 30)))
        time.sleep(0.05)
    outs = [system.outcome(s, timeout=30.0) for s in stamps]
    assert all(o is not None for o in outs)
    ok = [o for o in outs if o["status"] == "ok"]
    reasons = [o["reason"] for o in outs if o["status"] == "error"]
    assert len(ok) >= 5 and not any("did not send" in r for r in reasons), reasons
    for o in ok:
        answer = system.controller_status(lambda v, k=o["trajectory_stamp"]: v.get("trajectory_stamp") == k,
                                          10.0, since=mark)
        assert answer is not None and answer.get("accepted") == "true", answer
    assert system.controller_status(lambda v: v["message"] == "trajectory done", 30.0, since=mark) is not None


def _trajectory(names, times, positions, velocities=None, stamp_ns=0, accelerations=None):
    msg = JointTrajectory(joint_names=names)
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_ns // NS, stamp_ns % NS
    for i, (t, p) in enumerate(zip(times, positions)):
        ns = int(round(t * NS))
        pt = JointTrajectoryPoint(positions=[float(v) for v in p], time_from_start=Duration(sec=ns // NS,
                                                                                           nanosec=ns % NS))
        if velocities is not None:
            pt.velocities = [float(v) for v in velocities[i]]
        if accelerations is not None:
            pt.accelerations = [float(v) for v in accelerations[i]]
        msg.points.append(pt)
    return msg


def refused(client, msg, reason: str) -> bool:
    mark = client.mark()
    client.trajectory_pub.publish(msg)
    return client.controller_status(lambda v: v["message"].startswith("trajectory refused") and reason in v["message"],
                                    10.0, since=mark) is not None


def accepted_and_done(client, msg, timeout=20.0) -> bool:
    mark = client.mark()
    client.trajectory_pub.publish(msg)
    if client.controller_status(lambda v: v.get("accepted") == "true", 10.0, since=mark) is None:
        return False
    return client.controller_status(lambda v: v["message"] == "trajectory done", timeout, since=mark) is not None


def test_malformed_trajectories_are_refused_by_the_controller(system):
    assert wait_idle(system) is not None
    here = joints_now(system)
    later = here + np.r_[0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
    # The lines Jazzy's joint_trajectory_controller logs (what it accepts, e.g. NaN positions, is in
    # test_controller_jtc.py and test_jtc.py).
    cases = [
        (_trajectory(JOINTS[:5], [0.5], [here[:5]]), "Joints on incoming trajectory don't match the controller joints"),
        (_trajectory(JOINTS[:5] + ["elbow"], [0.5], [here]), "Incoming joint elbow doesn't match"),
        (_trajectory(JOINTS, [0.5, 0.5], [here, later]), "is not strictly increasing"),
        (_trajectory(JOINTS, [0.5], [here], velocities=[np.zeros(4)]),
         "Mismatch between joint_names size (6) and velocities (4) at point #0."),
        (_trajectory(JOINTS, [0.5], [later], accelerations=[here[:4]]),
         "Mismatch between joint_names size (6) and accelerations (4) at point #0."),
        (JointTrajectory(joint_names=JOINTS), "Empty trajectory received."),
        (_trajectory(JOINTS, [0.5], [later], velocities=[np.r_[0.1, np.zeros(5)]]),
         "Velocity of last trajectory point of joint prismatic_1 is not zero"),
    ]
    for msg, reason in cases:
        assert refused(system, msg, reason), reason
    # Longer than the controller's max_waypoints (lowered live for the test): refused before any work.
    assert set_params(system, "prrr_controller", max_waypoints=3)[0].successful
    assert refused(system, _trajectory(JOINTS, [0.5, 1.0, 1.5, 2.0], [later] * 4), "more than max_waypoints = 3")
    assert set_params(system, "prrr_controller", max_waypoints=25_000)[0].successful
    # Still serving: a valid trajectory (first point 0.5 s away, joints in another order) is executed.
    assert accepted_and_done(system, _trajectory(list(reversed(JOINTS)), [0.5], [later[::-1]]))


def test_joint_states_never_stall_while_a_long_trajectory_is_validated(system):
    """A 25,000-point trajectory decoded, validated, run, then replaced by another (the first one freed)."""
    assert wait_idle(system) is not None
    here = joints_now(system)
    n = 25_000
    times = 1e-4 * np.arange(1, n + 1)
    for step in (0.01, -0.01):
        positions = here + np.outer(np.linspace(0, 1, n), np.r_[step, 0.0, 0.0, 0.0, 0.0, 0.0])
        here = positions[-1]
        n_js = len(system.inbox["joint_states"].messages)
        mark = system.mark()
        sent = time.time_ns()
        system.trajectory_pub.publish(_trajectory(JOINTS, times, positions))
        assert system.controller_status(lambda v: v.get("accepted") == "true", 60.0, since=mark) is not None
        answered = time.time_ns()
        assert system.controller_status(lambda v: v["message"] == "trajectory done", 30.0, since=mark) is not None
        # The controller's own stamps (the times its 100 Hz joint states hold at), from sending to the answer.
        stamps = np.array([stamp_ns(m) for m in system.inbox["joint_states"].messages[n_js:]])
        window = stamps[(stamps >= sent - 50_000_000) & (stamps <= answered + 200_000_000)] / 1e6
        assert len(window) > 10
        assert np.diff(window).max() < 50.0, (step, np.diff(window).max())


def test_invalid_parameter_changes_are_refused(system):
    bad = [({"variant": "x/y"}, "variant must be one of"), ({"swarm_size": 1}, ""),
           ({"time_budget_ms": -5.0}, ""), ({"frame_id": ""}, "frame_id must be a non-empty"),
           ({"map_file": "/tmp/other.npz"}, "read-only")]
    for change, reason in bad:
        (res,) = set_params(system, "prrr_planner", **change)
        assert not res.successful, change
        assert reason.lower() in res.reason.lower(), (change, res.reason)
    assert set_params(system, "prrr_planner", variant="u/m")[0].successful
    out = system.outcome(system.publish_path(circle((0.6, 0.45), 0.05, 30)), timeout=15.0)
    assert out["status"] == "ok" and out["variant"] == "u/m"
    assert set_params(system, "prrr_planner", variant="c/m")[0].successful


def test_node_status_counts_every_path_and_names_its_peers(system):
    """The planner's 1 Hz status: every received path answered once, and its own view of matched peers."""
    since = system.mark()
    stamps = [system.publish_path(circle((0.6, 0.45), 0.05, 30)), system.publish_path([[0.6, 0.45, 0.0]])]
    assert all(system.outcome(s, timeout=15.0) is not None for s in stamps)
    status = system.status(system.node_status, lambda v: v["state"] == "idle", 10.0, since)
    assert status is not None
    assert int(status["paths_received"]) == int(status["paths_answered"]) >= 2
    assert int(status["path_publishers"]) >= 1 and int(status["trajectory_subscribers"]) >= 2
    assert int(status["joint_states_publishers"]) == 1
    controller = system.controller_status(lambda v: "trajectory_publishers" in v, 10.0, since)
    assert controller is not None and int(controller["trajectory_publishers"]) >= 2


def test_statuses_name_the_instance(system):
    since = system.mark()
    assert system.status(system.node_status, lambda v: True, 5.0, since) is not None
    arr = system.inbox["diagnostics"].wait_for(
        lambda a: any(s.name == "/prrr_controller: execution" for s in a.status), 5.0, since)
    assert arr is not None and {s.hardware_id for s in arr.status} == {"prrr"}


# What a foreign node may put into a status named like the controller's answer (every key gets each).
GARBAGE = ["soon", "", "1.5", "-1.000000000", "1.0000000000", "\u0661.\u0660" + "\u0660" * 8, "1e9.000000000", "true",
           "\x00", "\u00fc" * 300]
GOOD_ANSWER = {"accepted": "true", "trajectory_stamp": "1.000000000", "takes_over_at": "2.000000000",
               "starts_in_s": "0.1000"}


def test_a_foreign_status_named_like_the_controllers_answer_never_stops_the_planner(running):
    """/diagnostics is shared by every node: garbage in any answer key is ignored with one warning."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from prrr_planner.nodes.common import EVERYTHING
    client = running.client
    pub = client.node.create_publisher(DiagnosticArray, "/diagnostics", EVERYTHING)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:   # the planner and our own reader
        time.sleep(0.05)
    time.sleep(1.0)                             # and the planner has discovered us (discovery is one-sided)

    def status(values):
        return DiagnosticStatus(name=client.controller_status_name, message="foreign",
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])

    # The reported crash first: ValueError on int('soon') ended planner_node.
    statuses = [status({**GOOD_ANSWER, "takes_over_at": "soon"})]
    statuses += [status({**GOOD_ANSWER, key: junk}) for key in GOOD_ANSWER for junk in GARBAGE]
    statuses += [status({**GOOD_ANSWER, "refused": "true", key: junk}) for key in GOOD_ANSWER for junk in GARBAGE]
    since = client.mark()
    pub.publish(DiagnosticArray(status=statuses))
    assert client.controller_status(lambda v: v["message"] == "foreign", 10.0, since) is not None   # it went out
    out, _, _ = run_path(client, circle((0.6, 0.45), 0.05, 30))
    assert out["status"] == "ok"
    client.node.destroy_publisher(pub)
    assert running.procs["planner"].poll() is None
    warnings = [line for line in running.log("planner").splitlines() if "ignoring a status named" in line]
    assert len(warnings) == 1, warnings          # rate-limited: one line for the whole burst


def test_late_subscriber_sees_the_last_result(system, domain_id):
    """transient_local: a new subscriber (another process) still gets the last actuator setting and markers."""
    code = ("import rclpy, sys, time\n"
            "from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy\n"
            "from sensor_msgs.msg import JointState\n"
            "from visualization_msgs.msg import MarkerArray\n"
            "rclpy.init(); n = rclpy.create_node('late')\n"
            "q = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, "
            "reliability=ReliabilityPolicy.RELIABLE)\n"
            "got = {}\n"
            "n.create_subscription(JointState, '/prrr_planner/redundant_actuators', lambda m: got.update(js=m), q)\n"
            "n.create_subscription(MarkerArray, '/prrr_planner/markers', lambda m: got.update(mk=m), q)\n"
            "n.create_subscription(MarkerArray, '/prrr_controller/robot_markers', lambda m: got.update(rb=m), q)\n"
            "end = time.monotonic() + 15\n"
            "while len(got) < 3 and time.monotonic() < end: rclpy.spin_once(n, timeout_sec=0.1)\n"
            "print(len(got['js'].position), {m.ns for m in got['mk'].markers}, {m.ns for m in got['rb'].markers})\n")
    out = subprocess.run([sys.executable, "-c", code], env=ros_environment(domain_id), capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("3 ") and "optimization_points" in out.stdout and "discs" in out.stdout
    assert "chains" in out.stdout and "platform" in out.stdout


def test_controller_restart_and_a_dead_controller(domain_id, tmp_path):
    """State from a controller that has gone is never used; after a restart the first path starts at its state."""
    nodes = {"planner": ("planner_node", FAST[:-4] + ["-p", "cartesian_speed_mps:=0.05"]),
             "controller": ("controller_node", [])}
    with running_nodes(nodes, domain_id=domain_id, namespace="restart", log_dir=tmp_path) as run:
        client = run.client
        mark = client.mark()
        out = client.outcome(client.publish_path(circle((0.6, 0.45), 0.1, 60)), timeout=60.0)
        assert out["status"] == "ok", out
        assert client.controller_status(lambda v: v["state"] == "executing", 10.0, since=mark) is not None
        run.procs["controller"].send_signal(signal.SIGKILL)            # mid-motion
        run.procs["controller"].wait(10)
        time.sleep(0.6)                                                # its last state is now stale
        out = client.outcome(client.publish_path(circle((0.6, 0.45), 0.05, 20)), timeout=30.0)
        assert out["status"] == "error" and "no joint states" in out["reason"], out
        with open(tmp_path / "controller2.log", "w") as log:
            mark = client.mark()
            run.procs["controller"] = start_node("controller_node", "-r", "__ns:=/restart", domain_id=domain_id,
                                                 log=log)
            assert client.wait_for_nodes(timeout=60.0, since=mark)     # statuses from after the restart
            home = joints_now(client)
            n_traj = len(client.inbox["trajectory"].messages)
            out = client.outcome(client.publish_path(circle((0.62, 0.47), 0.05, 20)), timeout=30.0)
            assert out["status"] == "ok", out
            traj = trajectory_for(client, out, n_traj)
            np.testing.assert_array_equal(traj.points[0].positions, home)   # the restarted controller's state
    assert run.codes["planner"] == 0


@pytest.mark.parametrize("controller_first", [False, True], ids=["planner", "controller-then-planner"])
def test_a_stop_while_a_path_confirms_says_one_line_and_exits_0(controller_first, domain_id, tmp_path):
    """SIGTERM between the trajectory and its confirmation: the path's fate in one line, no error, exit 0.

    rclpy shuts the context down at once, so nothing goes to /diagnostics or /rosout any more; the wait
    for joint states ends with the stop, not after the take-over and confirm_timeout_s (with the
    controller stopped first, as ``ros2 launch`` on Ctrl-C signals both, none would come).
    """
    nodes = {"planner": ("planner_node", FAST + ["-p", "takeover_lead_ms:=1000.0"]),
             "controller": ("controller_node", [])}
    with running_nodes(nodes, domain_id=domain_id, namespace="stopping", log_dir=tmp_path) as run:
        client = run.client
        n_traj = len(client.inbox["trajectory"].messages)
        seq = client.publish_path(circle((0.55, 0.45), 0.08, 60))
        assert client.inbox["trajectory"].wait_for(lambda m: True, 30.0, since=n_traj) is not None
        if controller_first:
            run.procs["controller"].send_signal(signal.SIGTERM)
            assert run.procs["controller"].wait(10) == 0
        t0 = time.monotonic()
        run.procs["planner"].send_signal(signal.SIGTERM)       # the confirmation takes the 1 s lead: in it
        assert run.procs["planner"].wait(10) == 0
        assert time.monotonic() - t0 < 1.9                     # not the 2 s the worker is given at the end
        assert client.outcome(seq, timeout=0.5) is None         # nothing went out after the stop
    log = run.log("planner")
    after = log[log.index("ready:"):].splitlines()[1:]
    fate = "its trajectory went to the controller, the joint states had not confirmed it yet"
    assert len(after) == 1 and after[0].startswith(f"[WARN] [prrr_planner]: path 1: {fate}"), log
    assert after[0].endswith("; not published: the node is shutting down"), log
    assert "error" not in log.lower() and "Traceback" not in log, log


def test_help_prints_usage_without_joining_the_graph():
    for module, words in [("planner_node", ["takeover_lead_ms", "~/path", "joint_states"]),
                          ("controller_node", ["max_waypoints", "~/joint_trajectory", "robot_markers"])]:
        proc = subprocess.run([sys.executable, "-m", f"prrr_planner.nodes.{module}", "--help"],
                              env=ros_environment(99), capture_output=True, text=True, timeout=30)
        assert proc.returncode == 0, proc.stderr
        assert all(w in proc.stdout for w in words) and "usage: ros2 run prrr_planner" in proc.stdout


def test_start_up_errors_are_one_line_and_exit_2(domain_id, tmp_path):
    bad_yaml = tmp_path / "params.yaml"
    bad_yaml.write_text("/**/prrr_planner:\n  ros__parameters: [\n")
    cases = [("planner_node", ["--params-file", str(tmp_path / "missing.yaml")], "missing.yaml: no such file"),
             ("controller_node", ["--params-file", str(bad_yaml)], "params.yaml: not valid YAML"),
             ("planner_node", ["-p", f"map_file:={ROOT / 'config' / 'maps' / 'radius_map_r1.npz'}"],
              "redundancy r = 1, the robot uses r = 3"),
             ("planner_node", ["-p", "swarm_size:=1"], "out of range"),
             ("planner_node", ["-p", "variant:=z/z"], "variant must be one of"),
             ("controller_node", ["-p", "update_rate:=0"], "out of range"),
             ("controller_node", ["-p", "hardware:=servo"], "hardware must be one of")]
    robot = tmp_path / "robot.yaml"
    robot.write_text("robot: [\n")
    cases.append(("planner_node", ["-p", f"robot_config:={robot}"], "not valid YAML"))
    for module, args, reason in cases:
        proc = subprocess.run([sys.executable, "-m", f"prrr_planner.nodes.{module}", "--ros-args", *args],
                              env=ros_environment(domain_id), capture_output=True, text=True, timeout=120)
        text = (proc.stdout + proc.stderr).strip()
        assert proc.returncode == 2 and reason in text and "Traceback" not in text, text
        assert len([line for line in text.splitlines() if "FATAL" in line or "cannot start" in line]) == 1, text


def test_debug_level_on_the_package_loggers_shows_each_path_and_trajectory(domain_id, tmp_path):
    """What log_level:=debug sets (--log-level <ns>.<node>:=debug): the package's lines, not rcl's."""
    nodes = {"planner": ("planner_node", [*FAST, "--log-level", "debugged.prrr_planner:=debug"]),
             "controller": ("controller_node", ["--log-level", "debugged.prrr_controller:=debug"])}
    with running_nodes(nodes, domain_id=domain_id, namespace="debugged", log_dir=tmp_path) as run:
        out = run.client.outcome(run.client.publish_path(circle((0.6, 0.45), 0.05, 30)), timeout=60.0)
        assert out["status"] == "ok", out
        planner, controller = run.log("planner"), run.log("controller")
    debug = [line for text in (planner, controller) for line in text.splitlines() if "DEBUG" in line]
    assert all("[debugged.prrr_planner]" in line or "[debugged.prrr_controller]" in line for line in debug), debug
    assert any("path 1: 31 poses, queued" in line and "the robot at rest" in line for line in debug), planner
    assert any("robot state, plan, motion, publish, confirmation" in line for line in debug), planner
    assert any("points decoded, reordered and validated in" in line and line.endswith("valid") for line in debug), \
        controller


def test_sigterm_stops_a_running_node_with_exit_0(domain_id, tmp_path):
    with running_nodes({"controller": ("controller_node", [])}, domain_id=domain_id, namespace="sigterm",
                       log_dir=tmp_path) as run:
        assert run.procs["controller"].poll() is None
    assert run.codes == {"controller": 0}, run.log("controller")


def test_yaw_across_pi_executed_by_the_controller(domain_id, tmp_path):
    """A robot turned by 3 rad follows a path from yaw 3.0 to -3.0: a 0.28 rad turn, ending at -3.0."""
    import yaml
    data = yaml.safe_load(ROBOT_YAML.read_text())
    data["robot"]["home_pose"] = [0.6, 0.45, 3.0]
    robot_yaml = tmp_path / "robot.yaml"
    robot_yaml.write_text(yaml.safe_dump(data))
    config = ["-p", f"robot_config:={robot_yaml}"]
    nodes = {"planner": ("planner_node", FAST + config), "controller": ("controller_node", config)}
    path = np.array([[0.6, 0.45, 3.0], [0.62, 0.45, -3.0]])
    with running_nodes(nodes, domain_id=domain_id, namespace="turned", log_dir=tmp_path) as run:
        out, done, joints = run_path(run.client, path)
        poses = [np.array(s.split(), dtype=float) for s in [done["pose"]]]
        assert_ends_at(run.client, path, joints)
        # The controller's own pose turned continuously: from 3.0 by +0.283 rad, not by -6 rad.
        assert poses[0][2] == pytest.approx(2 * np.pi - 3.0, abs=1e-6)
    assert run.codes == {"planner": 0, "controller": 0}


def test_a_path_with_the_first_few_joint_states_waits_for_enough_to_tell_rest(domain_id, tmp_path):
    """Two still joint states tell no rest: the planner waits for more, and refuses (saying so) only if none come."""
    from sensor_msgs.msg import JointState

    from prrr_planner.nodes.common import COMMANDS

    home = RobotState.at_rest(ROBOT).joints
    with running_nodes({"planner": ("planner_node", FAST)}, domain_id=domain_id, namespace="few",
                       log_dir=tmp_path) as run:
        client = run.client
        pub = client.node.create_publisher(JointState, f"{client.namespace}/joint_states", COMMANDS)
        assert client.status(client.node_status, lambda v: int(v["joint_states_publishers"]) >= 1, 20.0,
                             client.mark()) is not None

        def publish(n: int) -> None:
            for _ in range(n):
                t = time.time_ns()
                msg = JointState(name=JOINTS, position=home.tolist(), velocity=[0.0] * 6)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, NS)
                pub.publish(msg)
                time.sleep(0.01)

        path = np.array([[0.6, 0.45, 0.0], [0.62, 0.45, 0.0]])
        publish(2)                                   # and then no more: refused after waiting, with the count
        out = client.outcome(client.publish_path(path), timeout=30.0)
        assert out is not None and out["status"] == "error", out
        assert re.search(r"not enough joint states yet .*; 2 over 1\d ms", out["reason"]), out
        time.sleep(0.6)                              # older than max_state_age_s: forgotten
        before = len(client.inbox["trajectory_raw"].messages)
        publish(2)                                   # the stream goes on while the path waits
        stamp = client.publish_path(path)
        publish(30)
        out = client.outcome(stamp, timeout=30.0)
        assert out is not None and "not enough joint states" not in out.get("reason", ""), out
        assert len(client.inbox["trajectory_raw"].messages) > before     # planned and sent
