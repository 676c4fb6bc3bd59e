"""The compiled timeline sampling, plausibility check and state assembly against their numpy references, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT
from test_motion import at_home

from prrr_planner.core import jit
from prrr_planner.core.execution import timeline_compiled as tc
from prrr_planner.core.execution.state_check import LAG_SAMPLES, StateCheck, deviation
from prrr_planner.core.execution.timeline import Timeline
from prrr_planner.core.execution.tracker import JointReading, Tracker
from prrr_planner.core.execution.trajectory import JointTrajectory
from prrr_planner.core.kinematics.geometry import kernel_geometry
from prrr_planner.core.motion import MotionSettings
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
MAP3 = ROOT / "config" / "maps" / "radius_map_r3.npz"
NS = 1_000_000_000
MS = NS // 1000
T0 = 1_700_000_000 * NS                 # ROS time now: the nanoseconds of a real clock
L = 0.3                                 # m: between_waypoints scales its distance by it (not the pose)


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, MAP3, time_budget=None, stagnation=8, seed=3,
                                        min_dexterity=0.05)


@pytest.fixture(scope="module")
def motions(planner):
    """Planned motions (quintic, with waypoint poses) on random circles from home."""
    rng = np.random.default_rng(7)
    out = []
    while len(out) < 4:
        c = (rng.uniform(0.45, 0.75), rng.uniform(0.35, 0.55))
        m = planner.plan_motion(circle(c, rng.uniform(0.02, 0.12), int(rng.integers(10, 40))), at_home(planner.robot),
                                MotionSettings(cartesian_speed=rng.uniform(0.05, 0.4)))
        if m.success:
            out.append(m.trajectory)
    return out


def timelines(motions):
    """The same timeline twice, compiled and the numpy reference: every interpolation, a single waypoint, holds."""
    a, b = motions[0], motions[1]
    hermite = JointTrajectory(b.times, b.positions, b.velocities, b.poses)
    lines = JointTrajectory(a.times, a.positions, None, a.poses)
    single = JointTrajectory(np.zeros(1), a.positions[-1:], np.zeros((1, 6)), a.poses[-1:],
                             accelerations=np.zeros((1, 6)))
    out = []
    for compiled in (True, False):
        tl = Timeline(a.positions[0], compiled=compiled)
        start = T0
        for traj in (a, hermite, motions[2], lines, single, motions[3]):
            tl.switch(start, traj)
            start += round(0.6 * traj.duration * 1e9) + 7                  # taken over mid-way
        out.append(tl)
    degrees = [None if s.kernel_arrays is None else s.kernel_arrays[4] for s in out[0].segments]
    assert degrees == [tc.QUINTIC, 3, tc.QUINTIC, 1, None, tc.QUINTIC]
    return out


def times_on(tl: Timeline, rng) -> np.ndarray:
    """Absolute times (ns, increasing) before, across and after every segment, and exactly on its waypoints."""
    ends = [s.start_ns + round(s.trajectory.duration * 1e9) for s in tl.segments]
    at = [rng.integers(T0 - NS, max(ends) + NS, 400)]
    for s in tl.segments:
        knots = s.start_ns + np.round(s.trajectory.times * 1e9).astype(np.int64)
        at += [knots, knots + 1, knots - 1, np.array([s.start_ns - 1, s.start_ns])]
    return np.unique(np.concatenate(at))


def test_timeline_samples_are_the_numpy_reference(motions):
    fast, ref = timelines(motions)
    at = times_on(ref, np.random.default_rng(1))
    for got, expected in zip(fast.sample_many(at), ref.sample_many(at)):
        for name in ("positions", "velocities", "accelerations"):
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name))
        assert (got.waypoint, got.t, got.segment) == (expected.waypoint, expected.t, expected.segment)
    np.testing.assert_array_equal(fast.positions_many(at), ref.positions_many(at))
    np.testing.assert_array_equal(ref.positions_many(at), np.array([s.positions for s in ref.sample_many(at)]))
    for t in at[::7]:
        got, expected = fast.sample(int(t)), ref.sample(int(t))
        np.testing.assert_array_equal(np.r_[got.positions, got.velocities, got.accelerations],
                                      np.r_[expected.positions, expected.velocities, expected.accelerations])
        assert (got.waypoint, got.t, got.segment) == (expected.waypoint, expected.t, expected.segment)


def test_states_many_and_their_fk_guesses_are_each_time_sampled_alone(motions):
    # The continuation's arrays against Timeline.sample and TimelineSample.between_waypoints, time by time.
    hold_pose = np.array([0.6, 0.45, 0.1])
    for tl in timelines(motions):
        at = times_on(tl, np.random.default_rng(3))
        states = tl.states_many(at)
        guesses = states.fk_guesses(hold_pose)
        held = 0
        for i, t in enumerate(at):
            one = tl.sample(int(t))
            np.testing.assert_array_equal(np.r_[states.positions[i], states.velocities[i], states.accelerations[i]],
                                          np.r_[one.positions, one.velocities, one.accelerations])
            assert (states.waypoints[i], states.t[i], states.segments[i]) == (one.waypoint, one.t, one.segment)
            near = one.between_waypoints(L)
            np.testing.assert_array_equal(guesses[i], hold_pose if near is None else near[0])
            held += near is None
        assert 0 < held < len(at)                   # both the held state and the segments were sampled
        assert states.fk_guesses(None) is None       # holding with no pose: no guesses at all
        no_poses = Timeline(motions[0].positions[0], compiled=tl.compiled)
        m = motions[0]
        no_poses.switch(T0, JointTrajectory(m.times, m.positions, m.velocities, None, accelerations=m.accelerations))
        assert no_poses.states_many(np.array([T0 + MS])).fk_guesses(hold_pose) is None


def test_the_deviation_of_a_joint_state_is_the_numpy_reference(motions):
    fast, ref = timelines(motions)
    rng = np.random.default_rng(2)
    at = times_on(ref, rng)
    commanded = ref.positions_many(at)
    checked = 0
    for lag in (0, 20 * MS, 33 * MS + 1):
        for t, q in zip(at, commanded):
            q = q + rng.normal(0.0, 10.0 ** rng.uniform(-6, -1), 6) * (rng.uniform(size=6) < 0.5)
            reading = JointReading(int(t), q)
            got, expected = deviation(fast, reading, lag), deviation(ref, reading, lag)
            assert got == expected
            checked += got > 1e-3
    assert 0 < checked < 3 * len(at)                   # both sides of the tolerance were met
    nan = JointReading(int(at[5]), np.r_[np.nan, commanded[5][1:]])
    assert np.isnan(deviation(fast, nan, 20 * MS)) and np.isnan(deviation(ref, nan, 20 * MS))
    assert LAG_SAMPLES == 7


def test_the_tracker_s_state_is_the_numpy_reference(planner, motions):
    robot = planner.robot
    trackers = [Tracker(robot, StateCheck(), compiled=c) for c in (True, False)]
    home = at_home(robot).joints
    for tracker in trackers:
        tracker.follow([JointReading(T0 - k * 50 * MS, home, None) for k in (3, 2, 1, 0)])
        start = T0
        for traj in motions:
            tracker.send(start, start, traj, forget_before_ns=T0)
            tracker.commit()
            start += round(0.5 * traj.duration * 1e9)
    fast, ref = trackers
    assert fast.compiled and not ref.compiled and fast.timeline.compiled and not ref.timeline.compiled
    for t in times_on(ref.timeline, np.random.default_rng(3))[::3]:
        got, expected = fast.state_at(int(t)), ref.state_at(int(t))
        for name in ("pose", "joints", "velocities", "accelerations"):
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name))
        assert got.running is expected.running and got.running_t == expected.running_t


def test_compiled_assembly_is_the_forward_kinematics(robot):
    rng = np.random.default_rng(4)
    geo = kernel_geometry(robot)
    home = at_home(robot)
    converged = 0
    for _ in range(300):
        q = home.joints + rng.normal(0.0, 10.0 ** rng.uniform(-4, 0), 6)
        guess = home.pose + rng.normal(0.0, 0.02, 3)
        ok, x, y, phi = tc.assemble(q, *guess, geo)
        fk = robot.forward_kinematics(q[3:], q[:3], guess)
        assert ok == fk.converged
        if ok:
            np.testing.assert_array_equal([x, y, phi], fk.pose)
        converged += ok
    assert 0 < converged < 300


def test_swept_distance_is_state_check_s_rule():
    rng = np.random.default_rng(5)
    for _ in range(200):
        commanded = rng.normal(size=(int(rng.integers(1, 9)), 6))
        p = rng.normal(size=6) * 2.0
        low, high = commanded.min(axis=0), commanded.max(axis=0)
        expected = float(np.max(np.maximum(low - p, p - high).clip(min=0.0)))
        assert tc.swept_distance(commanded, p) == expected
