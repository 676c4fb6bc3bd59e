"""CDR message edges (prrr_planner.nodes.cdr): content round trips against rclpy's own serialization.

Compared are contents, never bytes: serialize_message buffers carry uninitialised padding and spare bytes.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy.serialization", reason="ROS 2 Jazzy (rclpy) is not installed")

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from prrr_planner.core.execution.tracker import JointReading  # noqa: E402
from prrr_planner.nodes import cdr  # noqa: E402
from prrr_planner.nodes.cdr import joint_state as cdr_joint_state  # noqa: E402
from prrr_planner.nodes.cdr import path as cdr_path  # noqa: E402
from prrr_planner.nodes.cdr import trajectory as cdr_trajectory  # noqa: E402
from prrr_planner.nodes.conversions import (  # noqa: E402
    MessageError,
    duration,
    path_arrays,
    path_to_poses,
    poses_from_path_arrays,
    poses_to_path,
    yaw_from_quaternion,
)
from prrr_planner.nodes.joint_state_inbox import JointStateInbox  # noqa: E402
from prrr_planner.nodes.on_demand import pose_stamped_xy_yaw  # noqa: E402
from prrr_planner.nodes.trajectory_messages import (  # noqa: E402
    joint_trajectory_arrays,
    trajectory_arrays,
    trajectory_msg,
)
from prrr_planner.tools.paths import circle  # noqa: E402

NAMES = ("prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3")
LO, HI = np.r_[-0.5, -0.2, -0.2, [-7.0] * 3], np.r_[0.5, 0.8, 0.8, [7.0] * 3]
# The fixture `fallbacks` is cleared by each example itself, so sharing it across examples is safe.
FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# Frame strings as ROS carries them: any UTF-8 text without NUL (ROS strings are C strings).
frames = st.one_of(st.just(""), st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=9),
                   st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=6))
stamps = st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 999_999_999))


def _values(rng: np.random.Generator, n: int, width: int, nonfinite: float) -> np.ndarray:
    """Random doubles (n, width) of all magnitudes, a share ``nonfinite`` of them NaN, inf or -inf."""
    v = rng.normal(size=(n, width)) * 10.0 ** rng.integers(-300, 300, size=(n, width))
    mask = rng.random((n, width)) < nonfinite
    v[mask] = rng.choice([math.nan, math.inf, -math.inf], size=int(mask.sum()))
    return v


def _path_msg(stamp, frame_id, pose_frames, values) -> Path:
    msg = Path()
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.header.frame_id = frame_id
    for f, (x, y, z, qx, qy, qz, qw) in zip(pose_frames, values.tolist()):
        ps = PoseStamped()
        ps.header.frame_id = f
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = x, y, z
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        msg.poses.append(ps)
    return msg


def _same_path(a, b) -> None:
    assert a.stamp == b.stamp and a.frame_id == b.frame_id and a.pose_frame_ids == b.pose_frame_ids
    assert a.values.shape == b.values.shape == (len(a.pose_frame_ids), 7)
    # bitwise, NaN payloads included
    assert np.array_equal(a.values.view(np.uint64), b.values.view(np.uint64))


@pytest.fixture
def fallbacks(monkeypatch):
    """Count the decoders' falls back to rclpy."""
    calls = []
    for module, name in ((cdr_path, "_rclpy_path"), (cdr_trajectory, "_rclpy_trajectory")):
        real = getattr(module, name)
        monkeypatch.setattr(module, name, lambda data, real=real, name=name: calls.append(name) or real(data))
    return calls


# -- nav_msgs/Path ----------------------------------------------------------------------------------
@FUZZ
@given(n=st.integers(0, 300), seed=st.integers(0, 2 ** 32 - 1), stamp=stamps, frame=frames, pose_frame=frames,
       first=st.one_of(st.none(), frames), nonfinite=st.sampled_from([0.0, 0.05, 1.0]))
def test_path_decodes_as_rclpy_does(fallbacks, n, seed, stamp, frame, pose_frame, first, nonfinite):
    """Same-length pose frames (pose 0 may differ: it has an alignment of its own) take the numpy path."""
    fallbacks.clear()
    rng = np.random.default_rng(seed)
    pose_frames = [pose_frame] * n
    if n and first is not None:
        pose_frames[0] = first
    msg = _path_msg(stamp, frame, pose_frames, _values(rng, n, 7, nonfinite))
    _same_path(cdr.decode_path(serialize_message(msg)), path_arrays(msg))
    assert fallbacks == []


@FUZZ
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(3, 200), frame=frames,
       extra=st.lists(frames, min_size=1, max_size=4))
def test_path_with_pose_frames_of_different_lengths_falls_back_to_rclpy(fallbacks, seed, n, frame, extra):
    fallbacks.clear()
    rng = np.random.default_rng(seed)
    choices = [frame, *extra]
    pose_frames = [choices[i] for i in rng.integers(0, len(choices), n)]
    pose_frames[1], pose_frames[2] = "a", "bc"                  # at least two lengths after pose 0
    msg = _path_msg((1, 2), frame, pose_frames, _values(rng, n, 7, 0.05))
    _same_path(cdr.decode_path(serialize_message(msg)), path_arrays(msg))
    assert fallbacks == ["_rclpy_path"]


@FUZZ
@given(n=st.integers(0, 300), seed=st.integers(0, 2 ** 32 - 1), stamp=stamps, frame=frames,
       width=st.sampled_from([3, 7]))
def test_encode_path_round_trips_through_rclpy(n, seed, stamp, frame, width):
    rng = np.random.default_rng(seed)
    values = _values(rng, n, width, 0.05)
    data = cdr.encode_path(values, frame, stamp)
    back = path_arrays(deserialize_message(data, Path))
    assert back.stamp == stamp and back.frame_id == frame and back.pose_frame_ids == (frame,) * n
    if width == 7:
        assert np.array_equal(back.values, values, equal_nan=True)
    else:
        half, z = 0.5 * values[:, 2], np.zeros(n)
        with np.errstate(invalid="ignore"):
            expected = np.column_stack([values[:, :2], z, z, z, np.sin(half), np.cos(half)])
        assert np.array_equal(back.values, expected, equal_nan=True)
        finite = np.isfinite(values[:, 2])
        assert np.array_equal(back.values[finite], path_arrays(poses_to_path(values[finite], frame)).values,
                              equal_nan=True)
    _same_path(cdr.decode_path(data), back)


def test_path_poses_match_the_message_path():
    poses = circle((0.6, 0.45), 0.1, 220, phi=0.2)
    msg = poses_to_path(poses, "prrr_base")
    data = serialize_message(msg)
    got = poses_from_path_arrays(cdr.decode_path(data), "prrr_base")
    np.testing.assert_array_equal(got, path_to_poses(deserialize_message(data, Path), "prrr_base"))
    np.testing.assert_allclose(got, poses, atol=1e-12)
    with pytest.raises(MessageError, match="frame_id 'prrr_base' is not the expected 'map'"):
        poses_from_path_arrays(cdr.decode_path(data), "map")


class _StructWriter:
    """Reference CDR writer with plain struct packing and either byte order (``e``: '<' or '>')."""

    def __init__(self, e: str):
        self.e = e
        self.out = bytearray(b"\x00\x00\x00\x00" if e == ">" else b"\x00\x01\x00\x00")

    def put(self, fmt, *v, align):
        self.out.extend(bytes(-(len(self.out) - 4) % align))
        self.out.extend(struct.pack(self.e + fmt, *v))

    def string(self, s):
        b = s.encode() + b"\0"
        self.put("I", len(b), align=4)
        self.out.extend(b)


def _struct_path(e: str, stamp, frame_id: str, pose_frames, values) -> bytes:
    """Reference CDR writer of a Path with plain struct packing and either byte order (for big-endian)."""
    w = _StructWriter(e)
    put, string, out = w.put, w.string, w.out
    put("iI", *stamp, align=4)
    string(frame_id)
    put("I", len(values), align=4)
    for f, v in zip(pose_frames, values):
        put("iI", 0, 0, align=4)
        string(f)
        put("7d", *v, align=8)
    return bytes(out)


@pytest.mark.parametrize("e", ["<", ">"])
@pytest.mark.parametrize("pose_frames", [["base"] * 5, ["", "odd", "odd", "odd", "odd"], ["a", "bb", "a", "", "c"]])
def test_path_in_either_byte_order(e, pose_frames):
    values = _values(np.random.default_rng(4), 5, 7, 0.1)
    data = _struct_path(e, (3, 4), "prrr", pose_frames, values)
    ref = path_arrays(deserialize_message(data, Path))          # rclpy reads the byte order from the header
    assert ref.pose_frame_ids == tuple(pose_frames) and np.array_equal(ref.values, values, equal_nan=True)
    _same_path(cdr.decode_path(data), ref)


@pytest.mark.parametrize("pose_frames", [None, ["a", "bb", "", "ccc", "a", "dd", "e"]])
def test_truncated_path_bytes_are_refused(pose_frames):
    data = cdr.encode_path(circle((0.6, 0.45), 0.1, 6), "prrr_base", (1, 2))
    if pose_frames is not None:                                   # the rclpy fallback's layout
        data = _struct_path("<", (1, 2), "prrr_base", pose_frames, _values(np.random.default_rng(1), 7, 7, 0.0))
    assert len(cdr.decode_path(data).pose_frame_ids) == 7
    for cut in range(len(data)):
        with pytest.raises(MessageError, match="garbled nav_msgs/Path"):
            cdr.decode_path(data[:cut])


@pytest.mark.parametrize("offset, value, reason", [
    (12, 0xFFFFFFF0, "truncated"),                     # header frame_id length
    (28, 0xFFFFFFFF, "poses cannot fit"),              # pose count
    (40, 0x7FFFFFFF, "truncated"),                     # pose 0 frame_id length
])
def test_garbled_path_lengths_are_refused(offset, value, reason):
    data = bytearray(cdr.encode_path(circle((0.6, 0.45), 0.1, 6), "prrr_base"))   # frame 'prrr_base\0': 10 bytes
    assert struct.unpack_from("<I", data, 12)[0] == 10 and struct.unpack_from("<I", data, 28)[0] == 7
    struct.pack_into("<I", data, offset, value)
    with pytest.raises(MessageError, match=reason):
        cdr.decode_path(bytes(data))


def test_garbled_path_bytes_are_refused():
    data = cdr.encode_path(circle((0.6, 0.45), 0.1, 6), "prrr_base")
    with pytest.raises(MessageError, match="encapsulation 0203 is not plain CDR"):
        cdr.decode_path(b"\x02\x03" + data[2:])
    with pytest.raises(MessageError, match="shorter than the CDR header"):
        cdr.decode_path(b"\x00\x01")
    bad = bytearray(data)
    bad[4 + 12 + 9] = ord("x")                                     # the header frame_id's NUL
    with pytest.raises(MessageError, match="not NUL-terminated"):
        cdr.decode_path(bytes(bad))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.sampled_from([b"\x00\x01\x00\x00", b"\x00\x00\x00\x00"]))
def test_random_bytes_never_crash_the_path_decoder(body, header):
    try:
        pa = cdr.decode_path(header + body)
    except MessageError:
        return
    assert pa.values.shape == (len(pa.pose_frame_ids), 7)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_flipped_bytes_never_crash_the_path_decoder(seed):
    rng = np.random.default_rng(seed)
    data = bytearray(serialize_message(_path_msg((1, 2), "base", ["p", "pp", "p"] * 3, _values(rng, 9, 7, 0.0))))
    for i in rng.integers(4, len(data), rng.integers(1, 6)):
        data[i] = int(rng.integers(0, 256))
    try:
        cdr.decode_path(bytes(data))
    except MessageError:
        pass


# -- trajectory_msgs/JointTrajectory ------------------------------------------------------------------
def _same_trajectory(a, b) -> None:
    assert a.stamp == b.stamp and a.frame_id == b.frame_id and a.joint_names == b.joint_names
    assert np.array_equal(a.counts, b.counts)
    for x, y in ((a.times, b.times), (a.positions, b.positions), (a.velocities, b.velocities)):
        assert x.shape == y.shape and np.array_equal(x.view(np.uint64), y.view(np.uint64))


def _same_outcome(run_a, run_b) -> None:
    """Both return the same TrajectoryCommand, or both raise MessageError with the same reason."""
    try:
        a = run_a()
    except MessageError as exc:
        with pytest.raises(MessageError) as info:
            run_b()
        assert str(info.value) == str(exc)
        return
    b = run_b()
    assert a.stamp_s == b.stamp_s and a.stamp == b.stamp and a.frame_id == b.frame_id
    for x, y in ((a.times, b.times), (a.positions, b.positions), (a.velocities, b.velocities)):
        assert np.array_equal(x, y, equal_nan=True)


@FUZZ
@given(t=st.integers(0, 300), seed=st.integers(0, 2 ** 32 - 1), stamp=stamps, frame=frames,
       with_velocities=st.booleans(), nonfinite=st.sampled_from([0.0, 0.02]))
def test_encode_joint_trajectory_round_trips_through_rclpy(fallbacks, t, seed, stamp, frame, with_velocities,
                                                          nonfinite):
    fallbacks.clear()
    rng = np.random.default_rng(seed)
    names = [NAMES[i] for i in rng.permutation(6)]
    times = np.sort(rng.uniform(0, 40, t))
    times[: t // 3] = np.nextafter(np.floor(times[: t // 3]) + 1.0, 0.0)   # a hair below whole seconds
    pos, vel = _values(rng, t, 6, nonfinite), _values(rng, t, 6, nonfinite)
    data = cdr.encode_joint_trajectory(names, times, pos, vel if with_velocities else None, frame, stamp)
    msg = deserialize_message(data, JointTrajectory)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == stamp and msg.header.frame_id == frame
    assert msg.joint_names == names and len(msg.points) == t
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points] == [
        (duration(x).sec, duration(x).nanosec) for x in times]
    ref = joint_trajectory_arrays(msg)
    assert np.array_equal(ref.positions, pos.reshape(-1), equal_nan=True)
    assert np.array_equal(ref.velocities, vel.reshape(-1) if with_velocities else np.empty(0), equal_nan=True)
    assert all(len(p.accelerations) == 0 and len(p.effort) == 0 for p in msg.points)
    _same_trajectory(cdr.decode_trajectory_arrays(data), ref)
    assert fallbacks == []
    # and what rclpy builds and serializes, the numpy decoder reads the same
    built = trajectory_msg(names, times, pos, vel, frame, stamp)
    _same_trajectory(cdr.decode_trajectory_arrays(serialize_message(built)), joint_trajectory_arrays(built))


_sizes = st.sampled_from([0, 1, 5, 6, 7])


@FUZZ
@given(seed=st.integers(0, 2 ** 32 - 1), t=st.integers(0, 40), regular=st.booleans(),
       sizes=st.tuples(st.sampled_from([5, 6, 6, 6]), _sizes, _sizes, _sizes),
       order=st.permutations(range(6)), names_ok=st.booleans(), kind=st.sampled_from(["ok", "nonfinite", "times",
                                                                                      "limits"]))
def test_decode_joint_trajectory_has_exactly_the_checks_of_trajectory_arrays(fallbacks, seed, t, regular, sizes,
                                                                            order, names_ok, kind):
    """Same result or the same reason as deserialize + trajectory_arrays, on valid and invalid trajectories."""
    fallbacks.clear()
    rng = np.random.default_rng(seed)
    msg = JointTrajectory(joint_names=[NAMES[i] for i in order] if names_ok else list(NAMES[:5]) + ["x"])
    msg.header.frame_id, msg.header.stamp = "prrr_base", Time(sec=int(rng.integers(0, 2 ** 31)), nanosec=5)
    times = np.cumsum(rng.uniform(0.01, 1.0, t))
    if kind == "times" and t > 1:
        times[rng.integers(1, t)] = times[0]
    for i in range(t):
        n = sizes if regular else (sizes[0] if rng.random() < 0.9 else 6, *rng.choice([0, 6, 6, 3], 3))
        pt = JointTrajectoryPoint(time_from_start=duration(times[i]))
        pt.positions, pt.velocities, pt.accelerations, pt.effort = (rng.uniform(-0.15, 0.45, m).tolist() for m in n)
        msg.points.append(pt)
    if kind == "nonfinite" and t:
        msg.points[int(rng.integers(0, t))].positions[0] = math.nan
    if kind == "limits" and t:
        msg.points[int(rng.integers(0, t))].positions[-1] = 9.0
    data = serialize_message(msg)
    max_points = int(rng.integers(1, 50))
    _same_outcome(lambda: trajectory_arrays(deserialize_message(data, JointTrajectory), NAMES, LO, HI, max_points),
                  lambda: cdr.decode_joint_trajectory(data, NAMES, LO, HI, max_points))
    counts = {(len(p.positions), len(p.velocities), len(p.accelerations), len(p.effort)) for p in msg.points}
    if len(counts) <= 1 or not names_ok or t > max_points:
        assert fallbacks == []        # one layout (or refused by the names and size alone): numpy only
    else:
        assert fallbacks == ["_rclpy_trajectory"]


def test_decode_joint_trajectory_reorders_and_keeps_the_stamp():
    times = np.array([0.5, 2.9999999999999996, 3.25])
    pos = np.arange(18, dtype=float).reshape(3, 6) / 100
    data = cdr.encode_joint_trajectory(NAMES[::-1], times, pos, -pos, "prrr_base", Time(sec=100, nanosec=5))
    cmd = cdr.decode_joint_trajectory(data, NAMES, LO, HI, 10)
    assert cmd.stamp_s == 100 + 5e-9 and cmd.stamp == (100, 5) and cmd.frame_id == "prrr_base"
    assert cdr.header_stamp(data) == (100, 5) and cdr.header_stamp(data[:11]) is None
    np.testing.assert_array_equal(cmd.times, [0.5, 3.0, 3.25])
    np.testing.assert_array_equal(cmd.positions, pos[:, ::-1])
    np.testing.assert_array_equal(cmd.velocities, -pos[:, ::-1])
    no_vel = cdr.decode_joint_trajectory(cdr.encode_joint_trajectory(NAMES, times, pos, None, "f"), NAMES, LO, HI)
    assert no_vel.stamp_s == 0.0 and np.isnan(no_vel.velocities).all()


def test_too_many_points_are_refused_before_the_points_are_decoded(monkeypatch):
    data = cdr.encode_joint_trajectory(NAMES, [0.1, 0.2, 0.3, 0.4], np.zeros((4, 6)), np.zeros((4, 6)), "f")
    assert len(cdr.decode_joint_trajectory(data, NAMES, LO, HI, 4).times) == 4
    monkeypatch.setattr(cdr_trajectory, "_trajectory_points", lambda *a: pytest.fail("points decoded"))
    with pytest.raises(MessageError, match="trajectory has 4 points, more than max_waypoints = 3"):
        cdr.decode_joint_trajectory(data, NAMES, LO, HI, 3)


@pytest.mark.parametrize("regular", [True, False])
def test_truncated_trajectory_bytes_are_refused(regular):
    """Also where rclpy is lax (it returns some truncated trajectories with their tail zero-filled)."""
    msg = trajectory_msg(NAMES, [0.1, 0.2, 0.3], np.zeros((3, 6)), np.zeros((3, 6)), "f")
    if not regular:
        msg.points[1].accelerations = [0.0] * 6
    data = serialize_message(msg)
    data = data[:cdr_trajectory._trajectory_extent(memoryview(data)[4:], "<", "") + 4]   # rclpy adds spare bytes
    cdr.decode_joint_trajectory(data, NAMES, LO, HI)
    for cut in range(len(data)):
        with pytest.raises(MessageError, match="garbled trajectory_msgs/JointTrajectory"):
            cdr.decode_joint_trajectory(data[:cut], NAMES, LO, HI)
        with pytest.raises(MessageError, match="garbled trajectory_msgs/JointTrajectory"):
            cdr.decode_trajectory_arrays(data[:cut])


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_flipped_bytes_never_crash_the_trajectory_decoder(seed):
    rng = np.random.default_rng(seed)
    msg = trajectory_msg(NAMES, [0.1, 0.2, 0.3], rng.uniform(-0.1, 0.1, (3, 6)), np.zeros((3, 6)), "f")
    msg.points[1].accelerations = [0.0] * 6            # an irregular layout: some garbles reach the fallback
    data = bytearray(serialize_message(msg))
    for i in rng.integers(4, len(data), rng.integers(1, 6)):
        data[i] = int(rng.integers(0, 256))
    for run in (lambda: cdr.decode_trajectory_arrays(bytes(data)),
                lambda: cdr.decode_joint_trajectory(bytes(data), NAMES, LO, HI, 100)):
        try:
            run()
        except MessageError:
            pass


def test_encode_joint_trajectory_refuses_wrong_shapes():
    with pytest.raises(ValueError, match=r"positions must have shape \(T, K\) = \(2, 6\)"):
        cdr.encode_joint_trajectory(NAMES, [0.1, 0.2], np.zeros((2, 5)), None, "f")
    with pytest.raises(ValueError, match="finite"):
        cdr.encode_joint_trajectory(NAMES, [0.1, math.nan], np.zeros((2, 6)), None, "f")


# -- sensor_msgs/JointState -----------------------------------------------------------------------
@FUZZ
@given(k=st.integers(0, 12), seed=st.integers(0, 2 ** 32 - 1), stamp=stamps, frame=frames,
       names=st.lists(frames, min_size=12, max_size=12), velocity=st.sampled_from(["given", "empty", "none"]))
def test_encode_joint_state_round_trips_through_rclpy(k, seed, stamp, frame, names, velocity):
    rng = np.random.default_rng(seed)
    pos, vel = _values(rng, 1, k, 0.1)[0], _values(rng, 1, k, 0.1)[0]
    v = {"given": vel, "empty": [], "none": None}[velocity]
    data = cdr.encode_joint_state(names[:k], pos, v, frame, Time(sec=stamp[0], nanosec=stamp[1]))
    assert cdr.header_stamp(data) == stamp
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == stamp and msg.header.frame_id == frame
    assert msg.name == names[:k] and len(msg.effort) == 0
    assert np.array_equal(np.asarray(msg.position), pos, equal_nan=True)
    assert np.array_equal(np.asarray(msg.velocity), vel if velocity == "given" else np.empty(0), equal_nan=True)


def test_durations_in_the_bytes_are_the_exact_rule():
    data = cdr.encode_joint_trajectory(NAMES, [2.9999999999999996, 4.0], np.zeros((2, 6)), None, "f")
    msg = deserialize_message(data, JointTrajectory)
    assert [p.time_from_start for p in msg.points] == [Duration(sec=3, nanosec=0), Duration(sec=4, nanosec=0)]


def _struct_joint_state(e: str, stamp, frame_id: str, names, position, velocity, effort=()) -> bytes:
    """Reference CDR writer of a JointState with plain struct packing and either byte order."""
    w = _StructWriter(e)
    put, string, out = w.put, w.string, w.out
    put("iI", *stamp, align=4)
    string(frame_id)
    put("I", len(names), align=4)
    for name in names:
        string(name)
    for values in (position, velocity, effort):
        put("I", len(values), align=4)
        if len(values):
            put(f"{len(values)}d", *values, align=8)
    return bytes(out)


def _bits(values) -> list[int]:
    """The float64 bit patterns (-0.0 is not 0.0, every NaN's payload counts)."""
    return np.asarray(values, dtype=np.float64).view(np.uint64).tolist()


def _same_joint_state(a, b) -> None:
    assert (a.stamp_ns, a.names) == (b.stamp_ns, b.names)
    assert a.position.dtype == b.position.dtype == a.velocity.dtype == b.velocity.dtype == np.float64
    assert _bits(a.position) == _bits(b.position) and _bits(a.velocity) == _bits(b.velocity)


NAN_PAYLOAD = np.uint64(0x7FF8_0000_0000_0123).view(np.float64)   # a quiet NaN that is not the default one


def _joint_state_stream(rng: np.random.Generator, n: int) -> list[tuple[str, bytes]]:
    """(kind, bytes): mostly one robot's joint states; among them other layouts, byte order, cut and garbled bytes."""
    out = []
    for _ in range(n):
        kind = rng.choice(["robot"] * 8 + ["rest", "reordered", "frame", "counts", "big", "cut", "flip", "garbage"])
        stamp = (int(rng.integers(-2 ** 31, 2 ** 31)), int(rng.integers(0, 10 ** 9)))
        names, frame, k, v = NAMES, "", 6, 6
        if kind == "reordered":
            names = NAMES[::-1]
        elif kind == "frame":
            frame = "base_" * int(rng.integers(1, 4))
        elif kind == "counts":
            k, v = int(rng.integers(0, 8)), int(rng.choice([0, 6]))
        pos, vel = _values(rng, 1, k, 0.1)[0], _values(rng, 1, v, 0.1)[0]
        if kind == "rest":                    # zero velocities, signed zeros, NaNs with payloads (kept bit for bit)
            pos[rng.random(k) < 0.3] = -0.0
            vel[:] = rng.choice([0.0, -0.0, 0.0, NAN_PAYLOAD], size=v)
            kind = "robot"
        data = _struct_joint_state(">" if kind == "big" else "<", stamp, frame, (names * 2)[:max(k, 6)], pos, vel,
                                   rng.normal(size=int(rng.integers(0, 3))))
        if kind == "cut":
            data = data[:int(rng.integers(0, len(data)))]
        elif kind == "flip":
            raw = bytearray(data)
            raw[int(rng.integers(0, len(raw)))] ^= 1 << int(rng.integers(0, 8))
            data = bytes(raw)
        elif kind == "garbage":
            data = b"\x00\x01\x00\x00" + rng.bytes(int(rng.integers(0, 120)))
        out.append((str(kind), data))
    return out


def _decoded(decode, data):
    try:
        return decode(data)
    except MessageError as exc:
        return exc


@pytest.mark.parametrize("seed", range(4))
def test_the_joint_state_decoder_reads_a_stream_as_decode_joint_state_does(monkeypatch, seed):
    in_full = []
    reference = cdr_joint_state._decode
    monkeypatch.setattr(cdr_joint_state, "_decode", lambda data: in_full.append(data) or reference(data))
    stream = _joint_state_stream(np.random.default_rng(seed), 400)
    decoder = cdr_joint_state.JointStateDecoder()
    got = [_decoded(decoder, d) for _, d in stream]
    robot_in_full = sum(any(d is f for f in in_full) for kind, d in stream if kind == "robot")
    expected = [_decoded(cdr.decode_joint_state, d) for _, d in stream]
    numbers = cdr_joint_state.JointStateDecoder()            # the tuples of floats the inbox reads
    for (_, d), g, e in zip(stream, got, expected):
        assert isinstance(g, MessageError) == isinstance(e, MessageError)
        n = _decoded(numbers.numbers, d)
        assert isinstance(n, MessageError) == isinstance(e, MessageError)
        if not isinstance(e, MessageError):
            _same_joint_state(g, e)
            assert (n.stamp_ns, n.names) == (e.stamp_ns, e.names)
            assert all(type(v) is float for v in n.position + n.velocity)
            assert _bits(n.position) == _bits(e.position) and _bits(n.velocity) == _bits(e.velocity)
    assert sum(isinstance(e, MessageError) for e in expected) > 20
    robot = sum(kind == "robot" for kind, _ in stream)
    assert robot_in_full < 5 < 150 < robot                    # the robot's own are read at known offsets


def _reference_reading(joint_names, data) -> JointReading | None:
    """The inbox's reading of a joint state through decode_joint_state and numpy (what it was before its fast path)."""
    try:
        msg = cdr.decode_joint_state(data)
    except MessageError:
        return None
    names = msg.names
    if len(msg.position) != len(names) or not set(joint_names) <= set(names):
        return None
    order = [names.index(n) for n in joint_names]
    pos = msg.position[order]
    if not np.all(np.isfinite(pos)):
        return None
    vel = msg.velocity[order] if len(msg.velocity) == len(names) else None
    if vel is not None and not np.all(np.isfinite(vel)):
        vel = None
    return JointReading(msg.stamp_ns, pos, vel)


@pytest.mark.parametrize("seed", range(4))
def test_the_inbox_reads_a_stream_as_decode_joint_state_and_numpy_do(seed):
    stream = _joint_state_stream(np.random.default_rng(100 + seed), 400)
    inbox = JointStateInbox(NAMES[::-1], lambda: 0)         # the robot's order is not the messages'
    kinds = set()
    for _, data in stream:
        got, expected = inbox._reading(data), _reference_reading(NAMES[::-1], data)
        assert (got is None) == (expected is None)
        if expected is None:
            continue
        assert got.stamp_ns == expected.stamp_ns and got.pose is None
        assert got.positions.dtype == np.float64 and got.positions.shape == (6,)
        assert _bits(got.positions) == _bits(expected.positions)
        assert (got.velocities is None) == (expected.velocities is None)
        if expected.velocities is not None:
            assert got.velocities.dtype == np.float64 and _bits(got.velocities) == _bits(expected.velocities)
            kinds.add("at rest" if not np.any(expected.velocities) else "moving")
        else:
            kinds.add("no velocities")
    assert kinds == {"at rest", "moving", "no velocities"}


@FUZZ
@given(k=st.integers(0, 9), seed=st.integers(0, 2 ** 32 - 1), stamp=stamps, frame=frames,
       names=st.lists(frames, min_size=9, max_size=9), velocity=st.booleans(), effort=st.booleans())
def test_joint_state_bytes_decode_as_rclpy_deserializes_them(k, seed, stamp, frame, names, velocity, effort):
    rng = np.random.default_rng(seed)
    pos, vel = _values(rng, 1, k, 0.1)[0], _values(rng, 1, k, 0.1)[0]
    msg = JointState(name=names[:k], position=pos.tolist(), velocity=vel.tolist() if velocity else [],
                     effort=rng.normal(size=k).tolist() if effort else [])
    msg.header.stamp, msg.header.frame_id = Time(sec=stamp[0], nanosec=stamp[1]), frame
    data = serialize_message(msg)
    decoder = cdr_joint_state.JointStateDecoder()
    for _ in range(2):                                        # in full, then at the offsets it learnt
        got = decoder(data)
        _same_joint_state(got, cdr.decode_joint_state(data))
        assert got.stamp_ns == stamp[0] * 1_000_000_000 + stamp[1] and got.names == tuple(names[:k])
        assert np.array_equal(got.position, pos, equal_nan=True)
        assert np.array_equal(got.velocity, vel if velocity else np.empty(0), equal_nan=True)


def test_truncated_joint_state_bytes_are_refused_at_known_offsets_too():
    data = _struct_joint_state("<", (1, 2), "base", NAMES, np.arange(6.0), np.ones(6), [0.5])
    decoder = cdr_joint_state.JointStateDecoder()
    decoder(data)
    ends = len(_struct_joint_state("<", (1, 2), "base", NAMES, np.arange(6.0), np.ones(6))) - 4   # the velocities' end
    for cut in range(ends):
        with pytest.raises(MessageError, match="garbled JointState"):
            decoder(data[:cut])
        with pytest.raises(MessageError, match="garbled JointState"):
            cdr.decode_joint_state(data[:cut])
    _same_joint_state(decoder(data[:ends]), cdr.decode_joint_state(data[:ends]))


# -- geometry_msgs/PoseStamped (the controller's end_effector_pose) ---------------------------------
@FUZZ
@given(seed=st.integers(0, 2 ** 32 - 1), stamp=stamps, frame=frames, e=st.sampled_from(["<", ">"]))
def test_pose_stamped_bytes_give_the_pose_rclpy_deserializes(seed, stamp, frame, e):
    rng = np.random.default_rng(seed)
    values = _values(rng, 1, 7, 0.1)[0]
    if e == "<":
        msg = PoseStamped()
        msg.header.stamp, msg.header.frame_id = Time(sec=stamp[0], nanosec=stamp[1]), frame
        p, q = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z, q.x, q.y, q.z, q.w = (float(v) for v in values)
        data = serialize_message(msg)
    else:
        out = bytearray(b"\x00\x00\x00\x00") + struct.pack(">iI", *stamp)
        raw = frame.encode() + b"\0"
        out += struct.pack(">I", len(raw)) + raw
        out += bytes(-(len(out) - 4) % 8) + struct.pack(">7d", *values)
        data = bytes(out)
    ref = deserialize_message(data, PoseStamped)
    expected = [ref.pose.position.x, ref.pose.position.y, yaw_from_quaternion(ref.pose.orientation)]
    assert np.array_equal(pose_stamped_xy_yaw(data), expected, equal_nan=True)


def test_truncated_or_garbled_pose_stamped_bytes_are_refused():
    data = cdr.encode_pose_stamped([0.6, 0.45, 0.3], "prrr_base", (3, 4))
    np.testing.assert_allclose(pose_stamped_xy_yaw(data), [0.6, 0.45, 0.3], atol=1e-15)
    for cut in range(len(data)):
        with pytest.raises(MessageError, match="garbled PoseStamped"):
            pose_stamped_xy_yaw(data[:cut])
    with pytest.raises(MessageError, match="garbled PoseStamped"):
        pose_stamped_xy_yaw(b"\x00\x07" + data[2:])
