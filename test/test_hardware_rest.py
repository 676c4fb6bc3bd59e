"""The hardware model's read at rest (computed once, then only its time changes) against the full read.

The reference is the same model that never settles: both take the same writes and reads, and after
every read the reading and the joint's true state must be bit for bit the same.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from prrr_planner.core.execution.hardware import Hardware, HardwareConfig

MS = 1_000_000
T0 = 30_000 * MS
NAMES = ("a", "b", "c")


class FullRead(Hardware):
    """The reference: every read computed in full."""

    def _still(self, previous, dt):
        return False


class Counted(Hardware):
    """The model, counting its reads at rest."""

    rests = 0

    def read(self, now_ns):
        settled = self._settled is not None and self._settled == self._command_bits()
        self.rests += settled
        return super().read(now_ns)


def bits(a):
    return None if a is None else (a.shape, a.tobytes())


def compare(config: HardwareConfig, steps, seed=5, initial=(0.1, -0.2, 0.3)) -> int:
    """``steps``: ('write', positions, velocities or None) or ('read', t ns); returns the rests taken."""
    pair = [cls(config, NAMES, initial, T0, np.random.default_rng(seed)) for cls in (Counted, FullRead)]
    for k, step in enumerate(steps):
        seen = []
        for hw in pair:
            if step[0] == "write":
                hw.write(SimpleNamespace(positions=np.array(step[1], float),
                                         velocities=None if step[2] is None else np.array(step[2], float)))
                continue
            r = hw.read(step[1])
            seen.append((r.time_ns, bits(r.positions), bits(r.velocities), bits(hw.positions), bits(hw.velocities),
                         hw.joint_states().position.tobytes(), hw.joint_states().velocity.tobytes()))
        assert not seen or seen[0] == seen[1], f"step {k}: {step}"
    return pair[0].rests


def cycles(targets, times, velocities=None):
    """A write of each target (again and again: new objects, the same bits) before each read."""
    out = []
    for target, t in zip(targets, times):
        out += [("write", target, velocities), ("read", t)]
    return out


HOLD = [0.1, -0.2, 0.3]
TIMES = [T0 + k * 10 * MS for k in range(1, 61)]


@pytest.mark.parametrize("model", ["ideal", "lag", "mock"])
@pytest.mark.parametrize("state", [("position",), ("position", "velocity")])
@pytest.mark.parametrize("velocity_command", [None, [0.0, 0.0, 0.0]])
def test_a_move_then_rest_is_the_full_read_and_rests(model, state, velocity_command):
    config = HardwareConfig(model, 0.005 if model == "lag" else 0.0, state)
    targets = [HOLD] * 5 + [[0.1 + 1e-3 * k, -0.2, 0.3] for k in range(10)] + [[0.11, -0.2, 0.3]] * 45
    assert compare(config, cycles(targets, TIMES, velocity_command)) > 20


@pytest.mark.parametrize("model", ["ideal", "lag", "mock"])
def test_odd_times_and_values_are_the_full_read(model):
    """Reads at the same time, back in time, and commands of NaN, inf and signed zeros."""
    config = HardwareConfig(model, 0.005 if model == "lag" else 0.0)
    times = [T0 + 10 * MS, T0 + 20 * MS, T0 + 20 * MS, T0 + 15 * MS, T0 + 30 * MS, T0 + 40 * MS, T0 + 40 * MS]
    for odd in ([0.0, -0.0, 0.3], [-0.0, 0.0, 0.3], [np.nan, -0.2, 0.3], [np.inf, -0.2, 0.3], [-np.inf, 1.0, 0.0]):
        steps = cycles([odd] * 7, times) + cycles([HOLD] * 7, [t + 100 * MS for t in times])
        steps += [("read", T0 + 200 * MS), ("read", T0 + 150 * MS), ("read", T0 + 210 * MS)]   # no writes between
        with np.errstate(invalid="ignore"):           # inf - inf in the difference quotient
            compare(config, steps)
    # lag to 0 shrinks geometrically down to the subnormals before it sits at the command
    long = [T0 + k * 10 * MS for k in range(1, 601)]
    assert compare(config, cycles([[0.0, -0.0, 0.3]] * 600, long)) > 100


@pytest.mark.parametrize("model", ["ideal", "mock"])
def test_a_read_at_the_same_time_right_after_a_move_is_not_rest(model):
    """A read at dt = 0 keeps the velocity of the move: the joint did not move since, its velocity is not read."""
    moved = [0.2, -0.2, 0.3]
    steps = cycles([moved, moved, moved, moved], [T0 + 10 * MS, T0 + 10 * MS, T0 + 20 * MS, T0 + 30 * MS])
    assert compare(HardwareConfig(model), steps) == 1


def test_a_lagging_joint_still_over_a_nanosecond_but_off_the_command_is_not_rest():
    """Close to the command, u + (x - u) e^{-dt/τ} rounds back to x over 1 ns, not over 10 ms."""
    config = HardwareConfig("lag", 0.005)
    times = [T0 + k * 10 * MS for k in range(1, 15)]
    steps = cycles([[0.11, -0.2, 0.3]] * 14, times)
    steps += cycles([[0.11, -0.2, 0.3]] * 3, [times[-1] + 1, times[-1] + 10 * MS, times[-1] + 20 * MS])
    compare(config, steps)


@pytest.mark.parametrize("command", [[0.0, -0.2, 0.3], [-0.0, -0.2, 0.3]])
def test_a_lagging_joint_at_minus_zero_read_without_time_passing_is_not_rest(command):
    """At -0 under a ±0 command, a read at dt <= 0 leaves it there, but u + (-0 - u) e^{-dt/τ} is +0 over dt > 0."""
    config = HardwareConfig("lag", 0.005)
    steps = [("write", command, None), ("read", T0), ("read", T0 - MS)] + cycles([command] * 5, TIMES[:5])
    assert compare(config, steps, initial=(-0.0, -0.2, 0.3)) == 3


def test_a_velocity_command_that_changes_alone_ends_the_rest():
    config = HardwareConfig("ideal")
    steps = cycles([HOLD] * 10, TIMES[:10], [0.0, 0.0, 0.0]) + cycles([HOLD] * 10, TIMES[10:20], [0.5, 0.0, 0.0])
    assert compare(config, steps) > 10


def test_noisy_readings_never_rest():
    config = HardwareConfig("ideal", position_noise=1e-6, velocity_noise=1e-6)
    assert compare(config, cycles([HOLD] * 30, TIMES[:30])) == 0


def test_readings_are_read_only():
    hw = Hardware(HardwareConfig("ideal"), NAMES, HOLD, T0)
    for t in TIMES[:3]:
        r = hw.read(t)
        with pytest.raises(ValueError):
            r.positions[0] = 1.0
        with pytest.raises(ValueError):
            r.velocities[0] = 1.0
