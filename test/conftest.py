"""Shared fixtures: the shipped robot, seeded generators, small synthetic configs."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from prrr_planner.core.kinematics.robot import Robot

ROOT = Path(__file__).resolve().parent.parent
ROBOT_YAML = ROOT / "config" / "robot.yaml"

# DDS must stay on this machine in every test run (the default multicasts off it).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

# In CI the property tests replay a fixed sequence of examples, so a landing never hinges on luck;
# locally they explore new examples on every run.
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.from_yaml(ROBOT_YAML)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_feasible(robot: Robot, rng: np.random.Generator, n: int, *, min_dexterity: float = 0.0,
                    phi_range: float = 0.4):
    """``n`` random (pose, λ) pairs that are feasible with dexterity > ``min_dexterity``."""
    cfg = robot.config
    (x0, x1), (y0, y1) = cfg.workspace
    poses, lams = [], []
    while sum(len(p) for p in poses) < n:
        m = 4 * n
        p = np.column_stack([rng.uniform(x0, x1, m), rng.uniform(y0, y1, m),
                             rng.uniform(-phi_range, phi_range, m)])
        lam = rng.uniform(cfg.stroke_min, cfg.stroke_max, (m, 3))
        ok = robot.dexterity(p, lam) > min_dexterity
        poses.append(p[ok])
        lams.append(lam[ok])
    return np.concatenate(poses)[:n], np.concatenate(lams)[:n]


@pytest.fixture(scope="module")
def domain_id() -> int:
    """A distinct DDS domain per test run (scripts/test.sh sets one); the nodes started by a test inherit it."""
    value = os.environ.get("ROS_DOMAIN_ID") or str(int(time.time() * 1000) % 90 + 5)
    os.environ["ROS_DOMAIN_ID"] = value
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return int(value)
