"""Time-optimal timing of a joint path under velocity, acceleration and jerk limits (issue 16).

The path is given as waypoints q_i (N, 6) at strictly increasing path parameters s_i; its geometry
is the natural C2 cubic spline q(s) through them, so at every waypoint q'(s_i) and q''(s_i) are
known. A timing s(t) gives the joints ``v = q' ṡ`` and ``a = q' s̈ + q'' ṡ²``. With ``x = ṡ²`` and
``u = s̈`` constant on each segment (x linear in s, the discretisation of TOPP-RA, Pham & Pham 2018),
the velocity limits cap x, the acceleration limits bound u by intervals linear in x, and the fastest
timing is the classical reachability sweep: a backward pass computes the largest x_i from which the
robot can still stop at the end, a forward pass from rest takes the largest u that stays there.

The message to the joint_trajectory_controller carries positions, velocities and accelerations,
so the controller interpolates each segment with the quintic through both ends (C2: the
acceleration is continuous). At a waypoint the path acceleration s̈ is the time-weighted mean of
the two adjacent segments' u (0 at both ends: the robot is at rest there, accelerations too). The
quintics then differ a little from the constant-u profile; :func:`segment_peaks` finds the exact
peaks of |v|, |a| and |jerk| of every quintic (continuous time, not only at 1 kHz), and every
segment beyond a limit is slowed down (its waypoints' x capped below what the sweep gave) and the
sweep rerun, a few rounds. With jerk limits, :mod:`.timing_jerk` first lowers the swept x so that
the path acceleration changes at a bounded rate (and starts and stops at the path jerk), and a
segment beyond a jerk limit tightens that bound locally. If rounds run out, the whole timing is
stretched uniformly, which scales the quintics exactly (v / k, a / k², jerk / k³), so the result is
always within every limit.

This module is the numpy reference; :mod:`.timing_compiled` is its numba twin (same steps, scalar
loops) that :func:`time_optimal` runs by default when numba is available.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline

from ..kinematics.limits import JointLimits
from .timing_jerk import jerk_smoothed, jerk_speed_caps, rest_caps, third_derivatives
from .timing_result import END_POINTS, MAX_ROUNDS, SLOW_DOWN, SWEEP_MARGIN, UNBOUNDED, WIDTH, Timing


def path_parameter(q: np.ndarray) -> np.ndarray:
    """Cumulative chord length of the joint path (N,), the default s (m and rad counted alike)."""
    s = np.zeros(len(q))
    np.cumsum(np.sqrt((np.diff(q, axis=0) ** 2).sum(axis=1)), out=s[1:])
    return s


def path_speed_limit(s: np.ndarray, cartesian_steps: np.ndarray, cartesian_speed: float) -> np.ndarray:
    """Per-segment largest ṡ (N-1,) that keeps the platform within ``cartesian_speed``.

    ``cartesian_steps`` (N-1,) is the platform's length of every segment, (x, y, L·φ) in m; a
    segment where the platform stands still (only the actuators move) has no such limit (inf).
    """
    steps = np.asarray(cartesian_steps, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.where(steps > 0, cartesian_speed * np.diff(s) / np.where(steps > 0, steps, 1.0), np.inf)


def spline_derivatives(s: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q'(s_i) and q''(s_i), (N, 6) each, of the natural cubic spline through the waypoints."""
    if len(s) == 2:
        d1 = np.repeat((q[1:] - q[:1]) / (s[1] - s[0]), 2, axis=0)
        return d1, np.zeros_like(q)
    spline = CubicSpline(s, q, axis=0, bc_type="natural")
    return spline(s, 1), spline(s, 2)


def stage_rows(ds, d1, d2, amax) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The acceleration limits of every segment as intervals of u linear in x_i: u ∈ [-w - κ x_i, w - κ x_i].

    Segment i is checked at both of its ends (TOPP-RA's interpolation scheme): at s_i with (u, x_i)
    and at s_{i+1} with (u, x_{i+1} = x_i + 2 Δs u), so every waypoint's acceleration is within the
    limits for both adjacent segments' u, and for any mean of them. Returns w, κ (N-1, 12) (w = inf
    where a row does not bound u) and the cap (N-1,) on x_i from rows whose q' is 0 (|q''| x <= a_max).
    """
    two = 2.0 * ds[:, None]
    g1 = np.hstack([d1[:-1], d1[1:] + two * d2[1:]])
    g2 = np.hstack([d2[:-1], d2[1:]])
    top = np.tile(amax, 2)
    moving = g1 != 0
    safe = np.where(moving, g1, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(moving, top / np.abs(safe), np.inf)
        kappa = np.where(moving & np.isfinite(w), g2 / safe, 0.0)
        still = np.where(~moving & (g2 != 0), top / np.abs(g2), np.inf).min(axis=1)
    return w, kappa, still


def stage_caps(w, kappa, still) -> np.ndarray:
    """Largest x_i (N-1,) for which some u satisfies every row of its segment (the pairwise intersections)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.abs(kappa[:, :, None] - kappa[:, None, :])
        pair = np.where(gap > 0, (w[:, :, None] + w[:, None, :]) / gap, np.inf)
        pair = np.where(np.isnan(pair), np.inf, pair).min(axis=(1, 2))
    return np.minimum(still, pair)


def speed_caps(d1, vmax, segment_speed) -> np.ndarray:
    """Largest x = ṡ² at every waypoint (N,) from the velocity limits and the per-segment path speed."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.min(np.where(d1 != 0, (vmax / np.abs(d1)) ** 2, np.inf), axis=1)
    speed = np.minimum(np.r_[np.inf, segment_speed], np.r_[segment_speed, np.inf])
    return np.minimum(cap, speed ** 2)


def sweep(ds, w, kappa, cap) -> np.ndarray:
    """Backward then forward pass: the fastest x (N,) within ``cap``, at rest at both ends.

    ``cap`` (N,) bounds x at the waypoints (speed caps, stage caps, slow-downs); ``w``, ``kappa`` are
    :func:`stage_rows`. Backward: K_i is the largest x_i from which some admissible u reaches
    [0, K_{i+1}]. Forward from rest: the largest admissible u that stays within K_{i+1}.
    """
    n = len(cap)
    K = np.zeros(n)
    bounded = np.isfinite(w)
    for i in range(n - 2, -1, -1):
        two = 2.0 * ds[i]
        best = cap[i]
        dec = 1.0 - two * kappa[i]             # reach x_{i+1} <= K_{i+1} with the rows' lowest u
        ok = bounded[i] & (dec > 0)
        if ok.any():
            best = min(best, np.min((K[i + 1] + two * w[i][ok]) / dec[ok]))
        acc = two * kappa[i] - 1.0             # keep x_{i+1} >= 0 within the rows' highest u
        ok = bounded[i] & (acc > 0)
        if ok.any():
            best = min(best, np.min(two * w[i][ok] / acc[ok]))
        K[i] = max(best, 0.0)
    x = np.zeros(n)
    for i in range(n - 1):
        two = 2.0 * ds[i]
        hi = (K[i + 1] - x[i]) / two
        if bounded[i].any():
            hi = min(hi, np.min(w[i][bounded[i]] - kappa[i][bounded[i]] * x[i]))
        x[i + 1] = min(max(x[i] + two * hi, 0.0), K[i + 1])
    return x


def sweep_times(ds, x, rest: float = 2.0) -> np.ndarray:
    """Waypoint times (N,) of the swept x: Δt = 2 Δs / (ṡ_i + ṡ_{i+1}) (u constant on a segment).

    A segment with one end at rest takes ``rest`` Δs / ṡ instead: 2 at constant s̈, 3 for a start at
    constant path jerk (s = J t³ / 6, ṡ = J t² / 2, so t = 3 s / ṡ).
    """
    sd = np.sqrt(x)
    factor = np.where((sd[:-1] == 0) | (sd[1:] == 0), rest, 2.0)
    return np.r_[0.0, np.cumsum(factor * ds / (sd[:-1] + sd[1:]))]


def time_spline(times, q) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (N, 6) at the waypoints of the C4 quintic spline through (t_i, q_i).

    At rest at both ends (v = a = 0). The swept profile's u jumps between segments; a quintic per
    segment whose end accelerations came from those jumps would overshoot inside the segment, while
    the quintic spline (each segment a quintic, so exactly what JTC interpolates) spreads them.
    """
    if len(times) == 2:
        return np.zeros_like(q), np.zeros_like(q)
    zero = np.zeros(q.shape[1])
    spline = make_interp_spline(times, q, k=5, bc_type=([(1, zero), (2, zero)], [(1, zero), (2, zero)]), axis=0)
    vel, acc = spline(times, 1), spline(times, 2)
    vel[[0, -1]] = acc[[0, -1]] = 0.0
    still = np.all(q == q[0], axis=0)          # a locked joint stays exactly put (scipy leaves rounding)
    vel[:, still] = acc[:, still] = 0.0
    return vel, acc


def quintic_coefficients(T, p0, v0, a0, p1, v1, a1) -> tuple[np.ndarray, ...]:
    """b3, b4, b5 of P(τ) = p0 + V0 τ + A0 τ²/2 + b3 τ³ + b4 τ⁴ + b5 τ⁵ on τ = t / T ∈ [0, 1].

    V = v T and A = a T² are the scaled end derivatives; the arrays broadcast (segments, joints).
    """
    V0, V1, A0, A1 = v0 * T, v1 * T, a0 * T * T, a1 * T * T
    d = p1 - p0
    b3 = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 0.5 * (3.0 * A0 - A1)
    b4 = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 0.5 * (3.0 * A0 - 2.0 * A1)
    b5 = 6.0 * d - 3.0 * V0 - 3.0 * V1 + 0.5 * (A1 - A0)
    return V0, A0, b3, b4, b5


def _quadratic_roots(a, b, c) -> tuple[np.ndarray, np.ndarray]:
    """Real roots of a τ² + b τ + c in (0, 1), else NaN (two arrays)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4.0 * a * c
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        lin = np.where(b != 0, -c / np.where(b != 0, b, 1.0), np.nan)
        r1 = np.where(a != 0, (-b - sq) / (2.0 * a), lin)
        r2 = np.where(a != 0, (-b + sq) / (2.0 * a), np.nan)
    inside = lambda r: np.where((r > 0) & (r < 1), r, np.nan)  # noqa: E731
    return inside(np.minimum(r1, r2)), inside(np.maximum(r1, r2))


def segment_peaks(times, q, vel, acc) -> np.ndarray:
    """Exact peaks (3, N-1, 6) of |v|, |a| and |jerk| of the quintic on every segment and joint.

    |jerk| peaks at an end or at the vertex of the jerk parabola; |a| at an end or a root of the
    jerk; |v| at an end or a root of the acceleration, found by bisection on each interval where the
    acceleration (a cubic) is monotonic.
    """
    T = np.diff(times)[:, None]
    V0, A0, b3, b4, b5 = quintic_coefficients(T, q[:-1], vel[:-1], acc[:-1], q[1:], vel[1:], acc[1:])
    d1 = lambda t: V0 + t * (A0 + t * (3 * b3 + t * (4 * b4 + t * 5 * b5)))  # noqa: E731
    d2 = lambda t: A0 + t * (6 * b3 + t * (12 * b4 + t * 20 * b5))  # noqa: E731
    d3 = lambda t: 6 * b3 + t * (24 * b4 + t * 60 * b5)  # noqa: E731
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(b5 != 0, -b4 / (5.0 * np.where(b5 != 0, b5, 1.0)), np.nan)
    vertex = np.where((vertex > 0) & (vertex < 1), vertex, np.nan)
    jerk = np.fmax(np.fmax(np.abs(d3(0.0)), np.abs(d3(1.0))), np.abs(d3(vertex)))
    r1, r2 = _quadratic_roots(60 * b5, 24 * b4, 6 * b3)
    acc_peak = np.fmax(np.fmax(np.abs(d2(0.0)), np.abs(d2(1.0))), np.fmax(np.abs(d2(r1)), np.abs(d2(r2))))
    vel_peak = np.fmax(np.abs(d1(0.0)), np.abs(d1(1.0)))
    knots = [np.zeros_like(b5), np.nan_to_num(r1, nan=0.0), np.nan_to_num(r2, nan=0.0), np.ones_like(b5)]
    knots[2] = np.where(np.isnan(r2), knots[1], knots[2])
    for lo, hi in zip(knots[:-1], knots[1:]):
        flo = d2(lo)
        sign_change = (flo * d2(hi) < 0) & (hi > lo)
        lo, hi = lo.copy(), hi.copy()
        for _ in range(40):                    # 2^-40 of a segment: the |v| error is O(jerk τ²), nil
            mid = 0.5 * (lo + hi)
            fm = d2(mid)
            left = fm * flo > 0
            lo, flo, hi = np.where(left, mid, lo), np.where(left, fm, flo), np.where(left, hi, mid)
        vel_peak = np.where(sign_change, np.fmax(vel_peak, np.abs(d1(0.5 * (lo + hi)))), vel_peak)
    return np.stack([vel_peak / T, acc_peak / T ** 2, jerk / T ** 3])


def _slow_down(ratio, x, cap, jscale, width: int, jerky: bool) -> bool:
    """Lower the caps around every segment beyond a limit; whether any was.

    ``ratio`` (3, N-1) are the segments' peaks over the limits (v, a, jerk). Lowering x at the two
    waypoints of a segment alone would make u = Δx / (2 Δs) jump at them (Δs is small), which
    overshoots the next quintics; so x is scaled by a smooth (cosine) dip ``width`` segments wide on
    each side, down to the factor the violation needs at its centre. With jerk limits (``jerky``) a
    segment beyond its jerk limit mostly tightens the jerk bound ``jscale`` (N,) of :func:`jerk_smoothed`
    by the same kind of dip (lowering x alone would make a new change of s̈ there); x then dips by
    ``SLOW_DOWN`` only, for the jerk terms that s̈ does not change (q''' ṡ³). The pieces of the path's
    first and last segment (split by the ``END_POINTS`` inserted there) are the exception: the motion
    starts and stops at rest there, where the jerk bound barely reaches (:func:`~.timing_jerk.rest_caps`
    caps x), so their x dips by the jerk's own need, as without jerk limits (a dip of ``SLOW_DOWN``
    alone takes their jerk down by about 1.5 % a round).
    """
    over = (ratio > 1.0).any(axis=0)
    if not over.any():
        return False
    with np.errstate(divide="ignore"):
        jerk_need = ratio[2] ** (-2.0 / 3.0)
        if jerky:
            jerk_need[END_POINTS + 1:len(jerk_need) - END_POINTS - 1] = 1.0
        need = np.min(np.stack([ratio[0] ** -2.0, ratio[1] ** -1.0, jerk_need]), axis=0)
        jneed = np.where(jerky & (ratio[2] > 1.0), SLOW_DOWN / ratio[2], 1.0)
    need = np.minimum(np.minimum(need, 1.0) * SLOW_DOWN, 1.0)
    n = len(x)
    factor, jfactor = np.ones(n), np.ones(n)
    offsets = np.arange(-width, width + 2)
    dip = 0.5 * (1.0 + np.cos(np.pi * np.clip(np.abs(offsets - 0.5) - 0.5, 0, None) / (width + 0.5)))
    for i in np.flatnonzero(over):
        k = i + offsets
        ok = (k >= 0) & (k < n)
        factor[k[ok]] = np.minimum(factor[k[ok]], 1.0 - (1.0 - need[i]) * dip[ok])
        jfactor[k[ok]] = np.minimum(jfactor[k[ok]], 1.0 - (1.0 - jneed[i]) * dip[ok])
    np.minimum(cap, factor * x, out=cap, where=factor < 1.0)
    jscale *= jfactor
    return True


def _limit_arrays(limits: JointLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.asarray(limits.max_velocity, np.float64), np.asarray(limits.max_acceleration, np.float64),
            np.asarray(limits.max_jerk, np.float64))


def _validated(q, s, max_path_speed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = np.ascontiguousarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 6 or len(q) < 2:
        raise ValueError(f"the joint path must be (N >= 2, 6) waypoints; got shape {q.shape}")
    s = path_parameter(q) if s is None else np.ascontiguousarray(s, dtype=np.float64)
    if s.shape != (len(q),) or not (np.isfinite(q).all() and np.isfinite(s).all()):
        raise ValueError(f"the path parameter must be (N,) = ({len(q)},) finite values, with finite waypoints")
    rising = np.diff(s) > 0
    if not rising.all():
        i = int(np.argmax(~rising))
        raise ValueError(f"the path parameter must increase strictly; waypoints {i} and {i + 1} do not "
                         "(drop repeated waypoints)")
    if max_path_speed is None:
        return q, s, np.full(len(q) - 1, np.inf)
    speed = np.full(len(q) - 1, np.inf) if max_path_speed is None else np.broadcast_to(
        np.asarray(max_path_speed, dtype=np.float64), (len(q) - 1,)).copy()
    if not np.all(speed > 0):
        raise ValueError("the path speed limit must be > 0 on every segment (inf: none)")
    return q, s, speed


def _time_optimal_numpy(q, s, speed, vmax, amax, jmax) -> Timing:
    ds = np.diff(s)
    d1, d2 = spline_derivatives(s, q)
    w, kappa, still = stage_rows(ds, d1, d2, amax * SWEEP_MARGIN)
    cap = speed_caps(d1, vmax * SWEEP_MARGIN, speed)
    cap[:-1] = np.minimum(cap[:-1], stage_caps(w, kappa, still))
    jerky = bool(np.isfinite(jmax).any())
    d3 = third_derivatives(ds, d2)
    if jerky:
        cap = np.minimum(np.minimum(cap, jerk_speed_caps(d3, jmax)), rest_caps(s, d1, jmax * SWEEP_MARGIN))
    jscale = np.ones(len(s))
    top = np.stack([vmax, amax, jmax])[:, None, :]
    rounds = 0
    while True:
        x = sweep(ds, w, kappa, cap)
        if jerky:
            x = jerk_smoothed(ds, x, d1, d2, d3, jmax * SWEEP_MARGIN, w, kappa, jscale)
        times = sweep_times(ds, x, 3.0 if jerky else 2.0)
        if not np.all(np.isfinite(times)) or not np.all(np.diff(times) > 0):
            raise ValueError(UNBOUNDED)
        vel, acc = time_spline(times, q)
        peaks = segment_peaks(times, q, vel, acc)
        ratio = np.max(peaks / top, axis=2)
        if rounds == MAX_ROUNDS or not _slow_down(ratio, x, cap, jscale, WIDTH, jerky):
            break
        rounds += 1
    return stretched(times, vel, acc, x, peaks, rounds, vmax, amax, jmax)


def stretched(times, vel, acc, x, peaks, rounds, vmax, amax, jmax) -> Timing:
    """The :class:`Timing`, stretched uniformly by the least factor that brings every peak within its limit."""
    top = np.stack([vmax, amax, jmax])[:, None, :]
    ratio = np.max(peaks / top, axis=(1, 2))
    k = max(1.0, float(ratio[0]), float(np.sqrt(ratio[1])), float(np.cbrt(ratio[2])))
    if k > 1.0:
        k *= 1.0 + 1e-12                  # the stretched peaks land at or below the limits, not on them by rounding
    scale = np.array([1.0 / k, 1.0 / k ** 2, 1.0 / k ** 3])[:, None]
    return Timing(times * k, vel / k, acc / k ** 2, np.sqrt(x) / k, peaks.max(axis=1) * scale, rounds, k)


def refined_ends(s, q, d2, count: int = END_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, q, source) with ``count`` points inserted in the first and the last segment, on the spline.

    They sit at 3^-count .. 1/3 of the segment from its outer end. The natural cubic spline through
    the refined points is the same curve (it is still cubic per piece, C2 and natural), so the
    geometry is unchanged. ``d2`` (N, 6) are the spline's q''(s_i) (:func:`spline_derivatives`).
    """
    n = len(s)
    frac = 3.0 ** -np.arange(count, 0, -1.0)
    t = np.r_[frac, 1.0 - frac[::-1]]
    seg = np.r_[np.zeros(count, int), np.full(count, n - 2)]
    h = (s[seg + 1] - s[seg])[:, None]
    tt = t[:, None]
    # the cubic of segment i in terms of its end values and second derivatives
    new_q = (q[seg] + tt * (q[seg + 1] - q[seg])           # exact for a joint that stands still
             + h ** 2 / 6.0 * (((1 - tt) ** 3 - (1 - tt)) * d2[seg] + (tt ** 3 - tt) * d2[seg + 1]))
    new_s = s[seg] + t * h[:, 0]
    src = np.r_[0, np.full(count, -1), np.arange(1, n - 1), np.full(count, -1), n - 1]
    all_s = np.r_[s[0], new_s[:count], s[1:-1], new_s[count:], s[-1]]
    all_q = np.vstack([q[:1], new_q[:count], q[1:-1], new_q[count:], q[-1:]])
    return all_s, np.ascontiguousarray(all_q), src


def rest_to_rest(q, s, speed, vmax, amax, jmax) -> Timing:
    """Two waypoints: the shortest single quintic from rest to rest (the minimum-jerk profile).

    Its peaks are 15/8 d / T, 10/√3 d / T² and 60 d / T³ for a step d, so T is the largest of
    what each limit and the path speed need (the sweep has no interior waypoint to accelerate at).
    """
    d = np.abs(q[1] - q[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.stack([1.875 * d / vmax, np.sqrt(10.0 / np.sqrt(3.0) * d / amax), np.cbrt(60.0 * d / jmax)])
    T = max(float(np.nanmax(need)), 1.875 * (s[1] - s[0]) / float(speed[0]))
    if not (np.isfinite(T) and T > 0):
        raise ValueError(UNBOUNDED)
    times = np.array([0.0, T])
    zero = np.zeros_like(q)
    x = np.zeros(2)
    peaks = segment_peaks(times, q, zero, zero)
    return stretched(times, zero, zero, x, peaks, 0, vmax, amax, jmax)


def time_optimal(q, limits: JointLimits, *, s=None, max_path_speed=None, compiled: bool | None = None) -> Timing:
    """The fastest timing of the joint path ``q`` within ``limits``, at rest at both ends.

    Parameters
    ----------
    q : (N, 6) waypoints, λ_1..3 in m and θ_1..3 in rad (``RobotConfig.joint_names`` order), N >= 2.
    limits : the joints' limits (:func:`~prrr_planner.core.kinematics.limits.parse_joint_limits`).
    s : (N,) strictly increasing path parameter of the waypoints; default :func:`path_parameter`.
    max_path_speed : largest ṡ, scalar or per segment (N-1,), in s-units per second; None or inf for
        none. :func:`path_speed_limit` turns a Cartesian speed into it.
    compiled : run the numba twin (default: when numba is available) or this numpy reference.

    Returns
    -------
    Timing whose quintic interpolation (JTC's rule for positions + velocities + accelerations) stays
    within every velocity, acceleration and jerk limit of ``limits`` over continuous time.

    Raises
    ------
    ValueError
        for a malformed path or an unbounded timing (a moving joint without any limit).
    """
    q, s, speed = _validated(q, s, max_path_speed)
    vmax, amax, jmax = _limit_arrays(limits)
    if len(q) == 2:
        return dataclasses.replace(rest_to_rest(q, s, speed, vmax, amax, jmax), positions=q, source=np.arange(2))
    from .. import jit
    if jit.use_compiled(True if compiled is None else compiled):
        from . import timing_compiled
        return timing_compiled.time_optimal_compiled(q, s, speed, vmax, amax, jmax)
    s, q, source = refined_ends(s, q, spline_derivatives(s, q)[1])
    speed = np.r_[np.repeat(speed[0], END_POINTS), speed, np.repeat(speed[-1], END_POINTS)]
    return dataclasses.replace(_time_optimal_numpy(q, s, speed, vmax, amax, jmax), positions=q, source=source)


def warm_up() -> None:
    """Compile (first start) or load from the cache the timing kernels, with inputs of the real types."""
    from ..kinematics.limits import JOINT_NAMES, parse_joint_limits
    from . import timed_motion_compiled, timing_quintic_compiled
    entry = {"max_velocity": 1.0, "max_acceleration": 1.0, "max_jerk": 10.0}
    limits = parse_joint_limits(dict.fromkeys(JOINT_NAMES, entry))
    q = np.outer(np.linspace(0.0, 0.05, 5), np.ones(6))
    for path in (q, q[:2]):
        timing = time_optimal(path, limits, compiled=True)
        timing_quintic_compiled.peak_maxima(timing.times, timing.positions, timing.velocities, timing.accelerations)
    lims = _limit_arrays(limits)
    poses = np.column_stack([np.linspace(0.0, 0.05, 5), np.zeros(5), np.zeros(5)])
    timed_motion_compiled.timed_motion(poses, q, 2, 0.1, lims, lims, 0.1, 0.9)
