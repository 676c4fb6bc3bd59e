"""numba twin of :mod:`.timing`: the same steps as scalar loops, one compiled call per timing.

Each kernel mirrors the numpy function of the same name (``spline_derivatives``, ``stage_rows``,
``sweep``, ``_slow_down``, ``refined_ends``; the quintic spline in time and its exact peaks are in
:mod:`.timing_quintic_compiled`, the jerk kernels in :mod:`.timing_jerk_compiled`); the tests compare them (to
rounding: the spline solves differ from scipy's in the order of operations). Without numba
:mod:`..jit` returns the plain functions, which still run (slowly) in Python.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from .timing_jerk import JERK_SHARE
from .timing_jerk_compiled import jerk_smoothed, jerk_speed_caps, rest_caps, third_derivatives
from .timing_quintic_compiled import segment_peaks, time_spline
from .timing_result import END_POINTS, MAX_ROUNDS, SLOW_DOWN, SWEEP_MARGIN, UNBOUNDED, WIDTH, Timing


@jit(inline=True)
def _solve_tridiagonal(sub, diag, sup, rhs):
    """Thomas algorithm in place on rhs (n, m) for m right-hand sides; diag is overwritten."""
    n = len(diag)
    for i in range(1, n):
        w = sub[i] / diag[i - 1]
        diag[i] -= w * sup[i - 1]
        for j in range(rhs.shape[1]):
            rhs[i, j] -= w * rhs[i - 1, j]
    for j in range(rhs.shape[1]):
        rhs[n - 1, j] /= diag[n - 1]
    for i in range(n - 2, -1, -1):
        for j in range(rhs.shape[1]):
            rhs[i, j] = (rhs[i, j] - sup[i] * rhs[i + 1, j]) / diag[i]


@jit
def spline_derivatives(s, q):
    """q'(s_i), q''(s_i) (N, 6) of the natural cubic spline (second derivatives M by Thomas)."""
    n, m = q.shape
    h = s[1:] - s[:-1]
    d1 = np.zeros((n, m))
    M = np.zeros((n, m))
    if n > 2:
        sub = np.empty(n - 2)
        diag = np.empty(n - 2)
        sup = np.empty(n - 2)
        rhs = np.empty((n - 2, m))
        for i in range(1, n - 1):
            sub[i - 1] = h[i - 1]
            diag[i - 1] = 2.0 * (h[i - 1] + h[i])
            sup[i - 1] = h[i]
            for j in range(m):
                rhs[i - 1, j] = 6.0 * ((q[i + 1, j] - q[i, j]) / h[i] - (q[i, j] - q[i - 1, j]) / h[i - 1])
        _solve_tridiagonal(sub, diag, sup, rhs)
        M[1:-1] = rhs
    for i in range(n - 1):
        for j in range(m):
            d1[i, j] = (q[i + 1, j] - q[i, j]) / h[i] - h[i] * (2.0 * M[i, j] + M[i + 1, j]) / 6.0
    for j in range(m):
        d1[n - 1, j] = (q[n - 1, j] - q[n - 2, j]) / h[n - 2] + h[n - 2] * (M[n - 2, j] + 2.0 * M[n - 1, j]) / 6.0
    return d1, M


@jit
def stage_rows(ds, d1, d2, amax):
    """w, κ (N-1, 12) and the still-row cap (N-1,) of every segment, as timing.stage_rows."""
    n, m = d1.shape
    w = np.full((n - 1, 2 * m), np.inf)
    kappa = np.zeros((n - 1, 2 * m))
    still = np.full(n - 1, np.inf)
    for i in range(n - 1):
        for r in range(2 * m):
            j = r % m
            if r < m:
                g1, g2 = d1[i, j], d2[i, j]
            else:
                g1, g2 = d1[i + 1, j] + 2.0 * ds[i] * d2[i + 1, j], d2[i + 1, j]
            if g1 != 0.0:
                w[i, r] = amax[j] / abs(g1)
                if np.isfinite(w[i, r]):
                    kappa[i, r] = g2 / g1
            elif g2 != 0.0:
                still[i] = min(still[i], amax[j] / abs(g2))
    return w, kappa, still


@jit
def stage_caps(w, kappa, still):
    """Largest x_i per segment from the pairwise intersections of its rows, as timing.stage_caps."""
    n, rows = w.shape
    out = still.copy()
    for i in range(n):
        for a in range(rows):
            if not np.isfinite(w[i, a]):
                continue                              # a row that bounds nothing (a locked joint)
            for b in range(a + 1, rows):
                gap = abs(kappa[i, a] - kappa[i, b])
                if gap > 0.0:
                    v = (w[i, a] + w[i, b]) / gap
                    if v < out[i]:
                        out[i] = v
    return out


@jit
def speed_caps(d1, vmax, segment_speed):
    n, m = d1.shape
    cap = np.full(n, np.inf)
    for i in range(n):
        for j in range(m):
            if d1[i, j] != 0.0:
                cap[i] = min(cap[i], (vmax[j] / abs(d1[i, j])) ** 2)
        if i > 0:
            cap[i] = min(cap[i], segment_speed[i - 1] ** 2)
        if i < n - 1:
            cap[i] = min(cap[i], segment_speed[i] ** 2)
    return cap


@jit
def sweep(ds, w, kappa, cap):
    """Backward then forward pass, as timing.sweep."""
    n = len(cap)
    rows = w.shape[1]
    K = np.zeros(n)
    for i in range(n - 2, -1, -1):
        two = 2.0 * ds[i]
        best = cap[i]
        for r in range(rows):
            if np.isfinite(w[i, r]):
                dec = 1.0 - two * kappa[i, r]
                if dec > 0.0:
                    best = min(best, (K[i + 1] + two * w[i, r]) / dec)
                acc = two * kappa[i, r] - 1.0
                if acc > 0.0:
                    best = min(best, two * w[i, r] / acc)
        K[i] = max(best, 0.0)
    x = np.zeros(n)
    for i in range(n - 1):
        two = 2.0 * ds[i]
        hi = (K[i + 1] - x[i]) / two
        for r in range(rows):
            if np.isfinite(w[i, r]):
                hi = min(hi, w[i, r] - kappa[i, r] * x[i])
        x[i + 1] = min(max(x[i] + two * hi, 0.0), K[i + 1])
    return x


@jit
def sweep_times(ds, x, rest):
    """Waypoint times (N,), as timing.sweep_times."""
    n = len(x)
    t = np.zeros(n)
    for i in range(n - 1):
        a, b = np.sqrt(x[i]), np.sqrt(x[i + 1])
        if a == 0.0 or b == 0.0:
            t[i + 1] = t[i] + rest * ds[i] / (a + b)
        else:
            t[i + 1] = t[i] + 2.0 * ds[i] / (a + b)
    return t


@jit
def _slow_down(ratio, x, cap, jscale, width, slow, jerky):
    """Cosine dips of the caps (or of the jerk bound) around the segments beyond a limit, as timing._slow_down."""
    n = len(x)
    factor = np.ones(n)
    jfactor = np.ones(n)
    anyover = False
    for i in range(n - 1):
        rv, ra, rj = ratio[0, i], ratio[1, i], ratio[2, i]
        if rv <= 1.0 and ra <= 1.0 and rj <= 1.0:
            continue
        anyover = True
        need = 1.0
        if rv > 1.0:
            need = min(need, rv ** -2.0)
        if ra > 1.0:
            need = min(need, 1.0 / ra)
        jneed = 1.0
        if rj > 1.0:
            if jerky:
                jneed = slow / rj
            if not jerky or i <= END_POINTS or i >= n - 2 - END_POINTS:
                need = min(need, rj ** (-2.0 / 3.0))
        need = min(need * slow, 1.0)
        for off in range(-width, width + 2):
            k = i + off
            if 0 <= k < n:
                dist = max(abs(off - 0.5) - 0.5, 0.0)
                dip = 0.5 * (1.0 + np.cos(np.pi * dist / (width + 0.5)))
                factor[k] = min(factor[k], 1.0 - (1.0 - need) * dip)
                if jneed < 1.0:
                    jfactor[k] = min(jfactor[k], 1.0 - (1.0 - jneed) * dip)
    for k in range(n):
        if factor[k] < 1.0:
            cap[k] = min(cap[k], factor[k] * x[k])
        jscale[k] *= jfactor[k]
    return anyover


@jit
def _ratios(peaks, vmax, amax, jmax):
    n = peaks.shape[1]
    out = np.zeros((3, n))
    for i in range(n):
        for j in range(peaks.shape[2]):
            out[0, i] = max(out[0, i], peaks[0, i, j] / vmax[j])
            out[1, i] = max(out[1, i], peaks[1, i, j] / amax[j])
            out[2, i] = max(out[2, i], peaks[2, i, j] / jmax[j])
    return out


@jit
def refined_ends(s, q, d2, count):
    """(s, q, source) with ``count`` points inserted on the spline in the first and the last segment, as timing."""
    n, m = q.shape
    out_s = np.empty(n + 2 * count)
    out_q = np.empty((n + 2 * count, m))
    src = np.empty(n + 2 * count, np.int64)
    out_s[0], out_q[0], src[0] = s[0], q[0], 0
    k = 1
    for side in range(2):
        seg = 0 if side == 0 else n - 2
        if side == 1:
            for i in range(1, n - 1):
                out_s[k], out_q[k], src[k] = s[i], q[i], i
                k += 1
        h = s[seg + 1] - s[seg]
        for e in range(count):
            t = 3.0 ** -(count - e) if side == 0 else 1.0 - 3.0 ** -(e + 1)
            a, b = (1.0 - t) ** 3 - (1.0 - t), t ** 3 - t
            out_s[k] = s[seg] + t * h
            for j in range(m):
                out_q[k, j] = (q[seg, j] + t * (q[seg + 1, j] - q[seg, j])
                               + h * h / 6.0 * (a * d2[seg, j] + b * d2[seg + 1, j]))
            src[k] = -1
            k += 1
    out_s[k], out_q[k], src[k] = s[n - 1], q[n - 1], n - 1
    return out_s, out_q, src


@jit(nogil=True)
def timing_kernel(q, s, speed, vmax, amax, jmax, margin, width, slow, max_rounds, jerk_share):
    """The timing loop of timing._time_optimal_numpy: times, v, a, x, peaks, rounds (-1: unbounded)."""
    ds = s[1:] - s[:-1]
    d1, d2 = spline_derivatives(s, q)
    w, kappa, still = stage_rows(ds, d1, d2, amax * margin)
    cap = speed_caps(d1, vmax * margin, speed)
    cap[:-1] = np.minimum(cap[:-1], stage_caps(w, kappa, still))
    jerky = np.isfinite(jmax).any()
    d3 = third_derivatives(ds, d2)
    if jerky:
        cap = np.minimum(cap, jerk_speed_caps(d3, jmax, jerk_share))
        cap = np.minimum(cap, rest_caps(s, d1, jmax * margin, 1.0))
    jscale = np.ones(len(s))
    rounds = 0
    while True:
        x = sweep(ds, w, kappa, cap)
        if jerky:
            x = jerk_smoothed(ds, x, d1, d2, d3, jmax * margin, w, kappa, jscale)
        times = sweep_times(ds, x, 3.0 if jerky else 2.0)
        for i in range(len(times) - 1):
            if not (times[i + 1] > times[i]) or not np.isfinite(times[i + 1]):
                return times, d1, d2, x, np.zeros((3, 1, 1)), -1
        vel, acc = time_spline(times, q)
        peaks = segment_peaks(times, q, vel, acc)
        ratio = _ratios(peaks, vmax, amax, jmax)
        if rounds == max_rounds or not _slow_down(ratio, x, cap, jscale, width, slow, jerky):
            return times, vel, acc, x, peaks, rounds
        rounds += 1


@jit(nogil=True)
def refined_timing(q, s, speed, vmax, amax, jmax, margin, width, slow, max_rounds, jerk_share, count):
    """refine_ends + timing_kernel + the stretch of timing.stretched in one call; k = 0 for unbounded."""
    d2 = spline_derivatives(s, q)[1]
    s2, q2, src = refined_ends(s, q, d2, count)
    sp = np.empty(len(s2) - 1)
    sp[:count] = speed[0]
    sp[count:count + len(speed)] = speed
    sp[count + len(speed):] = speed[-1]
    times, vel, acc, x, peaks, rounds = timing_kernel(q2, s2, sp, vmax, amax, jmax, margin, width, slow,
                                                      max_rounds, jerk_share)
    top = np.zeros((3, 6))
    if rounds < 0:
        return q2, src, times, vel, acc, x, top, rounds, 0.0
    k = 1.0
    for j in range(peaks.shape[2]):
        for i in range(peaks.shape[1]):
            for r in range(3):
                top[r, j] = max(top[r, j], peaks[r, i, j])
        k = max(k, top[0, j] / vmax[j], np.sqrt(top[1, j] / amax[j]), np.cbrt(top[2, j] / jmax[j]))
    if k > 1.0:
        k *= 1.0 + 1e-12
    for j in range(6):
        top[0, j] /= k
        top[1, j] /= k * k
        top[2, j] /= k * k * k
    return q2, src, times * k, vel / k, acc / (k * k), np.sqrt(x) / k, top, rounds, k


def time_optimal_compiled(q, s, speed, vmax, amax, jmax) -> Timing:
    """timing._time_optimal_numpy with the end refinement, compiled: validated inputs, the same :class:`Timing`."""
    q2, src, times, vel, acc, sd, top, rounds, k = refined_timing(
        q, s, speed, vmax, amax, jmax, SWEEP_MARGIN, WIDTH, SLOW_DOWN, MAX_ROUNDS, JERK_SHARE, END_POINTS)
    if rounds < 0:
        raise ValueError(UNBOUNDED)
    return Timing(times, vel, acc, sd, top, int(rounds), float(k), q2, src)
