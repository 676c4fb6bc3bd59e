"""numba twin of the quintic half of :mod:`.timing`: the C2 quintic spline in time and its exact peaks.

``time_spline`` (velocities and accelerations at the waypoints) and ``segment_peaks`` (exact peaks of |v|,
|a| and |jerk| of every segment's quintic) mirror the numpy functions of the same names; the sweep and the
slow-down rounds that use them are in :mod:`.timing_compiled`.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit


@jit
def time_spline(times, q):
    """(v, a) at the knots of the C4 quintic spline through (t_i, q_i), at rest at both ends.

    Unknowns z_i = (v_i, a_i) at the interior knots; continuity of jerk and snap at every interior
    knot gives a block-tridiagonal system with 2 x 2 blocks, the same for all joints (only the
    right-hand sides differ), solved by block Thomas. Equations are scaled by powers of the mean
    neighbouring step, and a_i carries that step, so that the blocks are O(1).
    """
    n, m = q.shape
    vel = np.zeros((n, m))
    acc = np.zeros((n, m))
    k_in = n - 2
    if k_in < 1:
        return vel, acc
    B = np.zeros((k_in, 2, 2))
    C = np.zeros((k_in, 2, 2))
    D = np.zeros((k_in, 2, 2))
    R = np.zeros((k_in, 2, m))
    c = np.zeros(n)                                   # a_i = a'_i / c_i
    for i in range(1, n - 1):
        c[i] = 0.5 * (times[i + 1] - times[i - 1])
    for i in range(1, n - 1):
        h = times[i] - times[i - 1]
        k = times[i + 1] - times[i]
        e2 = c[i] ** 2
        e3 = c[i] ** 3
        r = i - 1
        # jerk row (times c_i^2), snap row (times c_i^3); columns (v, a') of knots i-1, i, i+1
        B[r, 0, 0] = -24.0 / h ** 2 * e2
        B[r, 0, 1] = -3.0 / h * e2 / c[i - 1] if i > 1 else 0.0
        C[r, 0, 0] = (-36.0 / h ** 2 + 36.0 / k ** 2) * e2
        C[r, 0, 1] = (9.0 / h + 9.0 / k) * e2 / c[i]
        D[r, 0, 0] = 24.0 / k ** 2 * e2
        D[r, 0, 1] = -3.0 / k * e2 / c[i + 1] if i < n - 2 else 0.0
        B[r, 1, 0] = -168.0 / h ** 3 * e3
        B[r, 1, 1] = -24.0 / h ** 2 * e3 / c[i - 1] if i > 1 else 0.0
        C[r, 1, 0] = (-192.0 / h ** 3 - 192.0 / k ** 3) * e3
        C[r, 1, 1] = (36.0 / h ** 2 - 36.0 / k ** 2) * e3 / c[i]
        D[r, 1, 0] = -168.0 / k ** 3 * e3
        D[r, 1, 1] = 24.0 / k ** 2 * e3 / c[i + 1] if i < n - 2 else 0.0
        if i == 1:
            B[r, 0, 0] = 0.0
            B[r, 1, 0] = 0.0
        if i == n - 2:
            D[r, 0, 0] = 0.0
            D[r, 1, 0] = 0.0
        for j in range(m):
            dm = q[i, j] - q[i - 1, j]
            dp = q[i + 1, j] - q[i, j]
            R[r, 0, j] = (60.0 * dp / k ** 3 - 60.0 * dm / h ** 3) * e2
            R[r, 1, j] = (-360.0 * dp / k ** 4 - 360.0 * dm / h ** 4) * e3
    for r in range(1, k_in):                          # block forward elimination
        p = C[r - 1]
        det = p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0]
        i00, i01, i10, i11 = p[1, 1] / det, -p[0, 1] / det, -p[1, 0] / det, p[0, 0] / det
        b = B[r]
        w00 = b[0, 0] * i00 + b[0, 1] * i10
        w01 = b[0, 0] * i01 + b[0, 1] * i11
        w10 = b[1, 0] * i00 + b[1, 1] * i10
        w11 = b[1, 0] * i01 + b[1, 1] * i11
        d = D[r - 1]
        C[r, 0, 0] -= w00 * d[0, 0] + w01 * d[1, 0]
        C[r, 0, 1] -= w00 * d[0, 1] + w01 * d[1, 1]
        C[r, 1, 0] -= w10 * d[0, 0] + w11 * d[1, 0]
        C[r, 1, 1] -= w10 * d[0, 1] + w11 * d[1, 1]
        for j in range(m):
            R[r, 0, j] -= w00 * R[r - 1, 0, j] + w01 * R[r - 1, 1, j]
            R[r, 1, j] -= w10 * R[r - 1, 0, j] + w11 * R[r - 1, 1, j]
    for r in range(k_in - 1, -1, -1):                 # back substitution
        p = C[r]
        det = p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0]
        for j in range(m):
            y0, y1 = R[r, 0, j], R[r, 1, j]
            if r < k_in - 1:
                y0 -= D[r, 0, 0] * R[r + 1, 0, j] + D[r, 0, 1] * R[r + 1, 1, j]
                y1 -= D[r, 1, 0] * R[r + 1, 0, j] + D[r, 1, 1] * R[r + 1, 1, j]
            R[r, 0, j] = (p[1, 1] * y0 - p[0, 1] * y1) / det
            R[r, 1, j] = (p[0, 0] * y1 - p[1, 0] * y0) / det
    for r in range(k_in):
        for j in range(m):
            vel[r + 1, j] = R[r, 0, j]
            acc[r + 1, j] = R[r, 1, j] / c[r + 1]
    return vel, acc


@jit(inline=True)
def _d1(t, V0, A0, b3, b4, b5):
    return V0 + t * (A0 + t * (3.0 * b3 + t * (4.0 * b4 + t * 5.0 * b5)))


@jit(inline=True)
def _d2(t, A0, b3, b4, b5):
    return A0 + t * (6.0 * b3 + t * (12.0 * b4 + t * 20.0 * b5))


@jit(inline=True)
def _d3(t, b3, b4, b5):
    return 6.0 * b3 + t * (24.0 * b4 + t * 60.0 * b5)


@jit(inline=True)
def _velocity_extremum(lo, hi, V0, A0, b3, b4, b5):
    """|P'| at the root of P'' in [lo, hi] where P'' is monotonic and changes sign (safeguarded Newton)."""
    flo = _d2(lo, A0, b3, b4, b5)
    t = 0.5 * (lo + hi)
    for _ in range(60):
        f = _d2(t, A0, b3, b4, b5)
        if f == 0.0:
            break
        if (f > 0.0) == (flo > 0.0):
            lo, flo = t, f
        else:
            hi = t
        g = _d3(t, b3, b4, b5)
        nt = t - f / g if g != 0.0 else 0.5 * (lo + hi)
        if not (lo < nt < hi):
            nt = 0.5 * (lo + hi)
        if abs(nt - t) < 1e-13:
            t = nt
            break
        t = nt
    return abs(_d1(t, V0, A0, b3, b4, b5))


@jit
def segment_peaks(times, q, vel, acc):
    """Exact peaks (3, N-1, 6) of |v|, |a|, |jerk| of the segments' quintics, as timing.segment_peaks."""
    n, m = q.shape
    out = np.zeros((3, n - 1, m))
    for i in range(n - 1):
        T = times[i + 1] - times[i]
        for j in range(m):
            if q[i + 1, j] - q[i, j] == 0.0 and vel[i, j] == 0.0 and vel[i + 1, j] == 0.0 and acc[i, j] == 0.0 \
                    and acc[i + 1, j] == 0.0:
                continue                 # a joint at rest on the segment (a locked rail): every peak is +0 below
            V0, V1 = vel[i, j] * T, vel[i + 1, j] * T
            A0, A1 = acc[i, j] * T * T, acc[i + 1, j] * T * T
            d = q[i + 1, j] - q[i, j]
            b3 = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 0.5 * (3.0 * A0 - A1)
            b4 = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 0.5 * (3.0 * A0 - 2.0 * A1)
            b5 = 6.0 * d - 3.0 * V0 - 3.0 * V1 + 0.5 * (A1 - A0)
            jp = max(abs(_d3(0.0, b3, b4, b5)), abs(_d3(1.0, b3, b4, b5)))
            if b5 != 0.0:
                tv = -b4 / (5.0 * b5)
                if 0.0 < tv < 1.0:
                    jp = max(jp, abs(_d3(tv, b3, b4, b5)))
            # roots of the jerk parabola 60 b5 t^2 + 24 b4 t + 6 b3 in (0, 1): where |a| may peak
            r1, r2 = 2.0, 2.0
            qa, qb, qc = 60.0 * b5, 24.0 * b4, 6.0 * b3
            if qa != 0.0:
                disc = qb * qb - 4.0 * qa * qc
                if disc >= 0.0:
                    sq = np.sqrt(disc)
                    r1, r2 = (-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)
                    if r1 > r2:
                        r1, r2 = r2, r1
            elif qb != 0.0:
                r1 = -qc / qb
            ap = max(abs(_d2(0.0, A0, b3, b4, b5)), abs(_d2(1.0, A0, b3, b4, b5)))
            vp = max(abs(V0), abs(V1))
            lo = 0.0
            for r in (r1, r2, 1.0):
                if not (0.0 < r <= 1.0) or r <= lo:
                    continue
                if r < 1.0:
                    ap = max(ap, abs(_d2(r, A0, b3, b4, b5)))
                if _d2(lo, A0, b3, b4, b5) * _d2(r, A0, b3, b4, b5) < 0.0:
                    vp = max(vp, _velocity_extremum(lo, r, V0, A0, b3, b4, b5))
                lo = r
            out[0, i, j] = vp / T
            out[1, i, j] = ap / (T * T)
            out[2, i, j] = jp / (T * T * T)
    return out


@jit
def peak_maxima(times, q, vel, acc):
    """The largest of :func:`segment_peaks` over the segments, (3, 6): ``segment_peaks(...).max(axis=1)`` (NaN wins)."""
    peaks = segment_peaks(times, q, vel, acc)
    out = peaks[:, 0, :].copy()
    for r in range(3):
        for i in range(1, peaks.shape[1]):
            for j in range(peaks.shape[2]):
                v = peaks[r, i, j]
                if v > out[r, j] or v != v:
                    out[r, j] = v
    return out
