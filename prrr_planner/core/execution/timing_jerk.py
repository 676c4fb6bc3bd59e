"""Jerk-aware smoothing of the swept path speed (issue 16): the jerk bound inside the sweep of :mod:`.timing`.

With x = ṡ² along the path, joint jerk is q' s⃛ + 3 q'' ṡ s̈ + q''' ṡ³, where s̈ = u = (dx/ds) / 2
and s⃛ = ṡ du/ds. The sweep of :mod:`.timing` (second order) lets u jump between segments; here its
x is lowered, before the exact quintic check, so that u changes at a bounded rate:

- two caps on x before the sweep: the path's own jerk q''' ṡ³ (:func:`jerk_speed_caps`), and a start
  and a stop at the path jerk from and to rest (:func:`rest_caps`);
- after it, the change of dx/ds at every waypoint bounded by c Δs (:func:`curvature_bounds`): its
  rises by a forward and a backward pass (:func:`ramp_limited`), its falls by the largest
  semi-convex function below x (:func:`semiconvex_minorant`, a lower convex hull).

This module is the numpy reference; :mod:`.timing_jerk_compiled` is its numba twin.
"""

from __future__ import annotations

import numpy as np

JERK_SHARE = 0.5       # share of a jerk limit the path's own q''' ṡ³ may take (the rest changes s̈)
JERK_FLOOR = 0.25      # share of a jerk limit always left to the change of s̈
RAMP_FLOOR = 0.1       # a ramp pass lowers x at most to this share (it never stops the robot mid-path)
X_FLOOR = 1e-4         # share of the largest x below which ṡ counts as this (the jerk bound near rest)


def third_derivatives(ds, d2) -> np.ndarray:
    """|q'''| (N, 6) at the waypoints: the larger of the adjacent segments' (constant) q''' of the spline."""
    seg = np.abs(np.diff(d2, axis=0)) / ds[:, None]
    return np.maximum(np.vstack([seg[:1], seg]), np.vstack([seg, seg[-1:]]))


def jerk_speed_caps(d3, jmax, share: float = JERK_SHARE) -> np.ndarray:
    """Largest x (N,) at which the path's own jerk |q'''| ṡ³ takes ``share`` of the jerk limits."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.where((d3 > 0) & np.isfinite(jmax), (share * jmax / d3) ** (2.0 / 3.0), np.inf)
    return cap.min(axis=1)


def rest_caps(s, d1, jmax, share: float = 1.0) -> np.ndarray:
    """Largest x (N,) of a start from rest and a stop at rest at the path jerk.

    From rest at the path jerk J (s⃛ = J; the other jerk terms vanish at ṡ = 0) s = J t³ / 6 and
    ṡ = J t² / 2, so x = ṡ² = (J / 2)² (6 s / J)^(4/3), with J = min_k share j_k / |q'_k| at that end.
    """
    cap = np.full(len(s), np.inf)
    for end, dist in ((0, s - s[0]), (-1, s[-1] - s)):
        with np.errstate(divide="ignore", invalid="ignore"):
            J = np.where((d1[end] != 0) & np.isfinite(jmax), share * jmax / np.abs(d1[end]), np.inf).min()
        if np.isfinite(J):
            cap = np.minimum(cap, 0.25 * J * J * (6.0 * dist / J) ** (4.0 / 3.0))
    return cap


def curvature_bounds(ds, x, d1, d2, d3, jmax, floor: float = X_FLOOR) -> np.ndarray:
    """Bound c (N,) on the change of dx/ds per unit s at the interior waypoints, from the jerk limits.

    Joint jerk is q' s⃛ + 3 q'' ṡ s̈ + q''' ṡ³, and s⃛ = ṡ du/ds with u = s̈ = (dx/ds) / 2; the
    budget left to q' s⃛ after the other two terms (at least ``JERK_FLOOR`` of the limit) gives the
    path jerk J_s, so |Δ(dx/ds)| <= 2 J_s / ṡ Δs. ṡ counts as at least √(floor max x) (near rest);
    the ends (ṡ = 0) are unbounded here (:func:`rest_caps` takes them).
    """
    sd = np.sqrt(np.maximum(x[1:-1], floor * x.max()))[:, None]
    slope = np.diff(x) / ds
    u = 0.25 * (slope[1:] + slope[:-1])[:, None]
    budget = jmax - 3.0 * np.abs(d2[1:-1] * u) * sd - d3[1:-1] * sd ** 3
    with np.errstate(divide="ignore", invalid="ignore"):
        js = np.where((d1[1:-1] != 0) & np.isfinite(jmax),
                      np.maximum(budget, JERK_FLOOR * jmax) / np.abs(d1[1:-1]), np.inf).min(axis=1)
    return np.r_[np.inf, 2.0 * js / sd[:, 0], np.inf]


def ramp_limited(ds, x, c, w, kappa) -> np.ndarray:
    """The path speed squared x (N,) lowered so that dx/ds rises by at most c Δs at every waypoint (in place, returned).

    Forward, this makes the path acceleration rise gradually; backward (the path reversed), the
    path deceleration. Each step also keeps u within the segment's acceleration rows, and lowers x
    at most to ``RAMP_FLOOR`` of itself (it never stops the robot mid-path).
    """
    bounded = np.isfinite(w)
    mid = 0.5 * (ds[:-1] + ds[1:])
    for i in range(1, len(x) - 1):
        if np.isfinite(c[i]):
            top = min((x[i] - x[i - 1]) / ds[i - 1] + c[i] * mid[i - 1],
                      np.min(2.0 * (w[i] - kappa[i] * x[i])[bounded[i]], initial=np.inf))
            x[i + 1] = min(x[i + 1], max(x[i] + top * ds[i], RAMP_FLOOR * x[i + 1]))
    for i in range(len(x) - 2, 0, -1):
        if np.isfinite(c[i]):
            low = max((x[i + 1] - x[i]) / ds[i] - c[i] * mid[i - 1],
                      np.max(-2.0 * (w[i - 1] + kappa[i - 1] * x[i - 1])[bounded[i - 1]], initial=-np.inf))
            x[i - 1] = min(x[i - 1], max(x[i] - low * ds[i - 1], RAMP_FLOOR * x[i - 1]))
    return x


def semiconvex_minorant(ds, x, c) -> np.ndarray:
    """The largest x' <= x (N,) whose dx/ds falls by at most c Δs at every waypoint.

    x + φ with φ'' = c is convex exactly when x'' >= -c, and the largest such function below x is
    the lower convex hull of x + φ, less φ (monotone chain). This rounds the peaks of x (where the
    path acceleration would switch from speeding up to braking at once), which no forward pass can.
    """
    s = np.r_[0.0, np.cumsum(ds)]
    g = np.r_[0.0, np.cumsum(c[1:-1] * 0.5 * (ds[:-1] + ds[1:]))]
    phi = np.r_[0.0, np.cumsum(g * ds)]
    f = x + phi
    hull: list[int] = []
    for i in range(len(x)):
        while len(hull) >= 2 and ((s[hull[-1]] - s[hull[-2]]) * (f[i] - f[hull[-2]])
                                  - (f[hull[-1]] - f[hull[-2]]) * (s[i] - s[hull[-2]])) <= 0.0:
            hull.pop()
        hull.append(i)
    line = np.interp(s, s[hull], f[hull])
    return np.minimum(x, np.maximum(line - phi, 0.0))


def jerk_smoothed(ds, x, d1, d2, d3, jmax, w, kappa, jscale) -> np.ndarray:
    """The swept x (N,) with jerk-bounded changes of the path acceleration (a new array, <= x).

    ``jscale`` (N,) tightens the bound where an earlier round found a quintic beyond a jerk limit.
    A bound beyond twice the profile's own largest change of dx/ds binds nothing and is cut there
    (it keeps φ of :func:`semiconvex_minorant` small against x).
    """
    c = curvature_bounds(ds, x, d1, d2, d3, jmax)
    slope = np.diff(x) / ds
    top = np.max(np.abs(np.diff(slope)) / (0.5 * (ds[:-1] + ds[1:])), initial=0.0)
    c = np.minimum(c * jscale, 2.0 * top)
    return semiconvex_minorant(ds, ramp_limited(ds, x.copy(), c, w, kappa), c)
