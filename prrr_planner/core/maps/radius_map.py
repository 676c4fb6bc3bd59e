"""Alg. 1 of the paper: the radius map ρ_o over a workspace grid (Sec. III-A).

For every grid point o, ρ_o is the largest radius whose grid disc C(o, ρ) keeps the criterion within
ε of f(o, q) for every sampled actuator setting q ∈ Q_r. The criterion is computed once per sample
on the whole grid; discs then grow ring by ring for all points at once with shifted array
differences, so the cost is one array pass per ring offset instead of a loop per point.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..kinematics.robot import Robot
from .cover import disc_incidence, greedy_cover
from .grid import grid_axis, rings

KIND = "radius_map"
# The criterion identity every map records: bump the version when Robot.dexterity_from_state (or the
# feasibility rule) changes what f is; maps built by another criterion are refused with the rebuild command.
CRITERION = "dexterity 1/cond(J_h), J_h = diag(1, 1, L) A^-1 B"
CRITERION_VERSION = 1


@dataclass(frozen=True)
class RadiusMapSettings:
    """Parameters of Alg. 1.

    Attributes
    ----------
    delta : grid spacing δ, m (the minimal distance between trajectory points).
    epsilon : tolerance ε on |f(o', q) - f(o, q)|.
    samples : N_q, number of random actuator settings in Q_r.
    seed : seed of Q_r (numpy.random.default_rng).
    phi0 : platform orientation φ₀ of the grid, rad.
    max_radius : discs stop growing at this radius, m.
    workspace : ((x_min, x_max), (y_min, y_max)) in m, or None for the robot's workspace box.
    """

    delta: float = 0.005
    epsilon: float = 0.05
    samples: int = 64
    seed: int = 0
    phi0: float = 0.0
    max_radius: float = 0.05
    workspace: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self):
        checks = [(self.delta > 0, "delta must be > 0 m"), (self.epsilon > 0, "epsilon must be > 0"),
                  (int(self.samples) == self.samples and self.samples >= 1, "samples must be an integer >= 1"),
                  (self.max_radius >= self.delta, "max_radius must be >= delta"),
                  (np.isfinite(self.phi0), "phi0 must be finite")]
        for ok, message in checks:
            if not ok:
                raise ValueError(f"RadiusMapSettings: {message}")


class MapMeta:
    """What every map kind reads from its recorded ``meta``: grid spacing, ε, r, L, geometry and criterion."""

    meta: dict

    @property
    def delta(self) -> float:
        return float(self.meta["delta"])

    @property
    def epsilon(self) -> float:
        return float(self.meta["epsilon"])

    @property
    def redundancy(self) -> int:
        return int(self.meta["redundancy"])

    @property
    def characteristic_length(self) -> float:
        return float(self.meta["characteristic_length"])

    @property
    def geometry_hash(self) -> str:
        return str(self.meta["geometry_hash"])

    @property
    def criterion(self) -> tuple[str, int]:
        """(name, version) of the criterion that built the map."""
        return str(self.meta["criterion"]), int(self.meta["criterion_version"])


@dataclass(frozen=True, eq=False)
class RadiusMap(MapMeta):
    """The radius map and the workspace cover (Alg. 2), the public contract of map files.

    Attributes
    ----------
    x : (nx,) grid x coordinates, m.      y : (ny,) grid y coordinates, m.
    radius : (nx, ny) ρ_o in m; 0 outside the domain.
    domain : (nx, ny) bool, grid points feasible for every sample in Q_r.
    cover : (K, 2) int grid indices (ix, iy) of the workspace cover.
    meta : provenance (kind, format version, geometry hash, r, ε, δ, N_q, seed, φ₀, criterion, ...).
    """

    x: np.ndarray
    y: np.ndarray
    radius: np.ndarray
    domain: np.ndarray
    cover: np.ndarray
    meta: dict

    @property
    def phi0(self) -> float:
        return float(self.meta["phi0"])

    def points(self, index: np.ndarray) -> np.ndarray:
        """Grid coordinates (K, 2) in m of grid indices (K, 2)."""
        index = np.asarray(index)
        return np.column_stack([self.x[index[:, 0]], self.y[index[:, 1]]])


def sample_actuators(robot: Robot, samples: int, rng: np.random.Generator) -> np.ndarray:
    """Q_r: ``samples`` settings uniform in the stroke box of the free actuators, (N_q, r), m."""
    box = robot.stroke_bounds()
    return rng.uniform(box[:, 0], box[:, 1], size=(samples, len(box)))


def grid_poses(x: np.ndarray, y: np.ndarray, phi0: float) -> np.ndarray:
    """Poses (nx·ny, 3) of the grid at orientation φ₀, x major (the ravel order of (nx, ny) arrays)."""
    gx, gy = np.meshgrid(x, y, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, phi0)])


def criterion_grid(robot: Robot, x: np.ndarray, y: np.ndarray, phi0: float,
                   q_samples: np.ndarray) -> np.ndarray:
    """f(o, q) on the grid for every sample, shape (nx, ny, N_q); 0 where infeasible."""
    poses = grid_poses(x, y, phi0)
    joints = robot.platform_joints(poses)
    lam = robot.lambdas_from_q(q_samples)                       # (N_q, 3)
    f = np.empty((poses.shape[0], len(lam)))
    for k, lam_k in enumerate(lam):                             # one grid pass per sample
        f[:, k] = robot.dexterity_from_state(robot.chain_state(joints, lam_k[:, None]))
    return f.reshape(x.size, y.size, len(lam))


def feasible_grid(robot: Robot, x: np.ndarray, y: np.ndarray, phi0: float,
                  q_samples: np.ndarray) -> np.ndarray:
    """Grid points feasible for every sample, (nx, ny) bool: the map's domain."""
    joints = robot.platform_joints(grid_poses(x, y, phi0))
    ok = np.ones(x.size * y.size, dtype=bool)
    for lam_k in robot.lambdas_from_q(q_samples):
        ok &= robot.chain_state(joints, lam_k[:, None]).feasible
    return ok.reshape(x.size, y.size)


def _shifted(a: int, n: int) -> tuple[slice, slice]:
    """Slices (centre, neighbour) of an axis of length n for the offset a."""
    return (slice(0, n - a), slice(a, n)) if a >= 0 else (slice(-a, n), slice(0, n + a))


def radius_from_criterion(f: np.ndarray, domain: np.ndarray, delta: float, epsilon: float,
                          max_radius: float, *, progress: Callable[[int, int], None] | None = None
                          ) -> np.ndarray:
    """ρ_o for every grid point from the criterion grid ``f`` (nx, ny, N_q), m.

    A ring passes for o when every offset lands on a domain point o' with
    max_q |f(o', q) - f(o, q)| ≤ ε; ρ_o is the radius of the last ring before the first failure
    (0 if the first ring fails, ``max_radius`` at most). Points outside the domain get 0.
    ``progress(done, total)`` is called after each ring.
    """
    nx, ny = domain.shape
    radius = np.zeros((nx, ny))
    alive = domain.copy()
    ring_list = rings(delta, max_radius)
    for i, ring in enumerate(ring_list):
        if not alive.any():
            break
        passes = np.ones((nx, ny), dtype=bool)
        done = set()
        for a, b in ring.offsets.tolist():
            if (a, b) in done:
                continue
            done.update({(a, b), (-a, -b)})
            # |f(o + s) - f(o)| is symmetric in o and o + s: one difference serves s and -s.
            (cx, nx_), (cy, ny_) = _shifted(a, nx), _shifted(b, ny)
            ok = (np.abs(f[nx_, ny_] - f[cx, cy]).max(axis=-1) <= epsilon) & domain[nx_, ny_] & domain[cx, cy]
            fwd = np.zeros((nx, ny), dtype=bool)
            fwd[cx, cy] = ok                  # o = centre, neighbour at o + s
            bwd = np.zeros((nx, ny), dtype=bool)
            bwd[nx_, ny_] = ok                # o = neighbour, its neighbour at o - s
            passes &= fwd & bwd
        alive &= passes
        radius[alive] = ring.radius
        if progress is not None:
            progress(i + 1, len(ring_list))
    return radius


def build_radius_map(robot: Robot, settings: RadiusMapSettings = RadiusMapSettings(), *,
                     progress: Callable[[str, int, int], None] | None = None) -> RadiusMap:
    """Alg. 1 (radius map) and Alg. 2 (workspace cover) for ``robot`` with its redundancy r.

    ``progress(stage, done, total)`` reports the stages 'criterion', 'radius' and 'cover'.
    """
    box = robot.config.workspace if settings.workspace is None else np.asarray(settings.workspace)
    x = grid_axis(box[0][0], box[0][1], settings.delta)
    y = grid_axis(box[1][0], box[1][1], settings.delta)
    rng = np.random.default_rng(settings.seed)
    q = sample_actuators(robot, settings.samples, rng)

    def report(stage):
        return None if progress is None else (lambda done, total: progress(stage, done, total))

    if progress:
        progress("criterion", 0, 1)
    f = criterion_grid(robot, x, y, settings.phi0, q)
    domain = feasible_grid(robot, x, y, settings.phi0, q)
    if progress:
        progress("criterion", 1, 1)
    radius = radius_from_criterion(f, domain, settings.delta, settings.epsilon, settings.max_radius,
                                   progress=report("radius"))
    incidence = disc_incidence(radius, domain, settings.delta)
    # The numpy reference: it reports progress per pick (the build is offline).
    chosen = greedy_cover(incidence, progress=report("cover"), compiled=False).chosen    # flat grid indices
    cover = np.column_stack(np.unravel_index(chosen, domain.shape)).astype(np.int64).reshape(-1, 2)
    meta = map_meta(robot, settings)
    return RadiusMap(x, y, radius, domain, cover, meta)


def map_meta(robot: Robot, settings: RadiusMapSettings) -> dict:
    """Provenance recorded in a map file (the geometry hash ties it to ``robot.yaml``)."""
    return {
        "kind": KIND, "geometry_hash": robot.geometry_hash(),
        "redundancy": robot.redundancy,
        "free_actuators": [i + 1 for i in robot.free_actuators],
        "epsilon": settings.epsilon, "delta": settings.delta, "samples": int(settings.samples),
        "seed": int(settings.seed), "phi0": settings.phi0, "max_radius": settings.max_radius,
        "working_mode": robot.config.working_mode,
        "characteristic_length": robot.config.characteristic_length,
        "criterion": CRITERION, "criterion_version": CRITERION_VERSION,
    }
