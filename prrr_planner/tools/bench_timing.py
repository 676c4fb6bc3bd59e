"""Time-optimal timing (issue 16) on planned joint paths and on the planner's motions: limits at 1 kHz, speed.

Timing mode (default): for r = 3, random 221-point circles (radius 0.175 m) and the demo paths, each is
planned with ``RedundancyPlanner.from_files`` and its joint path (λ fixed, θ along the trajectory points)
timed by ``core/execution/timing.time_optimal`` under the joint limits of the shipped robot.yaml
(``joint_limits``), without a Cartesian speed maximum (the joints' box limits alone, the problem toppra
solves). Jerk limits apply only with ``--jerk`` (``--max-jerk`` sets others). Prints per path family the
largest |v| / v_max and |a| / a_max of the quintics sampled at 1 kHz (and |jerk| / j_max), the duration
over toppra's (velocity and acceleration limits only, so with jerk limits the ratio is the price of the
jerk bound; same spline, 4x grid points), the slow-down rounds and the timing wall time p50 / p95,
compiled and numpy.

Motions mode (``--motions``): the full motions the planner builds, ``planner.plan_motion(path,
RobotState.at_rest(robot))`` for the same circles and the demo paths (robot.yaml's limits, jerk
included, default MotionSettings), each ``motion.trajectory.sample(t)`` at 1 kHz against the limits:
max |v| / v_max and |a| / a_max over all motions, and the motions refused with their reasons.

    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_timing --cases 50
    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_timing --cases 50 --jerk
    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_timing --cases 50 --motions
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from prrr_planner.core.execution import timing as tm
from prrr_planner.core.kinematics.limits import JointLimits, parse_joint_limits
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools.bench_plan import feasible_circles
from prrr_planner.tools.paths import circle, figure_eight


def bench_limits(shipped: JointLimits, jerk: bool, max_jerk: tuple[float, float] | None = None) -> JointLimits:
    """robot.yaml's limits; without ``jerk`` no jerk limits.

    ``max_jerk`` (revolute rad/s³, prismatic m/s³) replaces the shipped jerks.
    """
    data = shipped.to_mapping()
    for name, entry in data.items():
        if not jerk:
            entry.pop("max_jerk", None)
            entry["has_jerk_limits"] = False
        elif max_jerk is not None:
            entry["has_jerk_limits"] = True
            entry["max_jerk"] = float(max_jerk[1] if name.startswith("prismatic") else max_jerk[0])
    return parse_joint_limits(data, shipped.joint_names)


def demo_paths() -> dict[str, np.ndarray]:
    """The three paths ``prrr_planner.tools.demo`` sends (built there inside its ROS loop)."""
    turning = circle((0.6, 0.45), 0.1, 200)
    turning[:, 2] = 0.4 * np.sin(np.linspace(0.0, 2.0 * np.pi, len(turning)))
    return {"demo circle r 0.15": circle((0.6, 0.45), 0.15, 200),
            "demo figure-eight": figure_eight((0.6, 0.5), 0.1, 200),
            "demo turning circle": turning}


def joint_path(plan) -> np.ndarray:
    lam = np.broadcast_to(plan.lambdas, (len(plan.theta), 3))
    return np.hstack([lam, np.unwrap(plan.theta, axis=0)])


def sample_peaks(timing, rate: float = 1000.0) -> np.ndarray:
    """(3, 6) largest |v|, |a|, |jerk| of the quintics sampled at ``rate`` (scipy-free, coefficients by solve)."""
    t = np.r_[np.arange(0.0, timing.duration, 1.0 / rate), timing.duration]
    times, q, v, a = timing.times, timing.positions, timing.velocities, timing.accelerations
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    T = np.diff(times)[seg][:, None]
    tau = (t - times[seg])[:, None] / T
    V0, A0, b3, b4, b5 = tm.quintic_coefficients(T, q[seg], v[seg], a[seg], q[seg + 1], v[seg + 1], a[seg + 1])
    d1 = V0 + tau * (A0 + tau * (3 * b3 + tau * (4 * b4 + tau * 5 * b5)))
    d2 = A0 + tau * (6 * b3 + tau * (12 * b4 + tau * 20 * b5))
    d3 = 6 * b3 + tau * (24 * b4 + tau * 60 * b5)
    return np.stack([np.abs(d1 / T).max(0), np.abs(d2 / T ** 2).max(0), np.abs(d3 / T ** 3).max(0)])


def toppra_duration(q, s, lim) -> float:
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    path = ta.SplineInterpolator(s, q, bc_type="natural")
    vlim = np.stack([-lim.max_velocity, lim.max_velocity], axis=1)
    alim = np.stack([-lim.max_acceleration, lim.max_acceleration], axis=1)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
                       path, gridpoints=np.linspace(0.0, s[-1], 4 * len(s)), parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0, 0).duration


def wall_ms(q, lim, compiled: bool, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        tm.time_optimal(q, lim, compiled=compiled)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def report(name: str, rows: list[dict]) -> None:
    share = np.max([r["share"] for r in rows], axis=0)
    ratio = np.array([r["ratio"] for r in rows])
    c = np.concatenate([r["compiled"] for r in rows])
    n = np.concatenate([r["numpy"] for r in rows]) if rows[0]["numpy"] else np.array([np.nan])
    numpy_p50 = f"{np.percentile(n, 50):.0f} ms" if np.isfinite(n).all() else "-"
    rounds = [r["rounds"] for r in rows]
    print(f"{name:22s} {len(rows):3d} paths  max|v|/vmax {share[0]:.4f}  max|a|/amax {share[1]:.4f}  "
          f"max|j|/jmax {share[2]:.4f}  duration/toppra median {np.median(ratio):.4f} max {ratio.max():.4f}  "
          f"rounds median {np.median(rounds):.0f} max {max(rounds)}  "
          f"compiled p50 {np.percentile(c, 50):.2f} p95 {np.percentile(c, 95):.2f} ms  "
          f"numpy p50 {numpy_p50}")


def bench_timing(planner: RedundancyPlanner, families: dict, lim: JointLimits, args) -> None:
    """The timing alone on each plan's joint path, against the limits and toppra."""
    top = np.stack([lim.max_velocity, lim.max_acceleration, lim.max_jerk])
    tm.time_optimal(np.linspace(np.zeros(6), np.ones(6), 5), lim)          # compile (or load the cache)
    for name, paths in families.items():
        rows = []
        for path in paths:
            plan = planner.plan(path)
            if not plan.success:
                print(f"{name}: plan refused ({plan.message})")
                continue
            q = joint_path(plan)
            timing = tm.time_optimal(q, lim)
            rows.append({"share": (sample_peaks(timing) / top).max(axis=1),
                         "ratio": timing.duration / toppra_duration(q, tm.path_parameter(q), lim),
                         "rounds": timing.rounds,
                         "compiled": wall_ms(q, lim, True, args.repeats),
                         "numpy": wall_ms(q, lim, False, args.numpy_repeats)})
        if rows:
            report(name, rows)


def sampled_shares(trajectory, lim: JointLimits, rate: float = 1000.0) -> np.ndarray:
    """(2, 6) largest |v| / v_max and |a| / a_max of ``trajectory.sample`` at ``rate`` (Hz), end included."""
    t = np.r_[np.arange(0.0, trajectory.duration, 1.0 / rate), trajectory.duration]
    s = trajectory.sample(t)
    return np.stack([np.abs(s.velocities).max(0) / lim.max_velocity,
                     np.abs(s.accelerations).max(0) / lim.max_acceleration])


def bench_motions(planner: RedundancyPlanner, families: dict) -> None:
    """The planner's full motions from rest at home (reconfiguration + path), sampled at 1 kHz."""
    from collections import Counter

    from prrr_planner.core.motion import RobotState

    robot = planner.robot
    lim = robot.config.motion_limits
    start = RobotState.at_rest(robot)
    worst, total, refused = np.zeros((2, 6)), 0, Counter()
    for name, paths in families.items():
        fam, durations = np.zeros((2, 6)), []
        for path in paths:
            motion = planner.plan_motion(path, start)
            total += 1
            if not motion.success:
                refused[motion.message] += 1
                continue
            fam = np.maximum(fam, sampled_shares(motion.trajectory, lim))
            durations.append(motion.trajectory.duration)
        worst = np.maximum(worst, fam)
        if durations:
            print(f"{name:22s} {len(durations):3d}/{len(paths)} motions  max|v|/vmax {fam[0].max():.4f}  "
                  f"max|a|/amax {fam[1].max():.4f}  duration median {np.median(durations):.2f} s "
                  f"[{min(durations):.2f}-{max(durations):.2f}]")
    print(f"all {total} motions: {total - sum(refused.values())} built, max|v|/vmax {worst[0].max():.4f} "
          f"(per joint {np.round(worst[0], 4).tolist()}), max|a|/amax {worst[1].max():.4f} "
          f"(per joint {np.round(worst[1], 4).tolist()}); {sum(refused.values())} refused")
    for message, n in refused.most_common():
        print(f"  refused {n}x: {message}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_timing", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=50)
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=20, help="compiled timings per path")
    ap.add_argument("--numpy-repeats", type=int, default=1, help="numpy reference timings per path (0: none)")
    ap.add_argument("--jerk", action="store_true", help="apply robot.yaml's jerk limits too")
    ap.add_argument("--max-jerk", type=float, nargs=2, metavar=("REVOLUTE", "PRISMATIC"),
                    help="with --jerk: these jerk limits (rad/s^3, m/s^3) instead of robot.yaml's")
    ap.add_argument("--motions", action="store_true",
                    help="check the planner's full motions (plan_motion from rest at home) instead")
    args = ap.parse_args(argv)
    planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(3), time_budget=None)
    RedundancyPlanner.warm_up()
    families = {"random circles r 0.175": feasible_circles(planner, args.cases, np.random.default_rng(args.seed))}
    families.update({k: [v] for k, v in demo_paths().items()})
    if args.motions:
        print(planner.robot.config.motion_limits.describe())
        bench_motions(planner, families)
        return 0
    lim = bench_limits(planner.robot.config.motion_limits, args.jerk, args.max_jerk)
    print(lim.describe())
    bench_timing(planner, families, lim, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
