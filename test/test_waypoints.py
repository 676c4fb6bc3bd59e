"""The waypoints' joints (execution/waypoints.py): the compiled twin against the numpy reference, bitwise.

Every outcome of the kernel: positions, an unreachable waypoint, a start that does not match, a joint
outside its limits, and θ that needs unwrapping (np.unwrap's steps, in the kernel).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, random_feasible

from prrr_planner.core import jit
from prrr_planner.core.execution import waypoints_compiled
from prrr_planner.core.execution.waypoints import _unwrap_from, waypoint_positions
from prrr_planner.core.kinematics.robot import Robot

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba not installed")


def line(robot, rng, n=40):
    """A short straight line of feasible poses at one λ: (poses (n, 3), λ (n, 3)), and its start joints."""
    pose, lam = random_feasible(robot, rng, 1, min_dexterity=0.3)
    poses = pose + np.linspace(0.0, 1.0, n)[:, None] * np.array([0.01, -0.005, 0.02])
    lams = np.broadcast_to(lam, (n, 3)).copy()
    theta = robot.ik_from_state(robot.state(poses[:1], lams[:1])).theta[0]
    return poses, lams, np.r_[lam[0], theta]


def both(robot, poses, lams, start):
    return [waypoint_positions(robot, poses, lams, start, compiled) for compiled in (True, False)]


def test_the_positions_are_the_numpy_reference_bit_for_bit(robot):
    rng = np.random.default_rng(5)
    for _ in range(20):
        poses, lams, start = line(robot, rng)
        (fast, why_fast), (ref, why_ref) = both(robot, poses, lams, start)
        assert why_fast == why_ref == "", (why_fast, why_ref)
        assert fast.tobytes() == ref.tobytes()
        assert fast[0].tobytes() == start.tobytes()           # the robot's own state, exactly


def test_an_unreachable_waypoint_and_a_start_elsewhere_read_the_same(robot):
    poses, lams, start = line(robot, np.random.default_rng(6))
    far = poses.copy()
    far[17] = [5.0, 5.0, 0.0]
    (a, why_a), (b, why_b) = both(robot, far, lams, start)
    assert a is None and b is None and why_a == why_b and why_a.startswith("waypoint 17 at (5.000, 5.000)")
    moved = start + np.r_[0.0, 0.0, 0.0, 1e-3, 0.0, 0.0]
    (a, why_a), (b, why_b) = both(robot, poses, lams, moved)
    assert a is None and b is None and why_a == why_b and "off by 0.001" in why_a


def test_the_unwrap_is_numpys_bit_for_bit():
    """θ rows with steps across ±π, of exactly ±π (np.unwrap's ambiguous boundary) and of whole turns."""
    rng = np.random.default_rng(9)
    pi = np.pi
    for n in (1, 2, 5, 60):
        for _ in range(200):
            steps = rng.choice([0.0, pi, -pi, 2 * pi, -2 * pi, 3 * pi, 1e-12, -1e-12], size=(n, 3))
            theta = np.cumsum(rng.normal(0.0, 0.8, (n, 3)) * rng.integers(0, 2, (n, 3)) + steps, axis=0)
            theta[rng.random((n, 3)) < 0.1] = pi                 # also rows exactly at the boundary
            start = rng.uniform(-8.0, 8.0, 3) * rng.integers(0, 2, 3)
            out = np.empty((n, 3))
            waypoints_compiled.unwrap_into(theta, start, out)
            assert out.tobytes() == _unwrap_from(theta, start).tobytes(), (theta, start)


def test_theta_that_needs_unwrapping_reads_the_same(robot):
    """A start a whole turn away: θ continues from it (np.unwrap), past the revolute limit of ±2π here."""
    poses, lams, start = line(robot, np.random.default_rng(7))
    turned = start + np.r_[0.0, 0.0, 0.0, 0.0, 2 * np.pi, 0.0]
    (a, why_a), (b, why_b) = both(robot, poses, lams, turned)
    if why_a:                                                # θ_2 + 2π beyond +2π
        assert a is None and b is None and why_a == why_b and "would leave its limits" in why_a
    else:
        assert a.tobytes() == b.tobytes() and np.allclose(a[:, 4], np.unwrap(a[:, 4]))
        assert abs(a[1, 4] - turned[4]) < 0.1


def test_a_joint_outside_narrow_limits_reads_the_same(tmp_path):
    text = ROBOT_YAML.read_text()
    narrow = tmp_path / "robot.yaml"
    narrow.write_text(text.replace("revolute_limits: [-6.283185307179586, 6.283185307179586]",
                                   "revolute_limits: [-0.5, 0.5]"))
    robot = Robot.from_yaml(narrow)
    rng = np.random.default_rng(8)
    seen = 0
    for _ in range(30):
        poses, lams, start = line(robot, rng)
        (a, why_a), (b, why_b) = both(robot, poses, lams, start)
        assert why_a == why_b and (a is None) == (b is None)
        seen += "would leave its limits" in why_a
    assert seen > 0
