"""JTC's spline and trajectory sampling: the expected values of ros2_controllers' own unit tests.

Each test names the test of ``joint_trajectory_controller/test/test_trajectory.cpp`` (jazzy branch)
it restates; their tolerance is EPS = 1e-8.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from prrr_planner.core.execution.spline import (
    Trajectory,
    TrajectoryPoint,
    interpolate_between_points,
    segment_degree,
)

EPS = 1e-8
S = 1_000_000_000          # ns per s
NOW = 1_700_000_000 * S     # any wall-clock-like time


def pt(t_s, pos=(), vel=(), acc=(), eff=()):
    return TrajectoryPoint(round(t_s * S), pos, vel, acc, eff)


def three_positions():
    return [pt(1.0, [1.0]), pt(2.0, [2.0]), pt(3.0, [3.0])]


def test_sample_trajectory_positions():
    """TestTrajectory.sample_trajectory_positions: linear from the point before, then between points."""
    traj = Trajectory(three_positions(), stamp_ns=0)
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    s = traj.sample(NOW)
    assert (s.start_index, s.end_index, traj.last_sample_index) == (0, 0, 0)
    assert s.point.positions[0] == pytest.approx(0.0, abs=EPS)
    assert s.point.velocities[0] == pytest.approx(1.0, abs=EPS)
    assert s.point.accelerations[0] == pytest.approx(0.0, abs=EPS)
    assert not traj.sample(NOW - S // 2).valid                       # before the point before the trajectory
    s = traj.sample(NOW + S // 2)
    assert (s.start_index, s.end_index) == (0, 0)
    assert s.point.positions[0] == pytest.approx(0.5, abs=EPS)
    assert s.point.velocities[0] == pytest.approx(1.0, abs=EPS)
    s = traj.sample(NOW + S)
    assert (s.start_index, s.end_index, traj.last_sample_index) == (0, 1, 0)
    assert s.point.positions[0] == pytest.approx(1.0, abs=EPS)
    assert s.point.velocities[0] == pytest.approx(1.0, abs=EPS)
    s = traj.sample(NOW + 3 * S // 2)
    assert (s.start_index, s.end_index) == (0, 1)
    assert s.point.positions[0] == pytest.approx(1.5, abs=EPS)
    s = traj.sample(NOW + 5 * S // 2)
    assert traj.last_sample_index == 1
    assert s.point.positions[0] == pytest.approx(2.5, abs=EPS)
    s = traj.sample(NOW + 3 * S)
    assert traj.last_sample_index == 2
    assert s.point.positions[0] == pytest.approx(3.0, abs=EPS)
    for after in (3.125, 30.0):                                    # past the points: the last one, held
        s = traj.sample(NOW + round(after * S))
        assert (s.start_index, s.end_index, traj.last_sample_index) == (2, 3, 2)
        assert s.point.positions[0] == pytest.approx(3.0, abs=EPS)
        assert s.point.velocities[0] == 0.0 and s.point.accelerations[0] == 0.0


def test_interpolation_pos_vel():
    """TestTrajectory.interpolation_pos_vel: cubic Hermite of x³ - 2x (the end's acceleration is ignored)."""
    a, b = pt(1.0, [0.0], [-2.0]), pt(3.0, [4.0], [10.0], [0.0])
    assert segment_degree(a, b) == "cubic"
    ta, tb = a.time_from_start_ns, b.time_from_start_ns
    s = interpolate_between_points(ta, a, tb, b, ta)
    np.testing.assert_allclose([s.positions[0], s.velocities[0], s.accelerations[0]], [0.0, -2.0, 0.0], atol=EPS)
    s = interpolate_between_points(ta, a, tb, b, ta + round(math.sqrt(2.0) * S))       # zero crossing
    np.testing.assert_allclose([s.positions[0], s.velocities[0], s.accelerations[0]],
                               [0.0, 4.0, 6.0 * math.sqrt(2.0)], atol=EPS)
    s = interpolate_between_points(ta, a, tb, b, tb)
    np.testing.assert_allclose([s.positions[0], s.velocities[0], s.accelerations[0]], [4.0, 10.0, 12.0], atol=EPS)


def test_interpolation_pos_vel_accel():
    """TestTrajectory.interpolation_pos_vel_accel: quintic of x(x-1)(x-2)(x-3)(x-4)."""
    a, b = pt(1.0, [0.0], [24.0], [-100.0]), pt(3.0, [0.0], [4.0], [0.0])
    assert segment_degree(a, b) == "quintic"
    ta, tb = a.time_from_start_ns, b.time_from_start_ns
    for t, expected in ((ta, [0.0, 24.0, -100.0]), (ta + S, [0.0, -6.0, 10.0]), (tb, [0.0, 4.0, 0.0])):
        s = interpolate_between_points(ta, a, tb, b, t)
        np.testing.assert_allclose([s.positions[0], s.velocities[0], s.accelerations[0]], expected, atol=EPS)


def test_fill_point_before_with_same_degree_as_traj():
    """TestTrajectory.fill_point_before_with_same_degree_as_traj: the bridge gets the trajectory's degree.

    A positions-only state gets zero velocity and acceleration, so the bridge is a quintic.
    """
    pts = [pt(1.0, [1.0], [0.0], [0.0]), pt(2.0, [2.0], [0.0], [0.0])]
    traj = Trajectory(pts, stamp_ns=0)
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    assert segment_degree(traj.state_before, pts[0]) == "quintic"
    s = traj.sample(NOW)
    assert (s.start_index, s.end_index, traj.last_sample_index) == (0, 0, 0)
    np.testing.assert_allclose([s.point.positions[0], s.point.velocities[0], s.point.accelerations[0]],
                               [0.0, 0.0, 0.0], atol=EPS)
    # and mid-bridge it is the rest-to-rest quintic 10s³ - 15s⁴ + 6s⁵
    s = traj.sample(NOW + S // 2).point
    assert s.positions[0] == pytest.approx(0.5, abs=EPS)
    assert s.velocities[0] == pytest.approx(1.875, abs=EPS)


def test_skip_interpolation():
    """TestTrajectory.skip_interpolation: 'none' forwards the point before, then the *next* waypoint."""
    traj = Trajectory(three_positions(), stamp_ns=0)
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    expected = {0.0: 0.0, 0.5: 0.0, 1.0: 2.0, 1.5: 2.0, 2.5: 3.0, 3.0: 3.0, 3.125: 3.0}
    for t, pos in expected.items():
        s = traj.sample(NOW + round(t * S), "none")
        assert s.point.positions[0] == pytest.approx(pos, abs=EPS), t


def test_update_trajectory():
    """TestTrajectory.update_trajectory: a new trajectory samples from its start again."""
    traj = Trajectory(three_positions(), stamp_ns=0)
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    traj.sample(NOW)
    traj.sample(NOW + 5 * S // 2)
    assert traj.last_sample_index == 1
    traj = Trajectory(three_positions(), stamp_ns=0)       # JTC's update(): start, index and sampled reset
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    s = traj.sample(NOW)
    assert (s.start_index, s.end_index, traj.last_sample_index) == (0, 0, 0)
    assert s.point.velocities[0] == pytest.approx(1.0, abs=EPS)
    s = traj.sample(NOW + 3 * S // 2)
    assert (s.start_index, s.end_index, traj.last_sample_index) == (0, 1, 0)
    assert s.point.positions[0] == pytest.approx(1.5, abs=EPS)


def test_stamp_zero_starts_at_the_first_sample_and_a_stamp_starts_at_itself():
    """trajectory.cpp: a stamp of 0 means "at the first sample"; otherwise time_from_start counts from it."""
    traj = Trajectory(three_positions(), stamp_ns=0)
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    traj.sample(NOW + 7)
    assert traj.start_ns == NOW + 7
    traj = Trajectory(three_positions(), stamp_ns=NOW - 3 * S // 2)       # stamp 1.5 s in the past
    traj.set_point_before(NOW, pt(0.0, [0.0]))
    s = traj.sample(NOW)
    assert (s.start_index, s.end_index) == (0, 1)                           # entered mid-way, no bridge
    assert s.point.positions[0] == pytest.approx(1.5, abs=EPS)


def test_outside_a_segment_the_spline_is_the_straight_line_clamped_to_the_nearer_end():
    a, b = pt(0.0, [0.0], [5.0], [1.0]), pt(1.0, [2.0], [0.0], [0.0])
    s = interpolate_between_points(0, a, S, b, np.array([-S, 2 * S]))
    np.testing.assert_allclose(s.positions[:, 0], [0.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(s.velocities[:, 0], [2.0, 2.0], atol=1e-15)     # the line's slope
    np.testing.assert_array_equal(s.accelerations[:, 0], [0.0, 0.0])


def test_velocities_on_one_end_only_give_a_line_and_accelerations_without_velocities_give_zeros():
    """The fields *both* ends have choose the degree.

    JTC has no branch for accelerations without velocities and leaves the output at 0 (a position
    command of 0 inside such a segment).
    """
    a, b = pt(0.0, [1.0], [3.0]), pt(1.0, [2.0])
    assert segment_degree(a, b) == "linear"
    assert interpolate_between_points(0, a, S, b, S // 4).positions[0] == pytest.approx(1.25)
    a, b = pt(0.0, [1.0], [], [0.5]), pt(1.0, [2.0], [0.0], [0.5])
    assert segment_degree(a, b) == "none"
    s = interpolate_between_points(0, a, S, b, S // 4)
    np.testing.assert_array_equal([s.positions[0], s.velocities[0]], [0.0, 0.0])


def test_a_vector_of_times_gives_the_scalar_samples_bitwise():
    rng = np.random.default_rng(3)
    a = pt(0.2, rng.normal(size=4), rng.normal(size=4), rng.normal(size=4))
    b = pt(0.7, rng.normal(size=4), rng.normal(size=4), rng.normal(size=4))
    times = np.array([0, 250_000_000, 333_333_333, 700_000_000, 900_000_000])
    vec = interpolate_between_points(a.time_from_start_ns, a, b.time_from_start_ns, b, times)
    for k, t in enumerate(times):
        one = interpolate_between_points(a.time_from_start_ns, a, b.time_from_start_ns, b, int(t))
        np.testing.assert_array_equal(vec.positions[k], one.positions)
        np.testing.assert_array_equal(vec.velocities[k], one.velocities)
        np.testing.assert_array_equal(vec.accelerations[k], one.accelerations)
