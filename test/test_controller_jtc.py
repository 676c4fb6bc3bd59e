"""controller_node as a process over DDS, driven by a test publisher: JTC's contract per hardware model.

The node's joint_states are replayed against the core's JTC and hardware models at the node's own cycle
times (the joint_states stamps), so "executed as JTC" is checked number for number, not by eye.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy (rclpy) is not installed")

from conftest import ROBOT_YAML  # noqa: E402
from independent import independent_fk  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from prrr_planner.core.execution.hardware import ControlLoop, Hardware, HardwareConfig  # noqa: E402
from prrr_planner.core.execution.jtc import JointTrajectory, JointTrajectoryController, JtcParams  # noqa: E402
from prrr_planner.core.execution.spline import TrajectoryPoint  # noqa: E402
from prrr_planner.core.execution.state import RobotState  # noqa: E402
from prrr_planner.core.kinematics.robot import Robot  # noqa: E402
from prrr_planner.nodes import protocol  # noqa: E402
from prrr_planner.nodes.cdr import encode_joint_trajectory  # noqa: E402
from prrr_planner.nodes.client import running_nodes  # noqa: E402

ROBOT = Robot.from_yaml(ROBOT_YAML)
JOINTS = ROBOT.config.joint_names
HOME = RobotState.at_rest(ROBOT)
S = 1_000_000_000
MODES = {"ideal": (["-p", "hardware:=ideal"], HardwareConfig("ideal")),
         "lag": (["-p", "hardware:=lag", "-p", "hardware_time_constant_ms:=10.0"], HardwareConfig("lag", 0.01)),
         "mock": (["-p", "hardware:=mock"], HardwareConfig("mock")),
         "position_only": (["-p", "state_interfaces:=[position]"], HardwareConfig(state_interfaces=("position",)))}
RAMP = np.r_[0.02, -0.01, 0.01, 0.02, -0.02, 0.01]      # a small joint move from home, m and rad


@pytest.fixture(scope="module", params=list(MODES))
def mode(request, domain_id, tmp_path_factory):
    args, config = MODES[request.param]
    with running_nodes({"controller": ("controller_node", args)}, domain_id=domain_id,
                       log_dir=tmp_path_factory.mktemp(f"logs_{request.param}"), namespace=request.param) as run:
        yield request.param, config, run
    assert run.codes == {"controller": 0}, run.log("controller")


def ramp_bytes(duration=0.4, offset=RAMP, stamp=(0, 0), end_velocity=None, names=JOINTS) -> bytes:
    """Positions only (JTC: linear segments): home at 50 ms, home + ``offset`` at ``duration`` + 50 ms."""
    pos = np.vstack([HOME.joints, HOME.joints + offset])[:, :len(names)]
    vel = None if end_velocity is None else np.vstack([np.zeros(len(names)), end_velocity])
    return encode_joint_trajectory(names, [0.05, 0.05 + duration], pos, vel, "prrr_base", stamp)


def ramp_message(duration=0.4, offset=RAMP, start=None) -> JointTrajectory:
    first = HOME.joints if start is None else start
    return JointTrajectory(JOINTS, 0, (TrajectoryPoint(50_000_000, first),
                                       TrajectoryPoint(int((0.05 + duration) * S), HOME.joints + offset)))


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * S + msg.header.stamp.nanosec


def states_since(client, index: int) -> list:
    with client.inbox["joint_states"].event:
        return list(client.inbox["joint_states"].messages[index:])


def answer(client, since: int, timeout: float = 10.0) -> dict:
    found = client.controller_status(lambda v: protocol.ACCEPTED in v or protocol.REFUSED in v, timeout, since)
    assert found is not None, "the controller did not answer"
    return found


def replay(config: HardwareConfig, states, takeovers: dict[int, JointTrajectory]):
    """The core models cycled at the stamps of ``states`` (the first is the activation), messages at their take-over."""
    stamps = [stamp_ns(m) for m in states]
    jtc = JointTrajectoryController(JtcParams(joints=JOINTS, state_interfaces=config.state_interfaces))
    hw = Hardware(config, JOINTS, np.array(states[0].position), stamps[0])
    loop = ControlLoop(jtc, hw, stamps[0])
    readings = [loop.hardware.last_reading]
    for t in stamps[1:]:
        msgs = [(t, takeovers[t])] if t in takeovers else []
        readings.append(loop.cycle(t, msgs).reading)
    return readings


def wait_states(client, since: int, until_ns: int, timeout: float = 10.0):
    msg = client.inbox["joint_states"].wait_for(lambda m: stamp_ns(m) >= until_ns, timeout, since)
    assert msg is not None, "joint_states stopped"
    return states_since(client, since)


def execute(client, data: bytes, wait_s: float):
    """Publish a trajectory, wait for it to be taken over and ``wait_s`` more; (answer, joint states from before)."""
    since_js = max(len(client.inbox["joint_states"].messages) - 1, 0)
    mark = client.mark()
    client.trajectory_pub.publish(data)
    got = answer(client, mark)
    assert got.get(protocol.ACCEPTED) == protocol.TRUE, got
    start = protocol.parse_stamp_key(got[protocol.TAKES_OVER_AT])
    return got, start, wait_states(client, since_js, start + int(wait_s * S))


def test_a_valid_trajectory_is_executed_as_jtc_over_the_hardware(mode):
    name, config, run = mode
    client = run.client
    _, start, states = execute(client, ramp_bytes(), 0.7)
    stamps = [stamp_ns(m) for m in states]
    assert start in stamps, "the take-over is one of the controller's cycles"
    states = states[stamps.index(start) - 1:]
    stamps = [stamp_ns(m) for m in states]
    readings = replay(config, states, {start: ramp_message()})
    got_pos = np.array([m.position for m in states])
    np.testing.assert_allclose(got_pos, [r.positions for r in readings], rtol=0, atol=1e-12)
    vel = np.array([m.velocity for m in states])
    if config.has_velocity:
        np.testing.assert_allclose(vel, [r.velocities for r in readings], rtol=0, atol=1e-9)
        if name == "mock":
            assert np.all(vel == 0.0)
        else:
            assert np.abs(vel).max() > 0.5 * np.abs(RAMP / 0.4).max()
    else:
        assert np.all(np.isnan(vel))                 # joint_state_broadcaster without a velocity interface
    assert all(len(m.effort) == 6 and np.all(np.isnan(m.effort)) for m in states)
    end = HOME.joints + RAMP
    np.testing.assert_allclose(got_pos[-1], end, rtol=0, atol=1e-12 if name != "lag" else 1e-6)
    mid = int(np.searchsorted(stamps, start + int(0.25 * S)))
    ideal = HOME.joints + RAMP * (stamps[mid] - start - 0.05 * S) / (0.4 * S)
    trail = (ideal - got_pos[mid]) / (RAMP / 0.4)      # how far behind the ramp, s
    if name == "lag":                                 # τ less the half period of the zero-order hold
        assert np.all((trail > 0.002) & (trail < 0.012)), trail
    else:
        assert np.all(np.abs(trail) < 0.012), trail   # the cycle's jitter only
    assert client.controller_status(lambda v: v["message"] == "trajectory done", 5.0, 0) is not None
    pose = client.inbox["pose"].wait_for(lambda m: stamp_ns(m) >= stamps[-1], 5.0)
    q = pose.pose.orientation
    got = np.array([pose.pose.position.x, pose.pose.position.y, 2 * np.arctan2(q.z, q.w)])
    want = independent_fk(ROBOT.config, got_pos[-1:], HOME.pose)[0]
    np.testing.assert_allclose(got, want, atol=1e-7)
    home_back(client)


def home_back(client) -> None:
    """Back to home (a trajectory from wherever the robot is)."""
    data = encode_joint_trajectory(JOINTS, [0.3], HOME.joints[None], None, "prrr_base")
    mark = client.mark()
    client.trajectory_pub.publish(data)
    assert client.controller_status(lambda v: v["message"] == "trajectory done", 5.0, mark) is not None
    time.sleep(0.6)                   # a lagging servo settles on home exactly (e^-60 is below one ulp)
    np.testing.assert_allclose(client.inbox["joint_states"].messages[-1].position, HOME.joints, rtol=0, atol=1e-15)


@pytest.mark.parametrize("case", ["nonzero end velocity", "wrong joint count"])
def test_an_invalid_trajectory_is_refused_with_jtcs_line_and_nothing_moves(mode, case):
    _, _, run = mode
    client = run.client
    if case == "nonzero end velocity":
        data = ramp_bytes(end_velocity=np.r_[0.1, 0, 0, 0, 0, 0])
        line = "Velocity of last trajectory point of joint prismatic_1 is not zero: 0.100000000000000"
    else:
        data = ramp_bytes(names=JOINTS[:5])
        line = "Joints on incoming trajectory don't match the controller joints."
    before = len(client.inbox["joint_states"].messages)
    mark = client.mark()
    client.trajectory_pub.publish(data)
    got = answer(client, mark)
    assert got.get(protocol.REFUSED) == protocol.TRUE and got["message"] == f"trajectory refused: {line}", got
    states = wait_states(client, before, stamp_ns(client.inbox["joint_states"].messages[-1]) + S // 2)
    np.testing.assert_allclose([m.position for m in states], np.tile(states[0].position, (len(states), 1)), rtol=0,
                               atol=1e-15)       # a lagging servo still settles below 1e-15 on home
    assert "[ERROR] [" in run.log("controller") and line in run.log("controller")


def test_a_replacement_mid_motion_takes_over_at_receipt(mode):
    name, config, run = mode
    client = run.client
    since_js = max(len(client.inbox["joint_states"].messages) - 1, 0)
    mark = client.mark()
    client.trajectory_pub.publish(ramp_bytes(duration=1.0))
    first = answer(client, mark)
    time.sleep(0.3)
    mark = client.mark()
    back = RAMP * -0.5
    client.trajectory_pub.publish(ramp_bytes(duration=0.3, offset=back))
    second = answer(client, mark)
    assert second.get(protocol.ACCEPTED) == protocol.TRUE, second
    t1, t2 = (protocol.parse_stamp_key(a[protocol.TAKES_OVER_AT]) for a in (first, second))
    # Jazzy: at the first update after receipt, not at a stamp (stamp 0 here).
    assert 0.0 <= float(second[protocol.STARTS_IN]) <= 0.02, second     # within about one period
    states = wait_states(client, since_js, t2 + int(0.6 * S))
    stamps = [stamp_ns(m) for m in states]
    states = states[stamps.index(t1) - 1:]
    readings = replay(config, states, {t1: ramp_message(duration=1.0), t2: ramp_message(duration=0.3, offset=back)})
    np.testing.assert_allclose([m.position for m in states], [r.positions for r in readings], rtol=0, atol=1e-12)
    np.testing.assert_allclose(states[-1].position, HOME.joints + back, atol=1e-12 if name != "lag" else 1e-6)
    home_back(client)


def test_a_burst_of_garbage_is_refused_and_it_keeps_serving(mode):
    _, _, run = mode
    client = run.client
    rng = np.random.default_rng(7)
    mark = client.mark()
    good = ramp_bytes()
    for i in range(30):
        junk = rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8).tobytes()
        client.trajectory_pub.publish(b"\x00\x01\x00\x00" + junk if i % 2 else good[: int(rng.integers(1, len(good)))])
    refusals = []

    def count(v):
        if v.get(protocol.REFUSED) == protocol.TRUE:
            refusals.append(v["message"])
        return len(refusals) == 30

    assert client.controller_status(count, 10.0, mark) is not None, refusals
    assert sum("garbled" in r for r in refusals) >= 25, refusals
    got, start, states = execute(client, ramp_bytes(), 0.6)
    np.testing.assert_allclose(states[-1].position, HOME.joints + RAMP, atol=1e-6)
    home_back(client)


def test_clock_offset_shifts_the_stamps_and_a_delay_holds_the_receipt(domain_id, tmp_path):
    args = ["-p", "clock_offset_ms:=5000.0", "-p", "receipt_delay_ms:=200.0", "-p", "max_waypoints:=5",
            "-p", "position_noise:=1e-4", "-p", "noise_seed:=3"]
    with running_nodes({"controller": ("controller_node", args)}, domain_id=domain_id, log_dir=tmp_path,
                       namespace="offset") as run:
        client = run.client
        # Noise on the reading only: joint_states scatter around home, the platform (true positions) stays.
        at_rest = wait_states(client, 0, stamp_ns(client.inbox["joint_states"].messages[0]) + S // 2)
        scatter = np.array([m.position for m in at_rest]) - HOME.joints
        assert 0.5e-4 < scatter.std() < 2e-4 and np.abs(scatter.mean(axis=0)).max() < 1e-4
        pose = client.inbox["pose"].messages[-1].pose.position
        assert (pose.x, pose.y) == tuple(HOME.pose[:2])
        msg = client.inbox["joint_states"].wait_for(lambda m: True, 5.0, len(client.inbox["joint_states"].messages))
        ahead = (stamp_ns(msg) - client.node.get_clock().now().nanoseconds) / S
        assert 4.7 < ahead < 5.1, ahead               # less the delivery of that message to this client
        mark = client.mark()
        sent = client.node.get_clock().now().nanoseconds + 5 * S
        client.trajectory_pub.publish(ramp_bytes())
        got = answer(client, mark)
        late = (protocol.parse_stamp_key(got[protocol.TAKES_OVER_AT]) - sent) / S
        assert 0.2 <= late < 0.3, late
        mark = client.mark()
        pos = np.tile(HOME.joints, (6, 1))
        client.trajectory_pub.publish(encode_joint_trajectory(JOINTS, np.arange(1, 7) * 0.1, pos, None, "f"))
        got = answer(client, mark)
        assert got["message"] == "trajectory refused: trajectory has 6 points, more than max_waypoints = 5", got
        # At runtime: the test knob changes, JTC's and the hardware's parameters are read-only.
        results = set_params(client, "/offset/prrr_controller", clock_offset_ms=-3000.0)
        assert results[0].successful, results
        since = len(client.inbox["joint_states"].messages)
        time.sleep(0.2)
        msg = client.inbox["joint_states"].wait_for(lambda m: True, 5.0, since + 5)
        ahead = (stamp_ns(msg) - client.node.get_clock().now().nanoseconds) / S
        assert -3.3 < ahead < -2.9, ahead             # less the delivery of that message to this client
        for name, value in (("hardware", "lag"), ("update_rate", 50), ("constraints.goal_time", 1.0)):
            result = set_params(client, "/offset/prrr_controller", **{name: value})[0]
            assert not result.successful and "read-only" in result.reason, (name, result)
    assert run.codes == {"controller": 0}, run.log("controller")


def set_params(client, node: str, **values):
    """Set parameters of ``node`` with rclpy's AsyncParameterClient; the results, one per parameter."""
    pc = AsyncParameterClient(client.node, node)
    assert pc.wait_for_services(timeout_sec=15.0), f"no parameter services of {node}"
    future = pc.set_parameters([Parameter(name, value=v) for name, v in values.items()])
    deadline = time.monotonic() + 10.0
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert future.done(), f"no answer from {node} to {values}"
    return future.result().results
