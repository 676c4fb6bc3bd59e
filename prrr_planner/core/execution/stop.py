"""A smooth stop: from a moving robot's state to rest, within the joints' limits.

A robot that is moving when a new path takes over first comes to rest, then reconfigures and runs the
path (each timed from rest, see :mod:`~prrr_planner.core.execution.timing`). The stop is one quintic in
joint space from the state (q₀, v₀, a₀) to rest at q₁ = q₀ + v₀ D / 2 + a₀ D² / 12 (about where a steady
deceleration over D would end), the shortest D that keeps every joint within its velocity, acceleration
and jerk limits. It continues the running motion's position, velocity and acceleration, so the
controller's quintic (or any interpolation) starts without a step; over a few millimetres it leaves the
running path along its tangent, and the motion check verifies it like the rest of the motion.

With numba (``compiled`` True or None) both stops are one compiled call each (:mod:`.stop_compiled`),
bitwise the numpy forms below: the stop along the running motion with the compiled peaks, the quintic
stop with the numpy ones, as here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import jit
from ..kinematics.limits import JointLimits
from ..kinematics.robot import Robot
from .limit_check import peak_ratios

_BISECTIONS = 24
_NO_STOP = "no stop within the joint limits (is the robot faster than its own velocity limit?)"
_NOT_ASSEMBLED = "the robot cannot come to rest smoothly: the stop's end does not assemble"


@dataclass(frozen=True)
class Stop:
    """Result of :func:`smooth_stop`.

    Attributes
    ----------
    times : (n,) 0 .. the stop's duration D, s (n = 2 for the quintic stop).
    positions, velocities, accelerations : (n, 6) at the waypoints (zeros at the end), m and rad.
    poses : (n, 3) platform poses at the waypoints (x, y [m], φ [rad]).
    success : a stop within the limits exists and its end assembles.
    message : why not, or a summary.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    poses: np.ndarray
    success: bool
    message: str


def _ratio(D: float, q0, v0, a0, limits: JointLimits) -> float:
    q1 = q0 + 0.5 * v0 * D + a0 * (D * D / 12.0)
    zero = np.zeros_like(q0)
    return float(peak_ratios(np.array([0.0, D]), np.vstack([q0, q1]), np.vstack([v0, zero]), np.vstack([a0, zero]),
                             limits, compiled=False).max())


def stop_duration(q0, v0, a0, limits: JointLimits) -> float:
    """The shortest D (s) whose stop quintic stays within ``limits`` (to 2⁻²⁴ of D)."""
    amax = limits.max_acceleration
    hi = max(1e-3, float(np.max(2.0 * np.abs(v0) / amax)), float(np.max(np.sqrt(np.abs(a0) * 6.0 / amax))))
    while _ratio(hi, q0, v0, a0, limits) > 1.0:
        hi *= 2.0
        if hi > 60.0:
            raise ValueError(_NO_STOP)
    lo = 0.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _ratio(mid, q0, v0, a0, limits) > 1.0:
            lo = mid
        else:
            hi = mid
    return hi


STOP_STEP = 0.01        # s between the waypoints of a stop along the running motion


def _scaled(trajectory, t0: float, D: float, times: np.ndarray) -> tuple[np.ndarray, ...]:
    """q(τ(t)) and its first two time derivatives: τ' = 1 - 3u² + 2u³, u = t / D, from ``t0`` on ``trajectory``.

    τ'' = -(6u - 6u²) / D vanishes at both ends, so the acceleration is continuous where the stop begins
    and the robot is at rest (v = a = 0) where it ends, at τ(D) = t0 + D / 2.
    """
    u = times / D
    tau = t0 + times - D * (u ** 3 - 0.5 * u ** 4)
    d1 = 1.0 - 3.0 * u ** 2 + 2.0 * u ** 3
    d2 = -(6.0 * u - 6.0 * u ** 2) / D
    js = trajectory.sample(tau)
    qd1, qd2 = js.velocities, js.accelerations
    return js.positions, qd1 * d1[:, None], qd2 * (d1 ** 2)[:, None] + qd1 * d2[:, None]


def _along(trajectory, t0: float, D: float) -> tuple[np.ndarray, ...]:
    n = max(int(np.ceil(D / STOP_STEP)), 2)
    times = np.linspace(0.0, D, n + 1)
    q, v, a = _scaled(trajectory, t0, D, times)
    v[-1], a[-1] = 0.0, 0.0
    return times, q, v, a


def _along_ratio(trajectory, t0, D, limits: JointLimits, compiled: bool | None) -> float:
    return float(peak_ratios(*_along(trajectory, t0, D), limits, compiled=compiled).max())


def stop_along(robot: Robot, start, limits: JointLimits, compiled: bool | None = False) -> Stop | None:
    """Stop on the running motion's own path (time-scaled), or None if no D up to 8 s keeps the limits.

    The velocity never exceeds the running motion's (τ' <= 1), so a robot moving at its limits can stop.
    ``compiled``: the whole stop by :func:`.stop_compiled.stop_along_kernel` (a running quintic spline),
    else the numpy form below with the peaks of the compiled twin (bitwise the kernel's); False: numpy.
    """
    if jit.use_compiled(compiled):
        traj = start.running
        if traj.velocities is not None and traj.accelerations is not None and len(traj.times) >= 2:
            from ..kinematics.geometry import kernel_geometry
            from . import stop_compiled as sc
            f = _kernel_array
            outcome, D, times, q, v, a, poses = sc.stop_along_kernel(
                f(traj.times), f(traj.positions), f(traj.velocities), f(traj.accelerations),
                float(start.running_t), f(start.joints), f(start.velocities), f(start.accelerations),
                f(start.pose), f(limits.max_velocity), f(limits.max_acceleration), f(limits.max_jerk), STOP_STEP,
                kernel_geometry(robot))
            if outcome == sc.OK:
                return Stop(times, q, v, a, poses, True, f"stop along the running motion in {D * 1e3:.0f} ms")
            if outcome == sc.NONE:
                return None
    return _stop_along_numpy(robot, start, limits, compiled)


def _kernel_array(x) -> np.ndarray:
    """``x`` as the kernels were compiled for: C-contiguous, writable float64 (a read-only one is copied)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def _stop_along_numpy(robot: Robot, start, limits: JointLimits, compiled: bool | None) -> Stop | None:
    """:func:`stop_along` in numpy; ``compiled`` chooses the peaks only (``limit_check.peak_ratios``)."""
    traj, t0 = start.running, float(start.running_t)
    D = max(2.0 * float(np.max(np.abs(start.velocities) / limits.max_acceleration)), 0.02)
    while _along_ratio(traj, t0, D, limits, compiled) > 1.0:
        D *= 1.5
        if D > 8.0:
            return None
    times, q, v, a = _along(traj, t0, D)
    q[0], v[0], a[0] = start.joints, start.velocities, start.accelerations   # the state itself, exactly
    # Poses by FK, each from the start pose: the stop moves the platform millimetres, on one assembly.
    fk = robot.forward_kinematics_batch(q[:, 3:], q[:, :3], np.broadcast_to(start.pose, (len(q), 3)))
    if not fk.converged.all():
        return None
    poses = fk.poses.copy()
    poses[0] = start.pose
    return Stop(times, q, v, a, poses, True, f"stop along the running motion in {D * 1e3:.0f} ms")


def smooth_stop(robot: Robot, start, limits: JointLimits, compiled: bool | None = False) -> Stop:
    """Bring ``start`` (a moving :class:`~prrr_planner.core.motion.RobotState`) to rest within ``limits``.

    Along the running motion when ``start.running`` is known (:func:`stop_along`), else by one quintic.
    ``compiled``: the compiled kernels (True, or None when numba is available) or numpy (False).
    """
    if getattr(start, "running", None) is not None and getattr(start.running, "accelerations", None) is not None:
        along = stop_along(robot, start, limits, compiled)
        if along is not None:
            return along
    q0 = np.asarray(start.joints, dtype=np.float64)
    v0 = np.asarray(start.velocities, dtype=np.float64)
    a0 = np.asarray(getattr(start, "accelerations", np.zeros(6)), dtype=np.float64)
    pose0 = np.asarray(start.pose, dtype=np.float64)
    if jit.use_compiled(compiled):
        return _quintic_stop_compiled(robot, limits, q0, v0, a0, pose0)
    try:
        D = stop_duration(q0, v0, a0, limits)
    except ValueError as exc:
        return _failed(str(exc))
    q1 = q0 + 0.5 * v0 * D + a0 * (D * D / 12.0)
    fk = robot.forward_kinematics(q1[3:], q1[:3], start.pose)
    if not fk.converged:
        return _failed(_NOT_ASSEMBLED)
    return _quintic_stop(D, q0, v0, a0, q1, pose0, fk.pose)


def _failed(message: str) -> Stop:
    nan = np.full((2, 6), np.nan)
    return Stop(np.zeros(2), nan, nan, nan, np.full((2, 3), np.nan), False, message)


def _quintic_stop(D: float, q0, v0, a0, q1, pose0, pose1) -> Stop:
    """The quintic stop over D (s) from (q₀, v₀, a₀) at ``pose0`` to rest at q₁, ``pose1``."""
    zero = np.zeros(6)
    return Stop(np.array([0.0, D]), np.vstack([q0, q1]), np.vstack([v0, zero]), np.vstack([a0, zero]),
                np.vstack([pose0, pose1]), True,
                f"stop in {D * 1e3:.0f} ms over {np.abs(q1 - q0).max() * 1e3:.2f} mm/mrad")


def _quintic_stop_compiled(robot: Robot, limits: JointLimits, q0, v0, a0, pose0) -> Stop:
    """The quintic stop of :func:`smooth_stop` by :func:`.stop_compiled.stop_quintic_kernel` (bitwise numpy's)."""
    from ..kinematics.geometry import kernel_geometry
    from . import stop_compiled as sc
    f = _kernel_array
    outcome, D, q1, pose1 = sc.stop_quintic_kernel(f(q0), f(v0), f(a0), f(pose0), f(limits.max_velocity),
                                                   f(limits.max_acceleration), f(limits.max_jerk), _BISECTIONS,
                                                   kernel_geometry(robot))
    if outcome == sc.NONE:
        return _failed(_NO_STOP)
    if outcome == sc.NOT_ASSEMBLED:
        return _failed(_NOT_ASSEMBLED)
    return _quintic_stop(D, q0, v0, a0, q1, pose0, pose1)
