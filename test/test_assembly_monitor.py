"""The platform followed by forward kinematics through one assembly, as the controller node follows its hardware."""

from __future__ import annotations

import numpy as np
from conftest import ROBOT_YAML
from independent import independent_dexterity, independent_fk

from prrr_planner.core.execution.assembly_monitor import CROSSED, FK_FAILED, AssemblyMonitor
from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.kinematics.robot import Robot

ROBOT = Robot.from_yaml(ROBOT_YAML)
HOME = RobotState.at_rest(ROBOT)


def straight(dx: float = 0.01, n: int = 6):
    """Joints (n, 6) and poses (n, 3) of a straight platform motion from home by ``dx`` m, every λ = 0."""
    poses = HOME.pose + np.outer(np.linspace(0.0, 1.0, n), [dx, 0.0, 0.0])
    theta = ROBOT.inverse_kinematics(poses, np.zeros(3)).theta
    return np.column_stack([np.zeros((n, 3)), theta]), poses


def elbow_flipped(joints, pose):
    """θ_1 of the other elbow of chain 1 at the same platform pose: the same pose, another working mode."""
    cfg = ROBOT.config
    p = ROBOT.platform_joints(pose)
    d = np.array([p.px[0, 0], p.py[0, 0]]) - (cfg.base_joints[0] + joints[0] * cfg.rail_directions[0])
    out = joints.copy()
    out[3] = 2 * np.arctan2(d[1], d[0]) - joints[3]
    return out


def test_it_follows_a_motion_on_its_assembly_with_the_lowest_dexterity_met():
    monitor = AssemblyMonitor(ROBOT, HOME.joints, HOME.pose)
    joints, _ = straight(n=21)
    want = independent_fk(ROBOT.config, joints, HOME.pose)
    dexterity = []
    for q, pose in zip(joints, want):
        f = monitor.follow(q)
        assert f.problem == ""
        np.testing.assert_allclose(f.pose, pose, atol=1e-9)
        dexterity.append(f.dexterity)
        assert abs(f.dexterity - independent_dexterity(ROBOT.config, pose, q)) < 1e-6
    assert monitor.min_dexterity == min(dexterity + [monitor.min_dexterity])
    monitor.reset_figures()
    assert monitor.min_dexterity == dexterity[-1]


def test_joints_that_do_not_close_the_linkage_hold_the_last_pose():
    monitor = AssemblyMonitor(ROBOT, HOME.joints, HOME.pose)
    far = HOME.joints + np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    far[0] = 3.0                                         # a rail position no link reaches the platform from
    f = monitor.follow(far)
    assert f.problem == FK_FAILED and np.isnan(f.dexterity)
    np.testing.assert_array_equal(f.pose, HOME.pose)
    np.testing.assert_array_equal(monitor.joints, HOME.joints)    # the next reading starts from the last good one
    assert monitor.follow(HOME.joints).problem == ""


def test_a_motion_through_a_singularity_into_another_assembly_is_reported():
    """A chain's elbow flipping over (det A changes sign on the way): reported once, at the reading that crossed."""
    monitor = AssemblyMonitor(ROBOT, HOME.joints, HOME.pose)
    flipped = elbow_flipped(HOME.joints, HOME.pose)
    problems = [monitor.follow(HOME.joints + s * (flipped - HOME.joints)).problem for s in np.linspace(0, 1, 201)]
    first = next(i for i, p in enumerate(problems) if p)
    assert problems[first] == CROSSED and 0 < first < 200, problems
