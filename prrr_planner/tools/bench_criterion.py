"""Core micro-benchmarks on one core: criterion evaluations per second, and the path cover of Sec. III-B."""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.resources import default_robot_yaml


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robot", default=str(default_robot_yaml()))
    parser.add_argument("--batch", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    robot = Robot.from_yaml(args.robot)
    rng = np.random.default_rng(args.seed)
    (x0, x1), (y0, y1) = robot.config.workspace
    n = args.batch
    poses = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(-0.3, 0.3, n)])
    lambdas = rng.uniform(robot.config.stroke_min, robot.config.stroke_max, (n, 3))
    robot.dexterity(poses, lambdas)  # warm-up
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        f = robot.dexterity(poses, lambdas)
        times.append(time.perf_counter() - t0)
    best, median = min(times), float(np.median(times))
    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    print(f"batch {n:,} (pose, lambda) pairs, {args.repeats} repeats, OMP_NUM_THREADS={threads}, "
          f"{(f > 0).mean():.1%} feasible")
    print(f"median {median * 1e3:.1f} ms -> {n / median:,.0f} evaluations/s; "
          f"best {best * 1e3:.1f} ms -> {n / best:,.0f} evaluations/s")
    print("target >= 1,000,000 evaluations/s (paper's Matlab: ~6,700/s)")
    bench_compiled(robot, poses[:1000], lambdas[:200], args.repeats)
    bench_cover(args.repeats)
    return 0


def bench_compiled(robot: Robot, points: np.ndarray, lambdas: np.ndarray, repeats: int) -> None:
    """The compiled criterion (core/kernels.py), one (point, λ) pair at a time as the fitness calls it."""
    from prrr_planner.core import jit
    from prrr_planner.core.optimize import fitness_compiled
    from prrr_planner.core.planner import RedundancyPlanner

    if not jit.available():
        print("compiled criterion: numba missing")
        return
    RedundancyPlanner.warm_up()
    objective = fitness_compiled.CompiledObjective(robot.with_redundancy(3), points)
    q = lambdas[:, list(robot.with_redundancy(3).free_actuators)]
    objective.criterion(q)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        objective.criterion(q)
        times.append(time.perf_counter() - t0)
    n = len(points) * len(q)
    print(f"compiled criterion, {n:,} pairs: median {np.median(times) / n * 1e9:.0f} ns per evaluation, "
          f"best {min(times) / n * 1e9:.0f} ns")


def bench_cover(repeats: int) -> None:
    """Resampling and path cover of a 220-point circle (r = 0.175 m) with each shipped map."""
    from prrr_planner.core.planner import RedundancyPlanner
    from prrr_planner.resources import default_map, default_robot_yaml
    from prrr_planner.tools.paths import circle

    for r in (1, 2, 3):
        planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(r))
        coverer = planner.coverer
        path = circle((0.6, 0.45), 0.175, 220)
        X = planner.resample(path)
        coverer.cover(X)
        t_res, t_cov = [], []
        for _ in range(10 * repeats):
            t0 = time.perf_counter()
            X = planner.resample(path)
            t1 = time.perf_counter()
            cov = coverer.cover(X)
            t_cov.append(time.perf_counter() - t1)
            t_res.append(t1 - t0)
        print(f"path cover, r = {r}: {len(X)} trajectory points -> {len(cov.optimization_points)} optimization "
              f"points; resampling {np.median(t_res) * 1e3:.3f} ms, cover {np.median(t_cov) * 1e3:.3f} ms (median)")
    print("target: cover <= 1 ms for a 220-point path (issue 10: <= 0.2 ms)")


if __name__ == "__main__":
    raise SystemExit(main())
