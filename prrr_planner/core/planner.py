"""The planner facade: a path in, one singularity-free actuator setting q_r and a joint path out.

``RedundancyPlanner(robot, radius_map, settings).plan(poses)`` resamples the path (X_D), picks the
optimization points from the map (Sec. III-B), maximises F(O, q_r) with SPSO-2011 (with the
early-terminating fitness of Sec. III-C for the 'c/…' variants) and always checks the result on
every trajectory point. It never raises on bad input: the :class:`Plan` says what is wrong.
``plan(poses, start)`` accepts only q_r that keep the whole path on the robot's side of the type-two
singularities (the sign of det A at ``start``): the best setting this robot can get to.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from . import jit
from .kinematics.compiled import inverse_kinematics_rows, singularity_side
from .kinematics.geometry import check_side, kernel_geometry, warm_up_geometry
from .kinematics.robot import Robot
from .maps.map_file import check_map, load_map
from .maps.path_cover import PathCoverer, resample_path
from .maps.radius_map import RadiusMap
from .optimize import spso_compiled
from .optimize.fitness import PathObjective
from .optimize.fitness_compiled import criterion_matrix, point_arrays
from .optimize.spso import spso
from .optimize.variants import VARIANTS


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of :class:`RedundancyPlanner` (units: s, m, rad).

    Attributes
    ----------
    variant : 'u/s', 'c/s', 'u/m' or 'c/m' — unchanged (u) or early-terminating (c) fitness over
        all trajectory points (s) or the map's optimization points (m).
    swarm_size : SPSO particles S.
    max_evaluations : FE budget per plan (one FE = one f at one (point, q_r) pair).
    time_budget : wall-clock budget of the optimizer, s (online default 50 ms); None for none.
    stagnation : stop after this many iterations without the best F improving by > stagnation_tol
        (defaults 8 and 0.01 = ε/5 of the shipped maps: a smaller gain is below what the map's ε
        guarantee resolves; the measurement behind the default is in docs/benchmark.md).
    target : stop once F reaches this value (benchmarks use the known best); None for none.
    seed : seed of the optimizer's numpy Generator; the same seed gives the same plan.
    phi_tolerance : trajectory points turned more than this from the map's φ₀ are optimization points.
    min_dexterity : plans whose F over the whole path is below this are refused.
    stroke_margin : q_r keeps this far inside both ends of every free actuator's stroke, m (robot.yaml
        ``stroke``): the optimizer searches the strokes shrunk by it, and the reconfiguration's search
        samples the λ within them too. 5 mm by default: room for a real servo's following error,
        overshoot and homing repeatability before its end stop. The motion check still enforces the
        strokes themselves. 0 plans on the whole strokes.
    max_poses : longest accepted input path (poses), to bound the work per request.
    max_path_length : longest accepted path, m (100 m = 20,000 trajectory points at δ = 5 mm); bounds
        the resampled path, and with it the path cover's memory and time, whatever the pose count.
    spacing : resampling spacing of the path, m; None for the map's δ.
    block_growth : how the early-terminating fitness walks the points (see PathObjective): blocks of
        1, g, g², ... points (default 4), or None for the worst point and then all others. Only the
        numpy reference reads it: the compiled kernels walk one point at a time, as the paper does.
    compiled : run the compiled kernels (core/kernels.py, numba) when numba is available; they give
        the same q_r, FEs and iterations as the numpy reference with ``block_growth=1``. False, or
        numba missing (one warning), runs the numpy reference.
    """

    variant: str = "c/m"
    swarm_size: int = 40
    max_evaluations: int = 50_000
    time_budget: float | None = 0.05
    stagnation: int | None = 8
    stagnation_tol: float = 1e-2
    target: float | None = None
    seed: int | None = 0
    phi_tolerance: float = 1e-3
    min_dexterity: float = 0.0
    stroke_margin: float = 0.005
    max_poses: int = 10_000
    max_path_length: float = 100.0
    spacing: float | None = None
    block_growth: int | None = 4
    compiled: bool = True

    def __post_init__(self):
        problems = []
        if self.variant not in VARIANTS:
            problems.append(f"variant must be one of {tuple(VARIANTS)}, got {self.variant!r}")
        if int(self.swarm_size) != self.swarm_size or self.swarm_size < 2:
            problems.append(f"swarm_size must be an integer >= 2, got {self.swarm_size!r}")
        if int(self.max_evaluations) != self.max_evaluations or self.max_evaluations < 1:
            problems.append(f"max_evaluations must be a positive integer, got {self.max_evaluations!r}")
        if self.time_budget is not None and not self.time_budget > 0:
            problems.append(f"time_budget must be > 0 s or None, got {self.time_budget!r}")
        if self.stagnation is not None and (int(self.stagnation) != self.stagnation or self.stagnation < 1):
            problems.append(f"stagnation must be a positive integer or None, got {self.stagnation!r}")
        if not 0.0 <= self.min_dexterity <= 1.0:
            problems.append(f"min_dexterity must be in [0, 1], got {self.min_dexterity!r}")
        if not (self.stroke_margin >= 0 and np.isfinite(self.stroke_margin)):
            problems.append(f"stroke_margin must be a finite length >= 0 m, got {self.stroke_margin!r}")
        if not self.phi_tolerance >= 0:
            problems.append(f"phi_tolerance must be >= 0 rad, got {self.phi_tolerance!r}")
        if int(self.max_poses) != self.max_poses or self.max_poses < 2:
            problems.append(f"max_poses must be an integer >= 2, got {self.max_poses!r}")
        if not self.max_path_length > 0 or not np.isfinite(self.max_path_length):
            problems.append(f"max_path_length must be a finite length > 0 m, got {self.max_path_length!r}")
        if self.spacing is not None and not self.spacing > 0:
            problems.append(f"spacing must be > 0 m or None, got {self.spacing!r}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class Plan:
    """Result of :meth:`RedundancyPlanner.plan`.

    Attributes
    ----------
    q_r : (r,) positions of the free prismatic actuators, m.
    lambdas : (3,) all prismatic positions (locked ones 0), m.
    objective : F over *all* trajectory points at q_r (the safety check, always computed); planned with
        a start state, points on the other side of the type-two singularities count as < 0.
    reduced_objective : F over the optimization points the optimizer used.
    evaluations : FEs spent by the optimizer (the safety check's M FEs not included).
    iterations : SPSO iterations.      elapsed_s : wall time of the whole plan, s.
    optimization_points : (K, 3) poses the optimizer evaluated (x, y, φ).
    trajectory_points : (M, 3) the resampled path X_D.
    theta : (M, 3) active joint angles along X_D at ``lambdas``, rad.
    variant : the variant used.       success : the plan is safe to execute.
    message : why not, or a summary.
    optimization_radii : (K,) disc radius ρ of each optimization point, m (0 for trajectory points).
    """

    q_r: np.ndarray
    lambdas: np.ndarray
    objective: float
    reduced_objective: float
    evaluations: int
    iterations: int
    elapsed_s: float
    optimization_points: np.ndarray
    trajectory_points: np.ndarray
    theta: np.ndarray
    variant: str
    success: bool
    message: str
    optimization_radii: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)


class RedundancyPlanner:
    """Plans q_r for paths of one robot with one radius map.

    Parameters
    ----------
    robot : the robot, with the redundancy r the map was built for.
    radius_map : the map (see :func:`~prrr_planner.core.maps.map_file.load_map`).
    settings : :class:`PlannerSettings`.
    """

    def __init__(self, robot: Robot, radius_map: RadiusMap, settings: PlannerSettings = PlannerSettings(), *,
                 coverer: PathCoverer | None = None):
        if radius_map.redundancy != robot.redundancy:
            raise ValueError(f"the map is for r = {radius_map.redundancy}, the robot uses r = {robot.redundancy}")
        if robot.redundancy < 1:
            raise ValueError("the planner needs at least one redundant actuator (r >= 1)")
        self.robot = robot
        self.map = radius_map
        self.settings = settings
        # The one decision for compiled kernels or the numpy reference, passed to every kernel user
        # (the warning that numba is missing comes with the first plan, see plan()).
        self.compiled = compiled = bool(settings.compiled and jit.available())
        usable = (coverer is not None and coverer.map is radius_map
                  and coverer.phi_tolerance == settings.phi_tolerance and coverer.compiled == compiled)
        self.coverer = coverer if usable else PathCoverer(radius_map, settings.phi_tolerance, compiled=compiled)

    @classmethod
    def from_files(cls, robot_yaml, map_npz, **settings) -> RedundancyPlanner:
        """Load ``robot.yaml`` and a map file (its r decides the redundancy) and build a planner.

        ``settings`` are :class:`PlannerSettings` fields, e.g. ``variant='c/m', seed=1, time_budget=0.05``.
        """
        robot = Robot.from_yaml(robot_yaml)
        radius_map = load_map(map_npz, robot_yaml=str(robot_yaml))        # read once: its r decides the robot's
        robot = robot.with_redundancy(radius_map.redundancy)
        check_map(radius_map, map_npz, robot, robot_yaml=str(robot_yaml))
        return cls(robot, radius_map, PlannerSettings(**settings))

    @staticmethod
    def warm_up() -> float:
        """Compile (first start) or load from the cache (later starts) every kernel the planner runs.

        Call it once before a real-time loop starts; afterwards the first plan is as fast as the rest.
        The inputs have the types of real calls, so no kernel compiles again later.

        Returns
        -------
        float
            Seconds it took (0.0 without numba).
        """
        if not jit.available():
            return 0.0
        from .execution import motion_check, reconfiguration, stop_compiled, timing
        from .maps import cover, path_cover
        t0 = time.perf_counter()
        spso_compiled.warm_up()
        # The plan's check of its trajectory points and its start side (_check_points, start_side).
        geo, pts = warm_up_geometry(), tuple(np.full((3, 2), 0.5) for _ in range(4))
        criterion_matrix(np.zeros((1, 1)), np.array([0], dtype=np.int64), geo, 0.0, *pts)
        inverse_kinematics_rows(np.zeros((2, 3)), np.zeros((2, 3)), geo)
        singularity_side(0.5, 0.5, 0.0, (0.0, 0.0, 0.0), geo)
        reconfiguration.warm_up()
        cover.warm_up()
        path_cover.warm_up()
        motion_check.warm_up()
        timing.warm_up()
        stop_compiled.warm_up()
        return time.perf_counter() - t0

    def with_settings(self, **changes) -> RedundancyPlanner:
        """A planner sharing robot, map and disc queries, with some settings changed."""
        return RedundancyPlanner(self.robot, self.map, dataclasses.replace(self.settings, **changes),
                                 coverer=self.coverer)

    # ------------------------------------------------------------------------------------------
    def _refuse(self, message: str, start: float, trajectory=None, **partial) -> Plan:
        r = self.robot.redundancy
        traj = np.zeros((0, 3)) if trajectory is None else trajectory
        fields = {"q_r": np.full(r, np.nan), "lambdas": np.full(3, np.nan), "objective": float("nan"),
                  "reduced_objective": float("nan"), "evaluations": 0, "iterations": 0,
                  "optimization_points": np.zeros((0, 3)), "trajectory_points": traj,
                  "theta": np.full((len(traj), 3), np.nan)}
        fields.update(partial)
        return Plan(**fields, elapsed_s=time.perf_counter() - start, variant=self.settings.variant,
                    success=False, message=message)

    def validate(self, poses) -> tuple[np.ndarray | None, str]:
        """Check an input path; returns (poses (N, 3), '') or (None, reason)."""
        try:
            p = np.asarray(poses, dtype=np.float64)
        except (TypeError, ValueError):
            return None, "path is not numeric: give poses as an (N, 3) array of x [m], y [m], phi [rad]"
        if p.ndim != 2 or p.shape[1] != 3:
            return None, f"path must have shape (N, 3) = (x, y, phi); got shape {p.shape}"
        if len(p) == 0:
            return None, "path is empty"
        if len(p) > self.settings.max_poses:
            return None, f"path has {len(p)} poses, more than the maximum of {self.settings.max_poses}"
        bad = ~np.isfinite(p).all(axis=1)
        if bad.any():
            return None, f"path has non-finite values (NaN or inf) at pose {int(np.argmax(bad))}"
        if len(p) < 2 or np.all(np.linalg.norm(p - p[0], axis=1) == 0):
            return None, "path needs at least two distinct poses"
        length = float(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum())
        if length > self.settings.max_path_length:
            spacing = self.settings.spacing or self.map.delta
            return None, (f"path is {length:.1f} m long, more than max_path_length = "
                          f"{self.settings.max_path_length:g} m (it would resample to about "
                          f"{length / spacing:,.0f} trajectory points); split it into shorter paths")
        (x0, x1), (y0, y1) = self.robot.config.workspace
        outside = (p[:, 0] < x0) | (p[:, 0] > x1) | (p[:, 1] < y0) | (p[:, 1] > y1)
        if outside.any():
            i = int(np.argmax(outside))
            return None, (f"pose {i} at ({p[i, 0]:.3f}, {p[i, 1]:.3f}) m is outside the workspace "
                          f"x in [{x0}, {x1}], y in [{y0}, {y1}] m")
        return p, ""

    def plan_motion(self, poses, start, motion=None):
        """Plan ``poses`` (N, 3) and the motion to execute it from ``start``, checked as executed.

        ``start`` is a :class:`~prrr_planner.core.motion.RobotState` (where the robot is when the
        motion begins), ``motion`` a :class:`~prrr_planner.core.motion.MotionSettings`; returns a
        :class:`~prrr_planner.core.motion.Motion`. Never raises on a bad path.
        """
        from .motion import MotionSettings, plan_motion
        return plan_motion(self, poses, start, MotionSettings() if motion is None else motion)

    def resample(self, poses) -> np.ndarray:
        """The trajectory points X_D (M, 3) of a path (N, 3): yaw unwrapped, steps ≤ δ in (x, y, L·φ)."""
        return resample_path(poses, self.settings.spacing or self.map.delta, self.robot.config.characteristic_length)

    def start_side(self, state) -> float:
        """Sign of det A (+1.0 or -1.0) of the robot at ``state`` (a RobotState: pose and λ = joints[:3]).

        0.0 if that state is unreachable or singular (the robot is on no side).
        """
        pose = np.asarray(state.pose, dtype=np.float64).reshape(1, 3)
        lam = np.asarray(state.joints, dtype=np.float64)[:3]
        if self.compiled:
            x, y, phi = (float(v) for v in pose[0])
            return float(singularity_side(x, y, phi, (float(lam[0]), float(lam[1]), float(lam[2])),
                                          kernel_geometry(self.robot)))
        return float(self.robot.singularity_side(pose, lam)[0])

    def search_box(self) -> np.ndarray:
        """(r, 2) the box of q_r the optimizer searches: the free actuators' strokes, ``stroke_margin`` inside, m."""
        box = self.robot.stroke_bounds()
        return np.column_stack([box[:, 0] + self.settings.stroke_margin, box[:, 1] - self.settings.stroke_margin])

    def _no_room(self) -> str:
        """Why the stroke margin leaves no q_r to search ('' if it leaves some)."""
        box, strokes = self.search_box(), self.robot.stroke_bounds()
        for i, chain in enumerate(self.robot.free_actuators):
            if box[i, 0] > box[i, 1]:
                return (f"stroke_margin = {self.settings.stroke_margin:g} m leaves no room in the stroke of "
                        f"{self.robot.config.joint_names[chain]} [{strokes[i, 0]:g}, {strokes[i, 1]:g}] m "
                        "(at most half the shortest stroke)")
        return ""

    def _optimization_points(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(optimization points (K, 3), their radii ρ (K,), m): the map's cover (Sec. III-B) or every point."""
        if not VARIANTS[self.settings.variant].reduced_points:
            return X, np.zeros(len(X))
        cover = self.coverer.cover(X)
        points = cover.optimization_points
        return points, np.where(cover.from_map, self.coverer.radius_at(points), 0.0)

    def _optimize(self, points: np.ndarray, side: float, started: float):
        """SPSO-2011 over q_r on ``points`` (compiled or the numpy reference), within what is left of the budget."""
        s = self.settings
        early = VARIANTS[s.variant].early_termination
        budget = None if s.time_budget is None else max(s.time_budget - (time.perf_counter() - started), 1e-4)
        stops = {"swarm_size": s.swarm_size, "max_evaluations": s.max_evaluations, "time_budget": budget,
                 "stagnation": s.stagnation, "stagnation_tol": s.stagnation_tol,
                 "target": None if s.target is None else -s.target, "rng": np.random.default_rng(s.seed)}
        if s.compiled and not self.compiled:
            jit.use_compiled(True)                 # numba is missing: one warning for the package
        if self.compiled:
            return spso_compiled.optimize_path(self.robot, points, early=early, side=side, bounds=self.search_box(),
                                               **stops)
        objective = PathObjective(self.robot, points, early=early, block_growth=s.block_growth, side=side)
        return spso(objective, self.search_box(), bounded=objective.bounded, **stops)

    def _check_points(self, X: np.ndarray, q: np.ndarray, lam: np.ndarray,
                      side: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(criterion (M,), θ (M, 3) rad, reachable (M,)) of q_r at the trajectory points X (M, 3).

        The criterion as the optimizer reads it (:meth:`Robot.objective_from_state` with ``side``), θ by IK.
        Compiled: the optimizer's own criterion kernel and the IK kernel, bitwise the numpy forms (one chain
        state for both), in two calls instead of some forty numpy ones.
        """
        if self.compiled:
            geo, free = kernel_geometry(self.robot), np.asarray(self.robot.free_actuators, dtype=np.int64)
            values = criterion_matrix(np.ascontiguousarray(q, dtype=np.float64).reshape(1, -1), free, geo,
                                      check_side(side), *point_arrays(self.robot, X))[0]
            X = np.ascontiguousarray(X, dtype=np.float64)
            theta, feasible = inverse_kinematics_rows(X, np.ascontiguousarray(np.broadcast_to(lam, X.shape)), geo)
            return values, theta, feasible
        state = self.robot.state(X, lam)
        theta, feasible = self.robot.ik_from_state(state)
        return self.robot.objective_from_state(state, side), theta, feasible

    def plan(self, poses, start=None) -> Plan:
        """Plan q_r for a path of poses (N, 3) = (x [m], y [m], φ [rad]); never raises on bad input.

        Parameters
        ----------
        poses : (N, 3) the path.
        start : the robot's current :class:`~prrr_planner.core.motion.RobotState`, or None. Given, only
            q_r that put every optimization and trajectory point on the robot's side of the type-two
            singularities (the sign of det A at ``start.pose`` and λ = ``start.joints[:3]``) are
            accepted: a setting on the other side cannot be reached without crossing det A = 0, so it
            is penalised like an infeasible one (see :meth:`Robot.objective_from_state`). None plans
            over both sides, as the paper does.
        """
        start_time = time.perf_counter()
        s = self.settings
        p, reason = self.validate(poses)
        if p is None:
            return self._refuse(reason, start_time)
        reason = self._no_room()
        if reason:
            return self._refuse(reason, start_time)
        side = 0.0
        if start is not None:
            side = self.start_side(start)
            if side == 0.0:
                return self._refuse("the robot's start state is unreachable or at a singularity (det A = 0 or "
                                    "dexterity 0): it is on no side of the type-two singularities to plan on; "
                                    "move it to a regular configuration first", start_time)
        start = start_time
        X = self.resample(p)
        points, radii = self._optimization_points(X)
        result = self._optimize(points, side, start)
        q = result.x
        lam = self.robot.lambdas_from_q(q)
        reduced = -result.value
        # The safety check on every trajectory point, whatever the variant.
        values, theta, feasible = self._check_points(X, q, lam, side)
        full = float(values.min())
        common = {"q_r": q, "lambdas": lam, "objective": full, "reduced_objective": reduced,
                  "evaluations": result.evaluations, "iterations": result.iterations,
                  "optimization_points": points, "trajectory_points": X, "theta": theta}
        if not feasible.all():
            i = int(np.argmax(~feasible))
            return self._refuse(f"no actuator setting found that reaches every pose: pose {i} of the "
                                f"resampled path at ({X[i, 0]:.3f}, {X[i, 1]:.3f}) m is unreachable "
                                f"(best setting q_r = {np.round(q, 4).tolist()} m)", start, X, **common)
        if full < 0.0:
            i = int(np.argmin(values))
            return self._refuse(f"no actuator setting found that keeps the path on the robot's side of the "
                                f"type-two singularities (det A of the robot's sign): pose {i} of the resampled "
                                f"path at ({X[i, 0]:.3f}, {X[i, 1]:.3f}) m is across one (best setting q_r = "
                                f"{np.round(q, 4).tolist()} m)", start, X, **common)
        if full < s.min_dexterity:
            return self._refuse(f"best dexterity along the path {full:.4f} is below the minimum "
                                f"{s.min_dexterity:.4f}", start, X, **common)
        message = (f"F = {full:.4f} over {len(X)} trajectory points ({len(points)} optimization points), "
                   f"{result.evaluations} FEs, {result.iterations} iterations: {result.message}")
        return Plan(**common, elapsed_s=time.perf_counter() - start, variant=s.variant, success=True,
                    message=message, optimization_radii=radii)
