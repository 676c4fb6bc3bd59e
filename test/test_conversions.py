"""Message edges of the nodes: Path -> poses and JointTrajectory validation (ROS message classes, no DDS)."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("nav_msgs.msg", reason="ROS 2 Jazzy messages are not installed")

from builtin_interfaces.msg import Time  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from prrr_planner.nodes.conversions import (  # noqa: E402
    MessageError,
    PathArrays,
    duration,
    duration_parts,
    path_arrays,
    path_to_poses,
    poses_from_path_arrays,
    poses_to_path,
    yaw_from_quaternion,
)
from prrr_planner.nodes.trajectory_messages import TrajectoryCommand, trajectory_arrays, trajectory_msg  # noqa: E402
from prrr_planner.tools.paths import circle  # noqa: E402

NAMES = ("prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3")
LO, HI = np.r_[-0.5, -0.2, -0.2, [-7.0] * 3], np.r_[0.5, 0.8, 0.8, [7.0] * 3]


# -- time -----------------------------------------------------------------------------------------
def test_duration_carries_into_seconds():
    """The reported example: 2.9999999999999996 s was encoded (2 s, 0 ns), i.e. before 2.99... s."""
    d = duration(2.9999999999999996)
    assert (d.sec, d.nanosec) == (3, 0)
    assert [v.tolist() for v in duration_parts([2.9999999999999996])] == [[3], [0]]
    d = duration(1.999999999)
    assert (d.sec, d.nanosec) == (1, 999_999_999)
    assert (duration(-0.25).sec, duration(-0.25).nanosec) == (-1, 750_000_000)
    with pytest.raises(ValueError, match="finite"):
        duration(math.nan)
    with pytest.raises(ValueError, match="int32"):
        duration(2.0 ** 31)


# times in [0, 1e6] s: plain floats, and floats a few ulps below a whole second (where the wrap happened)
_below_whole = st.tuples(st.integers(1, 10 ** 6), st.integers(1, 4)).map(
    lambda a: float(np.nextafter(np.float64(a[0]), 0.0, dtype=np.float64) - (a[1] - 1) * np.spacing(float(a[0]))))
_times = st.one_of(st.floats(0.0, 1e6), _below_whole, st.integers(0, 10 ** 6).map(lambda s: s + 0.9999999995))


@settings(max_examples=400, deadline=None)
@given(_times, _times)
def test_duration_is_exact_and_monotone(a, b):
    for t in (a, b):
        d = duration(t)
        assert 0 <= d.nanosec < 1_000_000_000
        # exact: within half a nanosecond (plus the float rounding of (t - sec) * 1e9, < 1e-15 s)
        assert abs(Fraction(d.sec) + Fraction(d.nanosec, 10 ** 9) - Fraction(t)) <= Fraction(1, 2 * 10 ** 9) + 1e-15
        assert abs(d.sec + d.nanosec * 1e-9 - t) <= 0.5e-9 + 2 * np.spacing(t)
    lo, hi = sorted((a, b))
    assert (duration(lo).sec, duration(lo).nanosec) <= (duration(hi).sec, duration(hi).nanosec)
    sec, ns = duration_parts([a, b])              # the vectorised rule is the same rule
    assert [(s, n) for s, n in zip(sec.tolist(), ns.tolist())] == [(duration(t).sec, duration(t).nanosec)
                                                                    for t in (a, b)]


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 300))
def test_encoded_times_never_go_backwards(seed, n):
    """Sorted times, half of them a hair below whole seconds, encode to non-decreasing (sec, nanosec)."""
    rng = np.random.default_rng(seed)
    t = np.sort(np.concatenate([rng.uniform(0, 50, n), np.nextafter(rng.integers(1, 50, n).astype(float), 0)]))
    sec, ns = duration_parts(t)
    total = sec * 1_000_000_000 + ns
    assert np.all(np.diff(total) >= 0) and np.all((ns >= 0) & (ns < 1_000_000_000))
    assert np.all(np.abs(total * 1e-9 - t) <= 0.5e-9 + 4 * np.spacing(t))


# -- paths ----------------------------------------------------------------------------------------
def test_path_round_trip_keeps_x_y_yaw():
    poses = circle((0.6, 0.45), 0.1, 17, phi=0.3)
    poses[:, 2] = np.linspace(-3.0, 3.0, len(poses))
    back = path_to_poses(poses_to_path(poses, "prrr_base"), "prrr_base")
    np.testing.assert_allclose(back, poses, atol=1e-12)


def test_path_arrays_is_the_decoded_form():
    msg = poses_to_path(circle((0.6, 0.45), 0.1, 4), "prrr_base", stamp=Time(sec=7, nanosec=9))
    msg.poses[1].header.frame_id = ""
    pa = path_arrays(msg)
    assert isinstance(pa, PathArrays) and pa.stamp == (7, 9) and pa.frame_id == "prrr_base"
    assert pa.pose_frame_ids == ("prrr_base", "", "prrr_base", "prrr_base", "prrr_base")
    assert pa.values.shape == (5, 7) and pa.values.dtype == np.float64
    assert pa.values[0].tolist() == pytest.approx([0.7, 0.45, 0.0, 0.0, 0.0, 0.0, 1.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        pa.frame_id = "map"
    assert path_arrays(poses_to_path(np.empty((0, 3)), "prrr_base")).values.shape == (0, 7)


@pytest.mark.parametrize("edit, reason", [
    (lambda m: setattr(m.header, "frame_id", "map"), "frame_id 'map' is not the expected 'prrr_base'"),
    (lambda m: setattr(m.poses[1].pose.position, "z", 0.01), "pose 1 is not planar"),
    (lambda m: setattr(m.poses[3].pose.position, "z", math.nan), "pose 3 is not planar"),
    (lambda m: setattr(m.poses[1].pose.orientation, "w", 0.0), "pose 1 has a non-unit orientation quaternion"),
    (lambda m: setattr(m.poses[2].pose.orientation, "w", math.nan), r"pose 2 .*non-unit .*\(norm nan\)"),
    (lambda m: setattr(m.poses[2].pose.orientation, "x", math.inf), r"pose 2 .*non-unit .*\(norm inf\)"),
    (lambda m: setattr(m.poses[5].pose.orientation, "y", 1e200), "pose 5 has a non-unit"),
    (lambda m: setattr(m.poses[4].header, "frame_id", "odom"), "pose 4 has frame_id 'odom'"),
])
def test_bad_paths(edit, reason):
    msg = poses_to_path(circle((0.6, 0.45), 0.1, 9), "prrr_base")
    edit(msg)
    with pytest.raises(MessageError, match=reason):
        path_to_poses(msg, "prrr_base")


def test_what_the_core_checks_passes_through():
    """Pose count, finiteness of x and y, emptiness and workspace are RedundancyPlanner.validate's to refuse."""
    msg = poses_to_path(circle((0.6, 0.45), 0.1, 9), "prrr_base")
    msg.poses[2].pose.position.x = math.nan
    msg.poses[3].pose.position.y = -math.inf
    msg.poses[4].pose.position.x = 50.0                         # far outside any workspace
    out = path_to_poses(msg, "prrr_base")
    assert out.shape == (10, 3) and math.isnan(out[2, 0]) and out[3, 1] == -math.inf and out[4, 0] == 50.0
    assert np.isfinite(np.delete(out, [2, 3], axis=0)).all()
    assert path_to_poses(poses_to_path(np.empty((0, 3)), "prrr_base"), "prrr_base").shape == (0, 3)
    assert path_to_poses(poses_to_path(circle((0.6, 0.45), 0.1, 2000), "prrr_base"), "prrr_base").shape == (2001, 3)


def test_roll_is_detected():
    msg = poses_to_path(circle((0.6, 0.45), 0.1, 5), "prrr_base")
    q = msg.poses[0].pose.orientation
    q.x, q.w = math.sin(0.05), math.cos(0.05)
    with pytest.raises(MessageError, match=r"pose 0 is not planar .*roll = 0.1"):
        path_to_poses(msg, "prrr_base")
    assert yaw_from_quaternion(msg.poses[1].pose.orientation) == pytest.approx(0.0)


def test_poses_from_path_arrays_checks_the_decoded_form():
    values = np.tile([0.6, 0.45, 0.0, 0.0, 0.0, math.sin(0.2), math.cos(0.2)], (3, 1))
    pa = PathArrays((0, 0), "prrr_base", ("", "prrr_base", ""), values)
    np.testing.assert_allclose(poses_from_path_arrays(pa, "prrr_base"), [[0.6, 0.45, 0.4]] * 3, atol=1e-15)
    with pytest.raises(MessageError, match="pose 2 has frame_id 'map'"):
        poses_from_path_arrays(dataclasses.replace(pa, pose_frame_ids=("", "", "map")), "prrr_base")


# -- trajectories ---------------------------------------------------------------------------------
def test_trajectory_round_trip_and_reordering():
    times = np.array([0.0, 0.25, 1.5])
    pos = np.arange(18, dtype=float).reshape(3, 6) / 100
    vel = -pos
    msg = trajectory_msg(NAMES, times, pos, vel, "prrr_base")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    cmd = trajectory_arrays(msg, NAMES, LO, HI)
    assert isinstance(cmd, TrajectoryCommand) and cmd.stamp_s == 0.0 and cmd.frame_id == "prrr_base"
    np.testing.assert_allclose(cmd.times, times)
    np.testing.assert_allclose(cmd.positions, pos)
    np.testing.assert_allclose(cmd.velocities, vel)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.stamp_s = 1.0
    msg.joint_names = list(reversed(NAMES))
    cmd2 = trajectory_arrays(msg, NAMES, LO, HI)
    np.testing.assert_allclose(cmd2.positions, pos[:, ::-1])
    np.testing.assert_allclose(cmd2.velocities, vel[:, ::-1])


@pytest.mark.parametrize("stamp, parts", [(None, (0, 0)), (0, (0, 0)), ((12, 5), (12, 5)),
                                          (Time(sec=1_700_000_000, nanosec=250_000_000), (1_700_000_000, 250_000_000))])
def test_trajectory_stamp(stamp, parts):
    msg = trajectory_msg(NAMES, [0.5], np.zeros((1, 6)), np.zeros((1, 6)), "prrr_base", stamp=stamp)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == parts
    cmd = trajectory_arrays(msg, NAMES, LO, HI)
    assert cmd.stamp == parts and cmd.stamp_s == pytest.approx(parts[0] + parts[1] * 1e-9, abs=1e-9)


def test_trajectory_msg_times_are_exact():
    times = np.array([0.5, 2.9999999999999996, 3.5])
    msg = trajectory_msg(NAMES, times, np.zeros((3, 6)), np.zeros((3, 6)), "prrr_base")
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points] == [
        (0, 500_000_000), (3, 0), (3, 500_000_000)]
    trajectory_arrays(msg, NAMES, LO, HI)          # strictly increasing: accepted


def _msg(points, names=NAMES):
    m = JointTrajectory(joint_names=list(names))
    for t, pos, vel, *rest in points:
        acc, eff = (rest + [[], []])[:2]
        m.points.append(JointTrajectoryPoint(positions=pos, velocities=vel, accelerations=acc, effort=eff,
                                             time_from_start=duration(t)))
    return m


@pytest.mark.parametrize("msg, reason", [
    (_msg([(0.1, [0.0] * 6, [])], names=NAMES[:5] + ("x",)), "joint_names must be exactly"),
    (_msg([(0.1, [0.0] * 6, [])], names=NAMES[:5] + NAMES[:1]), "joint_names must be exactly"),
    (_msg([]), "no points"),
    (_msg([(0.1, [0.0] * 5, [])]), "point 0 has 5 positions for 6 joints"),
    (_msg([(0.1, [0.0] * 6, [0.0] * 3)]), "point 0 has 3 velocities for 6 joints"),
    (_msg([(0.1, [0.0] * 6, []), (0.2, [0.0] * 6, [], [0.0] * 2)]), r"point 1 has 2 accelerations for 6 joints "
                                                                    r"\(give 0 or 6\)"),
    (_msg([(0.1, [0.0] * 6, [], [], [0.0] * 7)]), r"point 0 has 7 effort for 6 joints \(give 0 or 6\)"),
    (_msg([(0.1, [0.0] * 6, [], [0.0] * 6, [0.0] * 6), (0.2, [0.0] * 6, [], [], [1.0])]), "point 1 has 1 effort"),
    (_msg([(0.1, [0.0] * 6, []), (0.1, [0.0] * 6, [])]), "strictly increasing"),
    (_msg([(0.2, [0.0] * 6, []), (0.1, [0.0] * 6, [])]), "strictly increasing"),
    (_msg([(0.1, [0.0, math.inf, 0, 0, 0, 0], [])]), "non-finite positions"),
    (_msg([(0.1, [0.0] * 6, [0, 0, math.nan, 0, 0, 0])]), "non-finite velocities"),
    (_msg([(0.1, [0.0] * 6, [math.nan] * 6)]), "non-finite velocities"),    # given, all NaN: not "absent"
    (_msg([(0.1, [0.0, 0.0, 0.9, 0, 0, 0], [])]), r"prismatic_3 = 0.9000 is outside its limits \[-0.2000, 0.8000\]"),
    (_msg([(0.1, [0.0, 0.0, 0.0, 0, 8.0, 0], [])]), "revolute_2 = 8.0000 is outside"),
])
def test_bad_trajectories(msg, reason):
    with pytest.raises(MessageError, match=reason):
        trajectory_arrays(msg, NAMES, LO, HI)


def test_accelerations_and_effort_of_one_per_joint_are_accepted():
    msg = _msg([(0.1, [0.0] * 6, [], [0.5] * 6, []), (0.2, [0.0] * 6, [0.1] * 6, [], [1.0] * 6)])
    cmd = trajectory_arrays(msg, NAMES, LO, HI)
    assert np.isnan(cmd.velocities[0]).all() and cmd.velocities[1].tolist() == [0.1] * 6


def test_too_many_waypoints_are_refused_before_any_work():
    msg = _msg([(0.1 * (i + 1), [0.0] * 6, []) for i in range(4)])
    assert len(trajectory_arrays(msg, NAMES, LO, HI, max_points=4).times) == 4
    msg.points[2].positions = [0.0] * 5            # would be refused later, if the points were looked at
    with pytest.raises(MessageError, match="trajectory has 4 points, more than max_waypoints = 3"):
        trajectory_arrays(msg, NAMES, LO, HI, max_points=3)
