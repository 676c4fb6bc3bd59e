"""numba twin of :mod:`.timing_jerk`: the jerk-aware smoothing as scalar loops, called by :mod:`.timing_compiled`."""

from __future__ import annotations

import numpy as np

from ..jit import jit
from .timing_jerk import JERK_FLOOR, RAMP_FLOOR, X_FLOOR


@jit
def third_derivatives(ds, d2):
    """|q'''| (N, 6) at the waypoints: the larger of the adjacent segments' (constant) spline q''', as timing."""
    n, m = d2.shape
    out = np.zeros((n, m))
    for i in range(n - 1):
        for j in range(m):
            v = abs(d2[i + 1, j] - d2[i, j]) / ds[i]
            out[i, j] = max(out[i, j], v)
            out[i + 1, j] = max(out[i + 1, j], v)
    return out


@jit
def jerk_speed_caps(d3, jmax, share):
    """Largest x (N,) at which |q'''| ṡ³ takes ``share`` of the jerk limits, as timing.jerk_speed_caps."""
    n, m = d3.shape
    cap = np.full(n, np.inf)
    for i in range(n):
        for j in range(m):
            if d3[i, j] > 0.0 and np.isfinite(jmax[j]):
                cap[i] = min(cap[i], (share * jmax[j] / d3[i, j]) ** (2.0 / 3.0))
    return cap


@jit
def rest_caps(s, d1, jmax, share):
    """Largest x (N,) of a start from rest and a stop at rest at the path jerk, as timing.rest_caps.

    From rest at the path jerk J (s⃛ = J, the other jerk terms vanish at ṡ = 0) s = J t³ / 6 and
    ṡ = J t² / 2, so x = ṡ² = (J / 2)² (6 s / J)^(4/3), with J = min_k share j_k / |q'_k| at the end.
    """
    n, m = d1.shape
    cap = np.full(n, np.inf)
    for end in range(2):
        e = 0 if end == 0 else n - 1
        J = np.inf
        for j in range(m):
            if d1[e, j] != 0.0 and np.isfinite(jmax[j]):
                J = min(J, share * jmax[j] / abs(d1[e, j]))
        if not np.isfinite(J):
            continue
        for i in range(n):
            dist = s[i] - s[0] if end == 0 else s[n - 1] - s[i]
            cap[i] = min(cap[i], 0.25 * J * J * (6.0 * dist / J) ** (4.0 / 3.0))
    return cap


@jit
def curvature_bounds(ds, x, d1, d2, d3, jmax, floor):
    """Bound c (N,) on |Δ(dx/ds)| / Δs at the interior waypoints from the jerk limits, as timing.curvature_bounds."""
    n, m = d1.shape
    c = np.full(n, np.inf)
    xfloor = floor * x.max()
    for i in range(1, n - 1):
        sd = np.sqrt(max(x[i], xfloor))
        u = 0.25 * ((x[i + 1] - x[i]) / ds[i] + (x[i] - x[i - 1]) / ds[i - 1])
        js = np.inf
        for j in range(m):
            if d1[i, j] != 0.0 and np.isfinite(jmax[j]):
                budget = jmax[j] - 3.0 * abs(d2[i, j] * u) * sd - d3[i, j] * sd ** 3
                js = min(js, max(budget, JERK_FLOOR * jmax[j]) / abs(d1[i, j]))
        c[i] = 2.0 * js / sd
    return c


@jit
def ramp_limited(ds, x, c, w, kappa):
    """X (N,) with dx/ds rising by at most c Δs at every waypoint, both ways, as timing.ramp_limited."""
    n = len(x)
    rows = w.shape[1]
    for i in range(1, n - 1):                         # forward: the path acceleration rises gradually
        if not np.isfinite(c[i]):
            continue
        top = (x[i] - x[i - 1]) / ds[i - 1] + c[i] * 0.5 * (ds[i - 1] + ds[i])
        for r in range(rows):
            if np.isfinite(w[i, r]):
                top = min(top, 2.0 * (w[i, r] - kappa[i, r] * x[i]))
        x[i + 1] = min(x[i + 1], max(x[i] + top * ds[i], RAMP_FLOOR * x[i + 1]))
    for i in range(n - 2, 0, -1):                     # backward: the path deceleration rises gradually
        if not np.isfinite(c[i]):
            continue
        low = (x[i + 1] - x[i]) / ds[i] - c[i] * 0.5 * (ds[i - 1] + ds[i])
        for r in range(rows):
            if np.isfinite(w[i - 1, r]):
                low = max(low, -2.0 * (w[i - 1, r] + kappa[i - 1, r] * x[i - 1]))
        x[i - 1] = min(x[i - 1], max(x[i] - low * ds[i - 1], RAMP_FLOOR * x[i - 1]))
    return x


@jit
def semiconvex_minorant(ds, x, c):
    """The largest x' <= x (N,) whose dx/ds falls by at most c Δs at every waypoint, as timing.semiconvex_minorant.

    x + φ with φ'' = c is convex exactly when x'' >= -c, so x' is the lower convex hull of x + φ, less φ.
    """
    n = len(x)
    s = np.zeros(n)
    phi = np.zeros(n)
    g = 0.0
    for i in range(n - 1):
        s[i + 1] = s[i] + ds[i]
        if i > 0:
            g += c[i] * 0.5 * (ds[i - 1] + ds[i])
        phi[i + 1] = phi[i] + g * ds[i]
    f = x + phi
    hull = np.empty(n, np.int64)
    top = 0
    for i in range(n):
        while top >= 2:
            a, b = hull[top - 2], hull[top - 1]
            if (s[b] - s[a]) * (f[i] - f[a]) - (f[b] - f[a]) * (s[i] - s[a]) <= 0.0:
                top -= 1
            else:
                break
        hull[top] = i
        top += 1
    out = x.copy()
    for k in range(top - 1):
        a, b = hull[k], hull[k + 1]
        for i in range(a + 1, b):
            line = f[a] + (f[b] - f[a]) * (s[i] - s[a]) / (s[b] - s[a])
            out[i] = min(x[i], max(line - phi[i], 0.0))
    return out


@jit
def jerk_smoothed(ds, x, d1, d2, d3, jmax, w, kappa, jscale):
    """The swept x (N,) with jerk-bounded changes of the path acceleration, as timing.jerk_smoothed."""
    c = curvature_bounds(ds, x, d1, d2, d3, jmax, X_FLOOR)
    top = 0.0                                         # c beyond twice the profile's own largest is no bound
    for i in range(1, len(x) - 1):
        change = abs((x[i + 1] - x[i]) / ds[i] - (x[i] - x[i - 1]) / ds[i - 1])
        top = max(top, change / (0.5 * (ds[i - 1] + ds[i])))
    for i in range(len(c)):
        c[i] = min(c[i] * jscale[i], 2.0 * top)
    return semiconvex_minorant(ds, ramp_limited(ds, x.copy(), c, w, kappa), c)
