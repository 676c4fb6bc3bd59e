"""The reconfiguration search: from the robot's state to (path start, q_r) without losing dexterity.

A reconfiguration is a motion in c = (x, y, φ, λ₁, λ₂, λ₃) from where the robot is to the path's first
pose with the planned λ. It must keep, along the whole continuous motion, every chain reachable and
every λ_i in its stroke, the same working mode and the same sign of det A as at the start (no type-one
or type-two singularity crossed) and the dexterity at least ``min_dexterity`` (and > 0).

:func:`search` tries the straight lines first (together, actuators first, platform first), then
RRT-Connect (Kuffner & LaValle 2000) with a greedy shortcut, within a wall-clock budget, the platform
turning the short way; if that finds nothing, the same with the platform turning the long way round
(the other direction: a robot that turned past ±π can still turn back the way it came). Every edge
is checked by dense sampling: steps ≤ ``spacing`` in the pose metric (x, y, L·φ) and in λ (Euclidean
norms), the spacing of the trajectory's waypoints, which the downstream check of the executed motion
(:mod:`~prrr_planner.core.execution.motion_check`) samples finer still. The result is densified to the same
spacing. With the compiled kernels (numba, :mod:`.reconfiguration_compiled`) an edge check walks the
samples one at a time and stops at the first unsafe one; without them numpy checks all samples at once.

Example
-------
>>> r = search(robot, home, np.zeros(3), goal_pose, plan.lambdas, spacing=0.005,
...            min_dexterity=0.05, rng=0)                                   # doctest: +SKIP
>>> r.success, r.method, r.poses.shape                                     # doctest: +SKIP
(True, 'together', (61, 3))
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from .. import jit
from ..kinematics.angles import wrap_angle
from ..kinematics.geometry import kernel_geometry
from ..kinematics.robot import Robot
from . import reconfiguration_compiled

_STEP = 0.1              # RRT extension step in the metric (x, y, L·φ, λ), m
_PHI_MARGIN = 0.6        # the search samples φ this far beyond the start's and goal's, rad
_MIN_SEGMENTS = 10       # the straight line "together" has at least this many steps


@dataclass(frozen=True)
class Reconfiguration:
    """Result of :func:`search`.

    Attributes
    ----------
    poses : (n, 3) platform poses (x [m], y [m], φ [rad]) from the start to the goal; (0, 3) if none.
    lambdas : (n, 3) prismatic positions λ, m; (0, 3) if none.
    success : a safe motion was found.
    method : 'together', 'actuators first', 'platform first' or 'search' ('' if none).
    message : a summary, or why there is no motion.
    elapsed_s : wall time, s.
    search_s : wall time of the searches after the straight lines failed, s (0 if not needed).
    nodes : configurations in the RRT trees (0 if not needed).
    long_way : the platform turns the long way round (2π less the short turn, the other direction):
        no motion turning the short way was found.
    """

    poses: np.ndarray
    lambdas: np.ndarray
    success: bool
    method: str
    message: str
    elapsed_s: float
    search_s: float = 0.0
    nodes: int = 0
    long_way: bool = False


class _Edges:
    """Safety of configurations and straight segments in c = (x, y, φ, λ) for one robot, side and bound."""

    def __init__(self, robot: Robot, side: float, min_dexterity: float, spacing: float, compiled: bool):
        self.robot, self.side, self.floor, self.spacing = robot, float(side), float(min_dexterity), float(spacing)
        self.weights = np.array([1.0, 1.0, robot.config.characteristic_length, 1.0, 1.0, 1.0])
        self.compiled = compiled
        self.geo = kernel_geometry(robot)

    def steps(self, a: np.ndarray, b: np.ndarray) -> int:
        """Steps of a ↦ b so that each is ≤ spacing in (x, y, L·φ) and in λ (at least 1)."""
        d = (b - a) * self.weights
        span = max(math.sqrt(float(d[:3] @ d[:3])), math.sqrt(float(d[3:] @ d[3:])))
        return max(int(math.ceil(span / self.spacing)), 1)

    @staticmethod
    def samples(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
        """(n + 1, 6) samples a + (b - a)·k/n, k = 0..n (the compiled check's formula)."""
        return a + (np.arange(n + 1) * (1.0 / n))[:, None] * (b - a)

    def safe(self, c: np.ndarray) -> np.ndarray:
        """Whether configurations (n, 6) are safe, (n,) bool; the numpy reference of the compiled check."""
        st = self.robot.state(c[:, :3], c[:, 3:])
        f, det = self.robot.dexterity_and_det_from_state(st)
        ok = st.feasible & (f >= self.floor) & (f > 0.0)
        if self.side != 0.0:
            ok &= det * self.side > 0.0
        return ok

    def prefix(self, a: np.ndarray, b: np.ndarray, n: int | None = None) -> tuple[int, int]:
        """(safe leading samples, steps n) of the segment a ↦ b; n + 1 safe samples: all of it."""
        n = self.steps(a, b) if n is None else n
        if self.compiled:
            return int(reconfiguration_compiled.segment_prefix(a, b, n, self.geo, self.side, self.floor)), n
        ok = self.safe(self.samples(a, b, n))
        return (n + 1 if ok.all() else int(np.argmin(ok))), n

    def densify(self, vertices: list[np.ndarray], min_segments: int = 1) -> np.ndarray:
        """Samples (m, 6) of the polyline through ``vertices``, steps ≤ spacing, each vertex included."""
        parts = []
        for a, b in zip(vertices[:-1], vertices[1:]):
            n = max(self.steps(a, b), min_segments)
            parts.append(self.samples(a, b, n)[:-1])
        parts.append(vertices[-1][None])
        return np.concatenate(parts)


class _Tree:
    """An RRT: configurations (capacity, 6) and their parents."""

    def __init__(self, root: np.ndarray, weights: np.ndarray, capacity: int = 1024):
        self.nodes = np.empty((capacity, 6))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.nodes[0], self.parent[0], self.size = root, -1, 1
        self.weights = weights

    def nearest(self, c: np.ndarray) -> int:
        d = (self.nodes[: self.size] - c) * self.weights
        return int(np.argmin(np.einsum("ij,ij->i", d, d)))

    def add(self, c: np.ndarray, parent: int) -> int:
        if self.size == len(self.nodes):
            self.nodes = np.vstack([self.nodes, np.empty_like(self.nodes)])
            self.parent = np.r_[self.parent, np.empty_like(self.parent)]
        self.nodes[self.size], self.parent[self.size] = c, parent
        self.size += 1
        return self.size - 1

    def branch(self, i: int) -> list[np.ndarray]:
        """Configurations from node i back to the root."""
        out = []
        while i >= 0:
            out.append(self.nodes[i].copy())
            i = int(self.parent[i])
        return out


def _refused(message: str, t0: float, search_s: float = 0.0, nodes: int = 0) -> Reconfiguration:
    return Reconfiguration(np.zeros((0, 3)), np.zeros((0, 3)), False, "", message, time.perf_counter() - t0,
                           search_s, nodes)


def search(robot: Robot, start_pose, start_lambdas, goal_pose, goal_lambdas, *, spacing: float,
           min_dexterity: float, time_budget: float = 0.05, rng=None, max_iterations: int | None = None,
           compiled: bool | None = None, stroke_margin: float = 0.0) -> Reconfiguration:
    """A safe motion from (start pose, start λ) to (goal pose, goal λ), or why there is none.

    The platform turns the short way first (straight lines, then the search); if no motion turns
    that way it tries the other way round (the long turn, 2π less the short one), straight lines
    then the search, before it refuses.

    Parameters
    ----------
    robot : the robot.
    start_pose, goal_pose : (3,) x, y [m], φ [rad]; the goal's φ is reached the short way round, else the
        long way (the returned poses then end at the goal's φ ± 2π).
    start_lambdas, goal_lambdas : (3,) λ, m.
    spacing : largest step between samples in (x, y, L·φ) and in λ, m (the map's δ).
    min_dexterity : lowest dexterity allowed anywhere along the motion (it is also kept > 0).
    time_budget : wall-clock budget of the search of each turn direction, s (default 50 ms, the online
        budget); the long way is searched only when the short way found nothing.
    rng : seed or ``numpy.random.Generator`` of the RRT's samples.
    max_iterations : RRT iterations at most per turn direction (None: the time budget alone); a seeded
        search that ends by this rule, not by the clock, is reproducible on any machine.
    compiled : check edges with the compiled kernel (None: when numba is available, see
        :func:`~prrr_planner.core.jit.use_compiled`) or with numpy; the same verdicts.
    stroke_margin : the search samples the free λ this far inside their strokes, m (the planner's
        margin of q_r); the edges are still checked against the strokes themselves.

    Returns
    -------
    Reconfiguration
        ``poses`` and ``lambdas`` (n, 3) with steps ≤ ``spacing``, first row the start, last the goal.
    """
    t0 = time.perf_counter()
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0 m, got {spacing!r}")
    p0, p1 = np.asarray(start_pose, float).reshape(3), np.asarray(goal_pose, float).reshape(3).copy()
    l0, l1 = np.asarray(start_lambdas, float).reshape(3), np.asarray(goal_lambdas, float).reshape(3)
    turn = wrap_angle(p1[2] - p0[2])
    p1[2] = p0[2] + turn                                             # turn the short way
    a, b = np.concatenate([p0, l0]), np.concatenate([p1, l1])
    compiled = jit.use_compiled(compiled)
    side, ends = _ends(robot, a, b, min_dexterity, compiled)
    edges = _Edges(robot, side, min_dexterity, spacing, compiled)
    refusal = f"reconfiguration from the current state to the path start is not safe (min dexterity {min_dexterity}): "
    why = _unsafe_ends(robot, p0, l0, p1, l1, side, ends)
    if why:
        return _refused(refusal + why, t0)
    rng = np.random.default_rng(rng)
    found, short_why, search_s, nodes = _one_way(robot, edges, a, b, rng, t0 + time_budget, max_iterations,
                                                 stroke_margin)
    if found is not None or turn == 0.0:
        return _finished(found, refusal + short_why, t0, search_s, nodes)
    # The other way round: the same goal configuration (φ is 2π-periodic), turning 2π - |turn| the other way.
    b_long = b.copy()
    b_long[2] = p0[2] + turn - math.copysign(2.0 * math.pi, turn)
    found, long_why, long_s, long_nodes = _one_way(robot, edges, a, b_long, rng, time.perf_counter() + time_budget,
                                                   max_iterations, stroke_margin)
    if found is not None:
        found = dataclasses.replace(found, message=f"{found.message}, turning the long way "
                                                   f"({b_long[2] - p0[2]:+.3f} rad)", long_way=True)
    return _finished(found, f"{refusal}turning the short way ({turn:+.3f} rad): {short_why}; turning the long way "
                            f"({b_long[2] - p0[2]:+.3f} rad): {long_why}", t0, search_s + long_s, nodes + long_nodes)


def _finished(found: Reconfiguration | None, refusal: str, t0: float, search_s: float,
              nodes: int) -> Reconfiguration:
    """``found`` with the whole call's figures, or the refusal."""
    if found is None:
        return _refused(refusal, t0, search_s, nodes)
    return dataclasses.replace(found, elapsed_s=time.perf_counter() - t0, search_s=search_s, nodes=nodes)


def _one_way(robot: Robot, edges: _Edges, a: np.ndarray, b: np.ndarray, rng: np.random.Generator,
             deadline: float, max_iterations: int | None,
             stroke_margin: float) -> tuple[Reconfiguration | None, str, float, int]:
    """The straight lines a ↦ b, then RRT-Connect and a greedy shortcut until ``deadline`` (perf_counter, s).

    Returns (the motion or None, why none was found, search time [s], configurations in the trees).
    """
    # 1. Straight lines, in three orders.
    found, worst = _straight_lines(robot, edges, a, b)
    if found is not None:
        name, c = found
        return Reconfiguration(c[:, :3], c[:, 3:], True, name, name, 0.0), "", 0.0, 0
    # 2. RRT-Connect in (x, y, φ, λ), then a greedy shortcut.
    t1 = time.perf_counter()
    path, nodes = _rrt_connect(robot, edges, a, b, rng, deadline, max_iterations, stroke_margin)
    if path is None:
        return None, ("; ".join(worst) + "; no safe motion found by the search in "
                      f"{(time.perf_counter() - t1) * 1e3:.1f} ms ({nodes} configurations)"), \
            time.perf_counter() - t1, nodes
    path = _shortcut(edges, path, deadline)
    c = edges.densify(path)
    search_s = time.perf_counter() - t1
    if not edges.safe(c).all():                    # the compiled check disagrees at the bound (rounding)
        return None, "internal: the searched reconfiguration failed its final check", search_s, nodes
    return Reconfiguration(c[:, :3], c[:, 3:], True, "search",
                           f"search: {len(path) - 1} straight pieces, {nodes} configurations, "
                           f"{search_s * 1e3:.1f} ms", 0.0), "", search_s, nodes


def _ends(robot: Robot, a: np.ndarray, b: np.ndarray, min_dexterity: float,
          compiled: bool) -> tuple[float, tuple[bool, bool]]:
    """(sign of det A at the start a (0: infeasible or singular), whether a and b (6,) are safe on that side).

    What :meth:`Robot.singularity_side` and :meth:`_Edges.safe` say, in one evaluation of both ends.
    """
    if compiled:
        side, start_ok, goal_ok = reconfiguration_compiled.ends_kernel(a, b, kernel_geometry(robot),
                                                                         float(min_dexterity))
        return float(side), (bool(start_ok), bool(goal_ok))
    st = robot.state(np.vstack([a[:3], b[:3]]), np.vstack([a[3:], b[3:]]))
    f, det = robot.dexterity_and_det_from_state(st)
    side = float(np.where(st.feasible[0] & (f[0] > 0), np.sign(det[0]), 0.0))
    ok = st.feasible & (f >= min_dexterity) & (f > 0.0)
    if side != 0.0:
        ok &= det * side > 0.0
    return side, (bool(ok[0]), bool(ok[1]))


def _unsafe_ends(robot: Robot, p0, l0, p1, l1, side: float, ends: np.ndarray) -> str:
    """Why the start (p0, l0) or the goal (p1, l1) itself is not safe ('' if both are)."""
    if side == 0.0 or not ends[0]:
        f = float(robot.dexterity(p0[None], l0)[0])
        return (f"the current state itself has dexterity {f:.4f} (unreachable, singular or below the "
                "minimum)")
    if not ends[1]:
        goal_side = float(robot.singularity_side(p1[None], l1)[0])
        f = float(robot.dexterity(p1[None], l1)[0])
        if goal_side == -side:
            why = ("is across a type-two singularity from the robot (det A of the opposite sign): no continuous "
                   "motion reaches it; plan with the robot's state (plan(poses, start))")
        else:
            why = f"has dexterity {f:.4f} (unreachable, singular or below the minimum)"
        return f"the path start with the planned actuators {why}"
    return ""


def _straight_lines(robot: Robot, edges: _Edges, a: np.ndarray, b: np.ndarray):
    """The first safe straight line a ↦ b of three orders: ((name, samples (m, 6)) or None, why each failed)."""
    p0, l0, p1, l1 = a[:3], a[3:], b[:3], b[3:]
    corners = {"together": [a, b], "actuators first": [a, np.concatenate([p0, l1]), b],
               "platform first": [a, np.concatenate([p1, l0]), b]}
    worst = []
    for name, vertices in corners.items():
        least = _MIN_SEGMENTS if len(vertices) == 2 else 1
        bad = None
        for u, v in zip(vertices[:-1], vertices[1:]):
            n = max(edges.steps(u, v), least)
            k, _ = edges.prefix(u, v, n)
            if k <= n:
                bad = edges.samples(u, v, n)[k]
                break
        if bad is None:
            return (name, edges.densify(vertices, least)), worst
        worst.append(f"{name}: {_why(robot, bad, edges.side, edges.floor)}")
    return None, worst


def _why(robot: Robot, c: np.ndarray, side: float, min_dexterity: float) -> str:
    """Why configuration c (6,) is not safe, in a few words."""
    st = robot.state(c[None, :3], c[3:])
    f, det = robot.dexterity_and_det_from_state(st)
    if not st.feasible[0]:
        return "unreachable pose"
    if not det[0] * side > 0:
        return "crosses a type-two singularity"
    return f"dexterity {f[0]:.4f}"


def _box(robot: Robot, a: np.ndarray, b: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Sampling box (lo, hi) (6,) of the RRT: workspace, φ around the ends, strokes of the free λ (margin inside)."""
    cfg = robot.config
    (x0, x1), (y0, y1) = cfg.workspace
    lo = np.r_[x0, y0, min(a[2], b[2]) - _PHI_MARGIN, np.minimum(a[3:], b[3:])]
    hi = np.r_[x1, y1, max(a[2], b[2]) + _PHI_MARGIN, np.maximum(a[3:], b[3:])]
    for i in robot.free_actuators:
        lo[3 + i], hi[3 + i] = cfg.stroke_min[i] + margin, cfg.stroke_max[i] - margin
    return lo, hi


def _rrt_connect(robot: Robot, edges: _Edges, a: np.ndarray, b: np.ndarray, rng: np.random.Generator,
                 deadline: float, max_iterations: int | None, margin: float) -> tuple[list[np.ndarray] | None, int]:
    """RRT-Connect from a to b: (vertices of a safe polyline a ↦ b, or None; configurations in the trees).

    Each iteration extends one tree a step towards a random configuration (up to its last safe
    sample), then connects the other tree to the new node along one straight segment (up to its last
    safe sample); then the trees swap roles.
    """
    lo, hi = _box(robot, a, b, margin)
    w = edges.weights
    trees = [_Tree(a, w), _Tree(b, w)]
    iteration = 0
    while (max_iterations is None or iteration < max_iterations) and time.perf_counter() < deadline:
        iteration += 1
        grow, other = trees[(iteration - 1) % 2], trees[iteration % 2]
        target = lo + (hi - lo) * rng.random(6)
        i = grow.nearest(target)
        near = grow.nodes[i]
        d = float(np.linalg.norm((target - near) * w))
        if d > _STEP:
            target = near + (target - near) * (_STEP / d)
        k, n = edges.prefix(near, target)
        if k <= 1:
            continue
        new = target if k == n + 1 else near + (target - near) * ((k - 1) * (1.0 / n))
        j = grow.add(new, i)
        m = other.nearest(new)
        k, n = edges.prefix(other.nodes[m], new)
        if k == n + 1:
            to_new = grow.branch(j)[::-1]                   # grow's root ... new
            from_new = other.branch(m)                      # other's node m ... other's root
            path = to_new + from_new
            if grow is trees[1]:
                path = path[::-1]
            return path, trees[0].size + trees[1].size
        if k > 1:
            start = other.nodes[m]
            other.add(start + (new - start) * ((k - 1) * (1.0 / n)), m)
    return None, trees[0].size + trees[1].size


def _shortcut(edges: _Edges, path: list[np.ndarray], deadline: float) -> list[np.ndarray]:
    """Greedy shortcut: from each kept vertex, the farthest later vertex a straight safe segment reaches."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = i + 1
        if time.perf_counter() < deadline:
            for cand in range(len(path) - 1, i + 1, -1):
                k, n = edges.prefix(path[i], path[cand])
                if k == n + 1:
                    j = cand
                    break
        out.append(path[j])
        i = j
    return out


def warm_up() -> None:
    """Compile (first start) or load from the cache the edge check's kernels."""
    reconfiguration_compiled.warm_up()
