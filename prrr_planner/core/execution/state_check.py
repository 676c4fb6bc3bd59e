"""Measured joint states as a plausibility check of the commanded motion, and rest from positions over time.

A planner plans from what it commanded (the :class:`~.timeline.Timeline` of the trajectories it sent),
never from a measurement alone: real joint states lag the command (a servo's time constant, the
broadcaster's cycle), carry noise and an offset at rest, and their velocity fields may read NaN (no
velocity state interface) or 0 (mock hardware, many drivers). So a reading agrees with the commanded
motion if its positions lie, per joint, within ``tolerance`` of the range the command swept from
``lag_ns`` before the reading's stamp to half of that after it — a first-order servo with a time
constant up to about half the lag stays inside that range while the joint moves, and a controller that
commands one cycle ahead (joint_trajectory_controller) and ticks early reads up to a cycle ahead. A
robot off every commanded motion is taken to be at rest only from its positions over time, never from a
velocity field alone (a nonzero finite velocity does prove motion).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .timeline import Timeline
from .timeline_compiled import swept_distance

LAG_SAMPLES = 7              # samples of the commanded motion over the lag window
REST_SPEED = 1e-9            # m/s, rad/s: a finite velocity above this proves the robot moves


@dataclass(frozen=True)
class JointReading:
    """A joint state the controller reported.

    Attributes
    ----------
    stamp_ns : the time it holds at, ns (the controller's clock).
    positions : (6,) in ``RobotConfig.joint_names`` order (m, rad).
    velocities : (6,) m/s, rad/s, or None where the message carries none or non-finite ones.
    pose : (3,) the last platform pose the controller reported, or None if it reports none.
    """

    stamp_ns: int
    positions: np.ndarray
    velocities: np.ndarray | None = None
    pose: np.ndarray | None = None

    def moving_by_velocity(self) -> bool:
        """Whether its velocity field proves motion (a zero or absent one proves nothing)."""
        return self.velocities is not None and bool(np.abs(self.velocities).max() > REST_SPEED)


@dataclass(frozen=True)
class StateCheck:
    """How far measured joint states may be from the commanded motion, and how rest is told.

    Attributes
    ----------
    tolerance : m, rad per joint: noise, an offset at rest, a servo's steady error.
    lag_ns : the joint states may trail the command by up to this long, and lead it by half of it, ns.
    rest_window_ns : a robot off the commanded motion is at rest if its readings over this long (at
        least three, spanning half of it) stay within ``tolerance`` of each other, ns.
    """

    tolerance: float = 1e-3
    lag_ns: int = 20_000_000
    rest_window_ns: int = 100_000_000

    def __post_init__(self):
        if not (self.tolerance > 0.0 and self.lag_ns >= 0 and self.rest_window_ns > 0):
            raise ValueError("StateCheck needs tolerance > 0, lag_ns >= 0 and rest_window_ns > 0")


@lru_cache(maxsize=8)
def _lag_offsets(lag_ns: int) -> np.ndarray:
    """(LAG_SAMPLES,) int64 offsets of the lag window's samples from a reading's stamp, ns (read-only)."""
    offsets = np.linspace(-lag_ns, lag_ns // 2, LAG_SAMPLES).astype(np.int64)
    offsets.flags.writeable = False
    return offsets


def deviation(timeline: Timeline, reading: JointReading, lag_ns: int) -> float:
    """Largest distance (m, rad) of ``reading``'s positions to the range its timeline swept in the lag window.

    The window runs from ``lag_ns`` before the reading's stamp to ``lag_ns / 2`` after it.
    """
    times = reading.stamp_ns + _lag_offsets(int(lag_ns))
    commanded = timeline.positions_many(times)
    if timeline.compiled:
        return float(swept_distance(commanded, np.ascontiguousarray(reading.positions, dtype=np.float64)))
    low, high = commanded.min(axis=0), commanded.max(axis=0)
    return float(np.max(np.maximum(low - reading.positions, reading.positions - high).clip(min=0.0)))


def rest_evidence(readings, check: StateCheck) -> str:
    """What the readings (oldest first) say of rest: '' at rest, else why not ('moving' or 'too few').

    At rest: the positions stay within ``tolerance`` over the rest window (at least three readings
    spanning half of it), and the newest does not prove motion by its velocity field.
    """
    if not readings:
        return "too few"
    if readings[-1].moving_by_velocity():
        return "moving"
    newest = readings[-1].stamp_ns
    recent = [r for r in readings if newest - r.stamp_ns <= check.rest_window_ns]
    positions = np.array([r.positions for r in recent])
    if np.any(positions.max(axis=0) - positions.min(axis=0) > check.tolerance):
        return "moving"
    if len(recent) < 3 or newest - recent[0].stamp_ns < check.rest_window_ns // 2:
        return "too few"
    return ""


def at_rest(readings, check: StateCheck) -> bool:
    """Whether the readings (oldest first) show a robot at rest (see :func:`rest_evidence`)."""
    return rest_evidence(readings, check) == ""
