"""The compiled smooth stop (numba) against its numpy forms, bit for bit (no ROS).

Along the running motion the kernel is ``stop._stop_along_numpy`` with the compiled peaks (what the planner
ran before the kernel); the quintic stop and its duration use the numpy peaks in both forms.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

from prrr_planner.core import jit
from prrr_planner.core.execution import stop
from prrr_planner.core.execution import stop_compiled as sc
from prrr_planner.core.execution.timing import segment_peaks
from prrr_planner.core.kinematics.geometry import kernel_geometry
from prrr_planner.core.motion import MotionSettings, RobotState
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.tools.paths import circle

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
FIELDS = ("times", "positions", "velocities", "accelerations", "poses")


@pytest.fixture(scope="module")
def planner():
    return RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz", time_budget=None,
                                        stagnation=8, seed=5)


@pytest.fixture(scope="module")
def limits(planner):
    return planner.robot.config.motion_limits


@pytest.fixture(scope="module")
def moving(planner):
    """States on planned motions (their running trajectory known): anywhere, at a waypoint, near the end."""
    robot, rng = planner.robot, np.random.default_rng(17)
    home = RobotState.at_rest(robot)
    states = []
    while len(states) < 80:
        c = (rng.uniform(0.5, 0.7), rng.uniform(0.4, 0.5))
        path = circle(c, rng.uniform(0.03, 0.12), int(rng.integers(12, 50)), phi=rng.uniform(-0.3, 0.3))
        m = planner.plan_motion(path, home, MotionSettings(cartesian_speed=rng.uniform(0.1, 0.4)))
        if not m.success:
            continue
        traj = m.trajectory
        k = int(rng.integers(1, len(traj.times) - 1))
        for t in (*rng.uniform(0.0, traj.duration, 6), traj.times[k], traj.duration - rng.uniform(1e-3, 0.03)):
            js = traj.sample(t)
            fk = robot.forward_kinematics(js.positions[0, 3:], js.positions[0, :3], traj.poses[js.segment[0]])
            if fk.converged and np.any(js.velocities[0] != 0):
                states.append(RobotState(fk.pose, js.positions[0], js.velocities[0], js.accelerations[0], traj,
                                         float(t)))
    return states


def tightened(limits, acceleration: float, jerk: float):
    """``limits`` with every acceleration limit times ``acceleration``, every jerk limit times ``jerk``."""
    out = {}
    for name, factor in (("max_acceleration", acceleration), ("max_jerk", jerk)):
        value = getattr(limits, name) * factor
        value.setflags(write=False)
        out[name] = value
    return dataclasses.replace(limits, **out)


def assert_same_stop(got, expected):
    assert (got is None) == (expected is None)
    if expected is None:
        return
    assert (got.success, got.message) == (expected.success, expected.message)
    for name in FIELDS:
        a, b = getattr(got, name), getattr(expected, name)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name


def _no_numpy(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the compiled form ran the numpy one")
    monkeypatch.setattr(stop, "_stop_along_numpy", refuse)
    monkeypatch.setattr(stop, "stop_duration", refuse)


@pytest.mark.parametrize("factors", [(1.0, 1.0), (1.0, 0.5), (0.002, 0.002)],
                         ids=["limits", "half the jerk: the D *= 1.5 loop", "no stop along"])
def test_the_stop_along_is_bitwise_its_numpy_form(planner, limits, moving, factors, monkeypatch):
    robot, lim = planner.robot, tightened(limits, *factors)
    # Poses 0.1 µm off: Newton moves them, and the stop's first pose is still the state's own.
    states = moving + [dataclasses.replace(s, pose=s.pose + 1e-7) for s in moving[::5]]
    with monkeypatch.context() as m:
        _no_numpy(m)
        compiled = [stop.stop_along(robot, s, lim, compiled=True) for s in states]
    expected = [stop._stop_along_numpy(robot, s, lim, compiled=True) for s in states]
    for got, ref in zip(compiled, expected):
        assert_same_stop(got, ref)
    first = [max(2.0 * float(np.max(np.abs(s.velocities) / lim.max_acceleration)), 0.02) for s in states]
    longer = sum(r is not None and r.times[-1] > d for r, d in zip(expected, first))
    none = sum(r is None for r in expected)
    if factors[0] < 0.01:
        assert none == len(states)                       # D passes 8 s: the caller stops by the quintic
    else:
        assert longer >= (3 if factors[1] == 1.0 else len(states) // 2) and none < len(states) // 3
        assert all(r.poses[0].tobytes() == s.pose.tobytes() for r, s in zip(expected, states) if r is not None)


def test_past_the_running_motion_s_end_the_stop_holds_its_last_waypoint(planner, limits, moving):
    """τ(D) = t0 + D / 2 beyond the running trajectory's end: the sampler's hold rule, in both forms."""
    late = 0
    for s in moving:
        got = stop.stop_along(planner.robot, s, limits, compiled=True)
        assert_same_stop(got, stop._stop_along_numpy(planner.robot, s, limits, compiled=True))
        if got is not None and s.running_t + got.times[-1] / 2 > s.running.duration:
            late += 1
            np.testing.assert_array_equal(got.positions[-1], s.running.positions[-1])
    assert late >= 3


@pytest.mark.parametrize("factor", [1.0, 0.002])
def test_the_smooth_stop_is_bitwise_the_numpy_one_without_a_running_motion(planner, limits, moving, factor,
                                                                             monkeypatch):
    """Without a running trajectory (and where the stop along fails) the quintic stop, numpy peaks in both."""
    robot, lim = planner.robot, tightened(limits, factor, factor)
    home = RobotState.at_rest(robot)
    rng = np.random.default_rng(4)
    states = [dataclasses.replace(s, running=None) for s in moving[::2]]
    for _ in range(120):                                  # from home: stops, refusals, ends that do not assemble
        v = np.r_[rng.uniform(-0.25, 0.25, 3), rng.uniform(-2.0, 2.0, 3)] * rng.uniform(0.0, 1.2)
        a = np.r_[rng.uniform(-1.0, 1.0, 3), rng.uniform(-10.0, 10.0, 3)] * rng.uniform(0.0, 1.1)
        states.append(RobotState(home.pose, home.joints, v, a))
    states += moving[1::8] if factor < 0.01 else []       # running, but no stop along: the quintic
    with monkeypatch.context() as m:
        m.setattr(stop, "stop_duration", lambda *a, **k: pytest.fail("the compiled form ran stop_duration"))
        compiled = [stop.smooth_stop(robot, s, lim, compiled=True) for s in states]
    messages = set()
    for s, got in zip(states, compiled):
        expected = stop.smooth_stop(robot, s, lim, compiled=False)
        assert_same_stop(got, expected)
        messages.add(expected.message.split(" in ")[0])
    if factor == 1.0:
        assert messages == {"stop", stop._NO_STOP, stop._NOT_ASSEMBLED}


def test_the_reference_peaks_are_numpy_s_segment_peaks():
    """One segment and joint, bit for bit: random, locked, a linear jerk (b5 = 0), no jerk, huge and NaN values."""
    rng = np.random.default_rng(9)
    rows = [np.r_[rng.uniform(0.01, 2.0), rng.standard_normal(6)] for _ in range(300)]
    rows += [np.r_[rng.uniform(0.01, 2.0), rng.standard_normal(4), 0.0, 0.0] for _ in range(100)]   # to rest
    rows += [(1.0, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0),        # b5 = 6 d - 3 V1 + A1 / 2 = 0: the jerk is linear
             (1.0, 0.0, 0.0, 0.0, 0.5, 1.5, 3.0),        # and a cubic jerk of a quartic's kind
             (0.5, 0.2, 0.0, 0.0, 0.2, 0.0, 0.0), (0.5, 0.2, -0.0, 0.0, 0.2, -0.0, 0.0),   # at rest
             (1e-3, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0), (7.0, 1e8, -1e8, 1e9, -1e8, 3.0, 0.0),
             (0.3, 0.0, np.nan, 0.0, 0.1, 0.0, 0.0), (0.3, 0.0, 1.0, np.inf, 0.1, 0.0, 0.0)]
    for T, p0, v0, a0, p1, v1, a1 in rows:
        with np.errstate(all="ignore"):
            expected = segment_peaks(np.array([0.0, T]), np.array([[p0], [p1]]), np.array([[v0], [v1]]),
                                     np.array([[a0], [a1]]))[:, 0, 0]
        got = np.array(sc.reference_peaks(T - 0.0, p0, v0, a0, p1, v1, a1))
        assert got.tobytes() == expected.tobytes(), (T, p0, v0, a0, p1, v1, a1)


def test_poses_by_fk_are_forward_kinematics_batch(planner, moving):
    """Every row from its own guess, bit for bit, with rows that do not converge (a far guess, NaN joints)."""
    robot, rng = planner.robot, np.random.default_rng(2)
    q = np.array([s.joints for s in moving])
    guess = np.array([s.pose for s in moving]) + rng.normal(0.0, 1e-3, (len(q), 3))
    guess[::7] += [0.3, -0.2, 2.5]
    q[5, 4] = np.nan
    poses, converged = sc.poses_by_fk(q, guess, kernel_geometry(robot))
    fk = robot.forward_kinematics_batch(q[:, 3:], q[:, :3], guess)
    assert 0 < (~converged).sum() < len(q) // 2
    np.testing.assert_array_equal(converged, fk.converged)
    assert poses.tobytes() == fk.poses.tobytes()


WARM = textwrap.dedent("""
    import numpy as np
    from prrr_planner.core.execution import stop, stop_compiled as sc
    from prrr_planner.core.execution.handover import continuation
    from prrr_planner.core.execution.timeline import Timeline
    from prrr_planner.core.execution.trajectory import JointTrajectory
    from prrr_planner.core.kinematics.robot import Robot
    from prrr_planner.core.motion import RobotState
    from prrr_planner.core.planner import RedundancyPlanner
    RedundancyPlanner.warm_up()
    kernels = (sc.stop_along_kernel, sc.stop_quintic_kernel, sc.poses_by_fk)
    before = [len(k.signatures) for k in kernels]
    robot = Robot.from_yaml(sys.argv[1])
    home = RobotState.at_rest(robot)
    q = home.joints + np.outer([0.0, 0.01, 0.02], np.ones(6))
    v = np.array([np.zeros(6), np.full(6, 0.02), np.zeros(6)])
    poses = np.tile(home.pose, (3, 1))
    running = JointTrajectory(np.array([0.0, 0.5, 1.0]), q, v, poses, accelerations=np.zeros((3, 6)))
    js = running.sample(0.5)
    state = RobotState(home.pose, js.positions[0], js.velocities[0], js.accelerations[0], running, 0.5)
    assert stop.smooth_stop(robot, state, robot.config.motion_limits, compiled=True).success
    assert stop.smooth_stop(robot, RobotState(home.pose, state.joints, state.velocities), robot.config.motion_limits,
                            compiled=True).success
    timeline = Timeline(home.joints)
    timeline.switch(10**9, running)
    assert continuation(robot, timeline, 10**9 + 2 * 10**8, 10**9 + 7 * 10**8, home.pose).poses is not None
    after = [len(k.signatures) for k in kernels]
    assert after == before, (before, after)
""")


def test_warm_up_compiles_the_signatures_the_stops_and_the_hand_over_use():
    """A fresh interpreter: after RedundancyPlanner.warm_up the real calls compile nothing more."""
    done = subprocess.run([sys.executable, "-c", "import sys\n" + WARM, str(ROBOT_YAML)], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
