"""Hardware under a joint_trajectory_controller, like ros2_control's mock components, on an explicit clock.

Three models of the joint under a position command:

- ``ideal``: the joint is at the last commanded position when read (mock_components' GenericSystem
  mirrors commands to states); its velocity reads the velocity command if one was written, else the
  difference quotient over the read interval (GenericSystem's ``calculate_dynamics``);
- ``lag``: a first-order servo, ẋ = (u - x) / τ towards the held command u, integrated exactly; the
  velocity reads ẋ;
- ``mock``: positions as ``ideal``, velocity state always 0 (GenericSystem without
  ``calculate_dynamics``, and many drivers).

State interfaces are position [+ velocity]. Without a velocity interface a reading has no velocities,
and :meth:`Hardware.joint_states` publishes NaN velocities (and efforts), as joint_state_broadcaster
does for missing interfaces. Optional Gaussian noise on the readings (never on the joint itself) comes
from a ``numpy.random.Generator`` passed in. :class:`ControlLoop` runs the controller manager's cycle
(read -> update -> write) so that the controller and the hardware step together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODELS = ("ideal", "lag", "mock")


@dataclass(frozen=True)
class HardwareConfig:
    """A hardware model.

    Attributes
    ----------
    model : 'ideal', 'lag' or 'mock'.
    time_constant : τ of the ``lag`` servo, s (> 0 for 'lag').
    state_interfaces : ('position',) or ('position', 'velocity').
    position_noise, velocity_noise : standard deviations of the reading's noise (joint units, per s).
    """

    model: str = "ideal"
    time_constant: float = 0.0
    state_interfaces: tuple[str, ...] = ("position", "velocity")
    position_noise: float = 0.0
    velocity_noise: float = 0.0

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"hardware model must be one of {MODELS}, not {self.model!r}")
        if self.model == "lag" and not self.time_constant > 0.0:
            raise ValueError("a 'lag' hardware needs time_constant > 0")
        if self.state_interfaces not in (("position",), ("position", "velocity")):
            raise ValueError("state_interfaces must be ('position',) or ('position', 'velocity')")

    @property
    def has_velocity(self) -> bool:
        return "velocity" in self.state_interfaces


@dataclass(frozen=True, eq=False)
class StateReading:
    """The state interfaces at one read: (n,) positions, (n,) velocities or None without the interface.

    The arrays are read-only: readings at rest share them (:meth:`Hardware.read`).
    """

    time_ns: int
    positions: np.ndarray
    velocities: np.ndarray | None
    accelerations: None = None


@dataclass(frozen=True, eq=False)
class JointStates:
    """A ``sensor_msgs/JointState`` as joint_state_broadcaster publishes it: NaN for a missing interface."""

    stamp_ns: int
    name: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True, eq=False)
class CommandInterfaces:
    """The hardware's position command interfaces (n,), as a controller reads them on activation."""

    positions: np.ndarray


class Hardware:
    """One hardware model: :meth:`write` commands, :meth:`read` the state interfaces at a time.

    ``positions`` and ``velocities`` are the joint's true state (what a perfect sensor would read).
    At rest a reading is computed once: after a read that left the joint where it was (and, for
    ``lag``, at the command), the next read under a command bit for bit the same gives the same
    state, so only its time changes (:meth:`_still`).
    """

    def __init__(self, config: HardwareConfig, names, initial_positions, start_ns: int,
                 rng: np.random.Generator | None = None):
        if (config.position_noise > 0.0 or config.velocity_noise > 0.0) and rng is None:
            raise ValueError("noise needs a numpy.random.Generator")
        self.config = config
        self.names = tuple(names)
        self.positions = np.array(initial_positions, dtype=float)
        self.velocities = np.zeros_like(self.positions)
        self._time_ns = int(start_ns)
        self._target = self.positions.copy()
        self._velocity_command: np.ndarray | None = None
        self._rng = rng
        self._lag, self._mock, self._has_velocity = config.model == "lag", config.model == "mock", config.has_velocity
        self._noisy = config.position_noise > 0.0 or config.velocity_noise > 0.0
        self._settled: tuple | None = None      # the command's bits under which the joint rests, if it does
        self.last_reading: StateReading | None = None

    def write(self, command) -> None:
        """Take a command (``positions``, optional ``velocities``; None keeps the last command)."""
        if command is None or command.positions is None:
            return
        self._target = np.array(command.positions, dtype=float)
        v = getattr(command, "velocities", None)
        self._velocity_command = None if v is None else np.array(v, dtype=float)

    def read(self, now_ns: int) -> StateReading:
        """Advance the joint to ``now_ns`` under the held command and read the state interfaces."""
        now_ns = int(now_ns)
        dt = (now_ns - self._time_ns) / 1e9
        self._time_ns = now_ns
        if self._settled is not None and self._settled == self._command_bits():
            last = self.last_reading                 # at rest: the same state, read at another time
            self.last_reading = StateReading(now_ns, last.positions, last.velocities)
            return self.last_reading
        previous = self.positions
        if self._lag:
            tau = self.config.time_constant
            if dt > 0.0:
                self.positions = self._target + (self.positions - self._target) * np.exp(-dt / tau)
            self.velocities = (self._target - self.positions) / tau
        else:
            self.positions = self._target.copy()
            if self._velocity_command is not None:
                self.velocities = self._velocity_command.copy()
            elif dt > 0.0:
                self.velocities = (self.positions - previous) / dt
        positions = self.positions.copy()
        velocities = None
        if self._has_velocity:
            velocities = np.zeros_like(positions) if self._mock else self.velocities.copy()
        if self._noisy:
            cfg = self.config
            if cfg.position_noise > 0.0:
                positions = positions + self._rng.normal(0.0, cfg.position_noise, positions.shape)
            if velocities is not None and cfg.velocity_noise > 0.0:
                velocities = velocities + self._rng.normal(0.0, cfg.velocity_noise, velocities.shape)
        positions.flags.writeable = False
        if velocities is not None:
            velocities.flags.writeable = False
        self._settled = self._command_bits() if self._still(previous, dt) else None
        self.last_reading = StateReading(now_ns, positions, velocities)
        return self.last_reading

    def _command_bits(self) -> tuple:
        v = self._velocity_command
        return self._target.tobytes(), None if v is None else v.tobytes()

    def _still(self, previous: np.ndarray, dt: float) -> bool:
        """Whether every later read under the same command gives this one's state (no noise drawn).

        ``ideal``/``mock``: the joint did not move and its velocity was read now (the velocity command,
        or the difference quotient, 0 or NaN whatever dt > 0). ``lag``: it did not move over dt > 0 and
        sits at the command u, so ``u + (x - u) e^{-dt/τ}`` stays x for any dt and ẋ stays the same.
        """
        if self._noisy or previous.tobytes() != self.positions.tobytes():
            return False
        if self._lag:
            return dt > 0.0 and bool(np.all(self.positions == self._target))
        return self._velocity_command is not None or dt > 0.0

    def command_interfaces(self) -> CommandInterfaces:
        """The position command interfaces' values: the last command, at start the initial positions.

        As mock_components initialise their command interfaces to the initial state, so that a JTC
        activated on them holds those (``set_last_command_interface_value_as_state_on_activation``),
        not a noisy reading.
        """
        return CommandInterfaces(self._target.copy())

    def joint_states(self) -> JointStates:
        """joint_state_broadcaster's message from the last reading (NaN velocities without the interface)."""
        r = self.last_reading
        nan = np.full(len(self.names), np.nan)
        velocity = nan.copy() if r.velocities is None else r.velocities.copy()
        return JointStates(r.time_ns, self.names, r.positions.copy(), velocity, nan)


@dataclass(frozen=True, eq=False)
class LoopRecord:
    """What a :class:`ControlLoop` run saw, one row per cycle.

    Attributes
    ----------
    times_ns : (m,) cycle times, ns.
    positions, velocities : (m, n) the joint's true state read at each cycle (before the update).
    commands : (m, n) position commands written at each cycle (the held one where none was written).
    """

    times_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    commands: np.ndarray


@dataclass(frozen=True, eq=False)
class Cycle:
    """One controller manager cycle: the messages' validations (in order), the reading and the command."""

    validations: tuple
    reading: StateReading
    command: object


class ControlLoop:
    """The controller manager's cycle at a fixed period: read -> controller.update -> write.

    ``controller`` is a :class:`~.jtc.JointTrajectoryController` (activated here at ``start_ns``);
    messages are delivered to its ``receive`` at their receipt times, before the cycle at or after them.
    """

    def __init__(self, controller, hardware: Hardware, start_ns: int, period_ns: int | None = None):
        self.controller, self.hardware = controller, hardware
        self.period_ns = int(period_ns if period_ns is not None else controller.update_period_ns)
        self.time_ns = int(start_ns)
        controller.activate(self.time_ns, hardware.read(self.time_ns), hardware.command_interfaces())

    def cycle(self, now_ns: int, messages=()) -> Cycle:
        """One cycle at ``now_ns``: ``receive`` each message, then read, update, write.

        ``messages`` are (receipt time ns, message[, prepared[, validation]]), as ``controller.receive`` takes them.
        Receipt times are the controller's clock when each message reached it (at or before ``now_ns``);
        the cycle time need not be a multiple of the period (a node ticking on a real clock).
        """
        receive = self.controller.receive
        validations = tuple(receive(item[1], int(item[0]), *item[2:]) for item in messages) if messages else ()
        self.time_ns = int(now_ns)
        reading = self.hardware.read(self.time_ns)
        command = self.controller.update(self.time_ns, reading)
        self.hardware.write(command)
        return Cycle(validations, reading, command)

    def run(self, end_ns: int, messages=()) -> LoopRecord:
        """Cycle from the next period up to ``end_ns``; ``messages`` are (receipt time ns, message) pairs.

        Returns the record of the cycles run; the validations of the messages are in
        ``controller.log`` (refusals) and returned by ``receive``.
        """
        pending = sorted(messages, key=lambda m: m[0])
        times, pos, vel, cmd = [], [], [], []
        while self.time_ns + self.period_ns <= end_ns:
            now = self.time_ns + self.period_ns
            due = []
            while pending and pending[0][0] <= now:
                due.append(pending.pop(0))
            command = self.cycle(now, due).command
            times.append(self.time_ns)
            pos.append(self.hardware.positions.copy())
            vel.append(self.hardware.velocities.copy())
            cmd.append(np.array(command.positions, dtype=float))
        n = len(self.hardware.names)
        pos, vel, cmd = (np.array(rows) if rows else np.zeros((0, n)) for rows in (pos, vel, cmd))
        return LoopRecord(np.array(times, dtype=np.int64), pos, vel, cmd)
