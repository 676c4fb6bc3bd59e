"""Angles: the one way to wrap an angle (difference) into [-π, π]."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle):
    """``angle`` wrapped into [-π, π] (±π stay), rad; scalars or arrays of any shape: atan2(sin, cos) via exp(iθ).

    The compiled twin is :func:`prrr_planner.core.kinematics.compiled.wrap_angle` (the same values).
    """
    return np.angle(np.exp(1j * np.asarray(angle, dtype=np.float64)))
