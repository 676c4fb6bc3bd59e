"""Kinematics and dexterity criterion of the 3(P)RRR planar parallel robot.

Three chains G_i-M_i-P_i connect the base to a triangular platform (the paper's Sec. II, Fig. 1). The base joint
G_i slides on a rail, G_i(λ_i) = G_i⁰ + λ_i u_i; the active revolute joint at G_i has angle θ_i.
Everything here is vectorised over poses and actuator settings: inputs broadcast as ``(..., 3)``.

Example
-------
>>> robot = Robot.from_yaml("config/robot.yaml")               # doctest: +SKIP
>>> robot.dexterity([[0.6, 0.45, 0.0]], [0.0, 0.0, 0.0])       # doctest: +SKIP
array([0.53...])
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import criterion, forward
from .config import RobotConfig, load_robot_config
from .forward import FK_MAX_ITERATIONS, FKBatch, FKSolution

# Distances below this are a degenerate chain (P_i on G_i): atan2 has no direction there.
MIN_DISTANCE = 1e-12
# An infeasible pair always gets a strictly negative objective, even on the reach boundary.
MIN_PENALTY = 1e-12


class IKSolution(NamedTuple):
    """Inverse kinematics of a batch of poses.

    Attributes
    ----------
    theta : ndarray, shape (N, 3)
        Active joint angles θ_i in rad, wrapped to (-π, π]; NaN where infeasible.
    feasible : ndarray of bool, shape (N,)
        Every chain reaches its platform joint and every λ_i lies in its stroke.
    """

    theta: np.ndarray
    feasible: np.ndarray


class Jacobians(NamedTuple):
    """Jacobians of the loop closure, A ẋ_E = B θ̇ (NaN where infeasible).

    Attributes
    ----------
    A : ndarray, shape (N, 3, 3)
        Row i = [e_iᵀ, (R p_i) × e_i], e_i = P_i - M_i, in m and m².
    B : ndarray, shape (N, 3, 3)
        diag((M_i - G_i) × e_i), in m².
    """

    A: np.ndarray
    B: np.ndarray


@dataclass(frozen=True)
class Linkage:
    """Joint positions of the three chains for a batch of configurations, each (N, 3, 2), m.

    ``base[n, i]`` is G_i (on its rail at λ_i), ``elbow[n, i]`` M_i and ``platform[n, i]`` P_i.
    """

    base: np.ndarray
    elbow: np.ndarray
    platform: np.ndarray


@dataclass(frozen=True)
class PlatformJoints:
    """Platform joints P_i and offsets R(φ) p_i of a batch of poses, chain first: each (3, N), m."""

    px: np.ndarray
    py: np.ndarray
    rpx: np.ndarray
    rpy: np.ndarray

    def take(self, index) -> PlatformJoints:
        """The joints of the poses ``index`` (last axis)."""
        return PlatformJoints(self.px[..., index], self.py[..., index], self.rpx[..., index], self.rpy[..., index])

    def expand(self) -> PlatformJoints:
        """Shape (3, 1, N), to broadcast against λ of shape (3, S, 1) into (3, S, N)."""
        return PlatformJoints(self.px[:, None], self.py[:, None], self.rpx[:, None], self.rpy[:, None])


@dataclass(frozen=True)
class ChainState:
    """Per-chain geometry shared by the IK, the Jacobians and the criterion.

    Arrays are chain first, ``(3, ...)``, broadcast over the batch; ``feasible`` is ``(...)``.
    """

    dx: np.ndarray       # P - G, m
    dy: np.ndarray
    d2: np.ndarray       # |P - G|², m²
    ex: np.ndarray       # P - M, m
    ey: np.ndarray
    rpx: np.ndarray      # R(φ) p, m
    rpy: np.ndarray
    b: np.ndarray        # diagonal of B, (M - G) × (P - M), m²
    lam: np.ndarray      # λ, m
    feasible: np.ndarray

    @property
    def mgx(self) -> np.ndarray:
        """M - G, x, m (the direction of link 1: θ = atan2(mgy, mgx))."""
        return self.dx - self.ex

    @property
    def mgy(self) -> np.ndarray:
        return self.dy - self.ey


def _as_batch(name: str, value, shape_hint: str) -> np.ndarray:
    """Convert to a float64 array with last axis 3 and at most two axes, or raise ValueError."""
    arr = np.asarray(value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating)
                                   or np.issubdtype(arr.dtype, np.integer)
                                   or arr.dtype == bool):
        raise ValueError(f"{name} must be a real numeric array {shape_hint}; got dtype {arr.dtype}")
    if arr.ndim not in (1, 2) or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape {shape_hint}; got shape {arr.shape}")
    return arr.astype(np.float64, copy=False)


@dataclass(frozen=True, eq=False)
class Robot:
    """The 3(P)RRR robot: geometry (Table I) plus the redundancy r in use.

    Build it with :meth:`from_yaml` or ``Robot(RobotConfig)``; the model is the paper's Sec. II.
    """

    config: RobotConfig

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path) -> Robot:
        """Load and validate ``robot.yaml``; a bad file raises ValueError naming field and fix."""
        return cls(load_robot_config(path))

    def with_redundancy(self, r: int) -> Robot:
        """The same robot with the first ``r`` of the configured redundant actuators free."""
        return Robot(self.config.with_redundancy(r))

    # -- redundancy -----------------------------------------------------------------------------
    @property
    def redundancy(self) -> int:
        """Number r of free prismatic actuators (0..3)."""
        return self.config.redundancy

    @property
    def free_actuators(self) -> tuple[int, ...]:
        """0-based chain indices of the r free prismatic actuators, in q_r order."""
        return self.config.free_actuators

    def stroke_bounds(self) -> np.ndarray:
        """Search box of q_r, shape (r, 2): rows (min, max) in m, scipy ``bounds`` layout."""
        free = self.free_actuators
        return np.stack([self.config.stroke_min[list(free)],
                         self.config.stroke_max[list(free)]], axis=-1).reshape(len(free), 2)

    def lambdas_from_q(self, q_r) -> np.ndarray:
        """Full prismatic positions λ, shape (..., 3), from q_r of shape (..., r); locked ones 0."""
        q = np.asarray(q_r, dtype=np.float64)
        r = self.redundancy
        if q.shape[-1:] != (r,) and not (r == 0 and q.size == 0):
            raise ValueError(f"q_r must have last axis r = {r} (free actuators "
                             f"{[i + 1 for i in self.free_actuators]}); got shape {q.shape}")
        lam = np.zeros(q.shape[:-1] + (3,))
        lam[..., list(self.free_actuators)] = q
        return lam

    # -- kinematics -----------------------------------------------------------------------------
    def platform_joints(self, poses) -> PlatformJoints:
        """Platform joints of poses ``(N, 3)``, computed once for callers that vary only λ.

        The optimizer evaluates many actuator settings at the same poses, so the trigonometry of
        the poses is paid once per path.
        """
        p = _as_batch("poses", poses, "(N, 3) = (x [m], y [m], phi [rad])").reshape(-1, 3)
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        pj = self.config.platform_joints
        rpx = pj[:, 0:1] * c - pj[:, 1:2] * s
        rpy = pj[:, 0:1] * s + pj[:, 1:2] * c
        return PlatformJoints(p[:, 0] + rpx, p[:, 1] + rpy, rpx, rpy)

    def chain_state(self, joints: PlatformJoints, lambdas) -> ChainState:
        """Chain geometry for platform joints and λ given chain first, ``(3, ...)``, broadcast.

        Closed form without trigonometry: with d = P - G and k = (l1² - l2² + |d|²) / (2|d|²),
        M - G = k d + σ h d⊥ where h = l1 sin γ / |d| and d⊥ = (d_y, -d_x); then the diagonal
        of B is (M - G) × (P - M) = σ h |d|².
        """
        lam = np.asarray(lambdas, dtype=np.float64)
        col = self._columns(max(lam.ndim, joints.px.ndim))
        dx = joints.px - (col["g0x"] + lam * col["ux"])
        dy = joints.py - (col["g0y"] + lam * col["uy"])
        d2 = dx * dx + dy * dy
        inv = 1.0 / np.maximum(d2, MIN_DISTANCE ** 2)
        kk = (col["l1sq_minus_l2sq"] + d2) * (0.5 * inv)
        h2 = col["l1sq"] * inv - kk * kk        # (l1 sin γ / |d|)²; >= 0 exactly when the chain reaches
        sh = np.sqrt(np.maximum(h2, 0.0))
        if self.config.mode_sign < 0:
            sh = -sh
        # P - M = (1 - k) d - σ h d⊥, written out so that M - G is never stored.
        w = 1.0 - kk
        ex = w * dx - sh * dy
        ey = w * dy + sh * dx
        ok = (h2 >= 0.0) & (d2 > MIN_DISTANCE ** 2) & ((lam >= col["stroke_min"]) & (lam <= col["stroke_max"]))
        return ChainState(dx, dy, d2, ex, ey, joints.rpx, joints.rpy, sh * d2, lam, ok.all(axis=0))

    @property
    def _consts(self) -> dict:
        """Per-chain constants of the closed-form chain geometry, (3,) each."""
        cfg = self.config
        u = cfg.rail_directions
        return {"g0x": cfg.base_joints[:, 0], "g0y": cfg.base_joints[:, 1], "ux": u[:, 0], "uy": u[:, 1],
                "l1sq": cfg.link1 ** 2, "l1sq_minus_l2sq": cfg.link1 ** 2 - cfg.link2 ** 2,
                "reach_max": cfg.link1 + cfg.link2, "reach_min": np.abs(cfg.link1 - cfg.link2),
                "stroke_min": cfg.stroke_min, "stroke_max": cfg.stroke_max}

    def _columns(self, ndim: int) -> dict:
        """:attr:`_consts` shaped (3, 1, ..., 1) to broadcast against ``ndim``-D chain-first arrays.

        Cached per ndim: the optimizer calls the criterion thousands of times per second.
        """
        cache = self.__dict__.setdefault("_columns_cache", {})
        if ndim not in cache:
            shape = (3,) + (1,) * (ndim - 1)
            cache[ndim] = {k: v.reshape(shape) for k, v in self._consts.items()}
        return cache[ndim]

    def state(self, poses, lambdas) -> ChainState:
        """:class:`ChainState` of poses ``(N, 3)`` and λ ``(N, 3)`` or ``(3,)``, for several results at once."""
        joints = self.platform_joints(poses)
        lam = _as_batch("lambdas", lambdas, "(N, 3) or (3,) = (lambda_1, lambda_2, lambda_3) [m]")
        n = joints.px.shape[1]
        if lam.ndim == 2 and lam.shape[0] not in (1, n):
            raise ValueError(f"lambdas has {lam.shape[0]} rows but poses has {n}; "
                             "give one row per pose or a single (3,) setting")
        return self.chain_state(joints, lam.T if lam.ndim == 2 else lam[:, None])

    def inverse_kinematics(self, poses, lambdas) -> IKSolution:
        """Active joint angles for poses ``(N, 3)`` and prismatic positions ``(N, 3)`` or ``(3,)``.

        Returns
        -------
        IKSolution
            ``theta`` (N, 3) in rad (NaN where infeasible) and ``feasible`` (N,) bool; unpacks
            as ``theta, feasible = robot.inverse_kinematics(...)``.
        """
        return self.ik_from_state(self.state(poses, lambdas))

    @staticmethod
    def ik_from_state(st: ChainState) -> IKSolution:
        """:meth:`inverse_kinematics` of a (N-pose) :class:`ChainState`."""
        theta = np.where(st.feasible[:, None], np.arctan2(st.mgy, st.mgx).T, np.nan)
        return IKSolution(theta, st.feasible.copy())

    def jacobians(self, poses, lambdas) -> Jacobians:
        """A and B of A ẋ_E = B θ̇, each (N, 3, 3); NaN where infeasible."""
        st = self.state(poses, lambdas)
        A = np.stack([st.ex, st.ey, st.rpx * st.ey - st.rpy * st.ex], axis=-1).transpose(1, 0, 2)
        n = A.shape[0]
        B = np.zeros((n, 3, 3))
        B[:, np.arange(3), np.arange(3)] = np.broadcast_to(st.b, (3, n)).T
        bad = ~st.feasible
        A[bad], B[bad] = np.nan, np.nan
        return Jacobians(A, B)

    def dexterity_and_det_from_state(self, st: ChainState) -> tuple[np.ndarray, np.ndarray]:
        """(1/κ(J_h), det M) for a :class:`ChainState`, each shape (...); f = 0 where infeasible or singular.

        See :func:`~prrr_planner.core.kinematics.criterion.dexterity_and_det` (the sign of det M is that
        of det A away from type-one singularities).
        """
        return criterion.dexterity_and_det(st, self.config.characteristic_length)

    def dexterity_from_state(self, st: ChainState) -> np.ndarray:
        """1/κ(J_h) for a :class:`ChainState`, 0 where infeasible or singular; shape (...).

        See :meth:`dexterity_and_det_from_state`, which also returns det(M).
        """
        return self.dexterity_and_det_from_state(st)[0]

    def dexterity(self, poses, lambdas) -> np.ndarray:
        """Dexterity f = 1/κ₂(J_h) ∈ [0, 1], shape (N,); 0 where infeasible or singular."""
        return self.dexterity_from_state(self.state(poses, lambdas))

    def _violation(self, st: ChainState) -> np.ndarray:
        """Reach and stroke violation summed over the chains, m, shape (...)."""
        col = self._columns(st.d2.ndim)
        d = np.sqrt(st.d2)
        v = (np.maximum(d - col["reach_max"], 0.0) + np.maximum(col["reach_min"] - d, 0.0)
             + np.maximum(st.lam - col["stroke_max"], 0.0) + np.maximum(col["stroke_min"] - st.lam, 0.0))
        return np.nan_to_num(v, nan=1e3).sum(axis=0)

    def objective_from_state(self, st: ChainState, side: float = 0.0) -> np.ndarray:
        """Criterion the optimizer maximises: f where feasible, minus the violation [m] elsewhere.

        The graded penalty leads an optimizer back to feasibility; it is always < 0, so any
        feasible setting beats any infeasible one.

        ``side`` = +1 or -1 accepts only configurations with that sign of det A (det M, see
        :meth:`dexterity_and_det_from_state`): the robot's side of the type-two singularities. A
        feasible configuration on the other side (or on a singularity, det M = 0) scores
        -(f + 1e-12) < 0, graded towards the singularity that separates it from the accepted side.
        ``side`` = 0 accepts both (the unconstrained criterion).
        """
        f, det = self.dexterity_and_det_from_state(st)
        if side != 0.0:
            wrong = st.feasible & ~(det * side > 0.0)
            if wrong.any():
                f = np.where(wrong, -(f + MIN_PENALTY), f)
        if st.feasible.all():
            return f
        return np.where(st.feasible, f, -np.maximum(self._violation(st), MIN_PENALTY))

    def objective(self, poses, lambdas, side: float = 0.0) -> np.ndarray:
        """:meth:`objective_from_state` for poses ``(N, 3)`` and λ ``(N, 3)`` or ``(3,)``."""
        return self.objective_from_state(self.state(poses, lambdas), side)

    def singularity_side(self, poses, lambdas) -> np.ndarray:
        """Sign of det A (+1, -1; 0 if infeasible or singular) for poses ``(N, 3)`` and λ; shape (N,).

        The sign the criterion compares (det M, see :meth:`dexterity_and_det_from_state`): a path
        planned with ``side`` = this sign at the robot's state lies in the robot's singularity-free
        region, and only such a path can be reached without crossing det A = 0.
        """
        st = self.state(poses, lambdas)
        f, det = self.dexterity_and_det_from_state(st)
        return np.where(st.feasible & (f > 0), np.sign(det), 0.0)

    def forward_kinematics(self, theta, lambdas, initial_pose, *, tol: float = 1e-12,
                           max_iterations: int = FK_MAX_ITERATIONS) -> FKSolution:
        """Platform pose for active angles θ (3,) rad and λ (3,) m, by Newton from a nearby pose.

        :func:`~prrr_planner.core.kinematics.forward.forward_kinematics` (the batch of one); ``tol`` bounds
        |‖P_i - M_i‖ - l_i2| in m.
        """
        return forward.forward_kinematics(self.config, theta, lambdas, initial_pose, tol=tol,
                                          max_iterations=max_iterations)

    def linkage(self, poses, lambdas, theta) -> Linkage:
        """G_i, M_i and P_i for poses ``(N, 3)``, λ ``(N, 3)`` or ``(3,)`` and θ ``(N, 3)`` rad.

        M_i comes from θ (the actuated angle), P_i from the pose: the two ends of link 2 agree
        (‖P_i - M_i‖ = l_i2) exactly when θ is the IK (or FK) of the pose.
        """
        cfg = self.config
        p = _as_batch("poses", poses, "(N, 3)").reshape(-1, 3)
        lam = np.broadcast_to(np.asarray(lambdas, dtype=np.float64), p.shape)
        th = np.broadcast_to(np.asarray(theta, dtype=np.float64), p.shape)
        g = cfg.base_joints[None] + lam[..., None] * cfg.rail_directions[None]
        m = g + cfg.link1[None, :, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)
        joints = self.platform_joints(p)
        return Linkage(g, m, np.stack([joints.px.T, joints.py.T], axis=-1))

    def forward_kinematics_batch(self, theta, lambdas, guess, *, tol: float = 1e-12,
                                 max_iterations: int = FK_MAX_ITERATIONS) -> FKBatch:
        """:meth:`forward_kinematics` for N configurations at once, each from its own initial pose.

        Parameters
        ----------
        theta, lambdas : (N, 3) active angles [rad] and prismatic positions [m].
        guess : (N, 3) initial poses; Newton converges to the assembly nearest each one, so a guess
            on the intended branch (e.g. the neighbouring waypoint's pose) keeps the branch.
        """
        return forward.forward_kinematics_batch(self.config, theta, lambdas, guess, tol=tol,
                                                max_iterations=max_iterations)

    # -- identity -----------------------------------------------------------------------------
    def geometry_hash(self) -> str:
        """SHA-256 over the geometry and working mode (not r): maps record and check it."""
        cfg = self.config
        payload = {
            "base_joints": cfg.base_joints.tolist(), "rail_angles": cfg.rail_angles.tolist(),
            "stroke_min": cfg.stroke_min.tolist(), "stroke_max": cfg.stroke_max.tolist(),
            "link1": cfg.link1.tolist(), "link2": cfg.link2.tolist(),
            "platform_joints": cfg.platform_joints.tolist(), "working_mode": cfg.working_mode,
            "characteristic_length": cfg.characteristic_length,
        }
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()
