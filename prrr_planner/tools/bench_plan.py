"""Plan wall time, compiled kernels against the numpy reference, side by side in one run (issue 10).

For random 221-point circles (radius 0.175 m, resampled at δ = 5 mm) and seeds, every case runs each
variant in both implementations in a shuffled order, so machine drift hits all of them alike. Stop
rules are the online defaults (50,000 FEs, stagnation 8 / 0.01) without the wall-clock budget (a
budget would cut the slow runs and hide the difference). Prints medians with the 10th-90th
percentile spread, the FE counts, the ratios of the targets (c/m : u/m time, u/s : c/m time against
u/s : c/m FEs, each the median of per-case ratios), then the path cover (compiled kernel against the
numpy reference, interleaved) and the motion check (check_motion on ~256-waypoint trajectories x 4
substeps, assemble_waypoints on 25,000 waypoints, compiled against numpy).

    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_plan --redundancy 3 --cases 30
    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_plan --kernels-only --redundancy 1 2 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from prrr_planner.core import jit
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.planner import VARIANTS, PlannerSettings, RedundancyPlanner
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools.paths import circle

RADIUS = 0.175


def feasible_circles(planner: RedundancyPlanner, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` circles at random centres that the planner can plan (seeded)."""
    (x0, x1), (y0, y1) = planner.robot.config.workspace
    out, tries = [], 0
    while len(out) < n:
        tries += 1
        if tries > 100 * n:
            raise RuntimeError(f"found only {len(out)} feasible circles in {tries} tries")
        path = circle((rng.uniform(x0 + RADIUS, x1 - RADIUS), rng.uniform(y0 + RADIUS, y1 - RADIUS)), RADIUS, 220)
        if planner.plan(path).success:
            out.append(path)
    return out


def spread(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{np.median(v):7.2f} [{np.percentile(v, 10):.2f}-{np.percentile(v, 90):.2f}]"


def bench_redundancy(robot: Robot, r: int, cases: int, seed: int, modes: list[str]) -> None:
    rb = robot.with_redundancy(r)
    planner = RedundancyPlanner(rb, load_map(default_map(r), rb), PlannerSettings(time_budget=None))
    rng = np.random.default_rng(seed + r)
    paths = feasible_circles(planner, cases, rng)
    runs = [(v, m) for v in VARIANTS for m in modes]
    ms = {k: [] for k in runs}
    fes = {k: [] for k in runs}
    for i, path in enumerate(paths):
        s = int(rng.integers(0, 2**31))
        for j in rng.permutation(len(runs)):
            v, m = runs[j]
            p = planner.with_settings(variant=v, seed=s, compiled=m == "compiled").plan(path)
            ms[(v, m)].append(p.elapsed_s * 1e3)
            fes[(v, m)].append(p.evaluations)
        if (i + 1) % 10 == 0:
            print(f"  r = {r}: {i + 1}/{len(paths)} cases", flush=True)
    n_points = len(planner.resample(paths[0]))
    print(f"\nr = {r}: {cases} circles of {n_points} trajectory points, one seed each; "
          "plan time [ms] median [p10-p90], FEs median")
    print(f"| variant | {' | '.join(f'{m} [ms] | {m} FEs' for m in modes)} |")
    print("|---|" + "---|---|" * len(modes))
    for v in VARIANTS:
        cells = [f"{spread(ms[(v, m)])} | {np.median(fes[(v, m)]):,.0f}" for m in modes]
        print(f"| {v} | {' | '.join(cells)} |")
    for m in modes:
        def ratio(a, b, d, mode=m):
            return np.median(np.asarray(d[(a, mode)], float) / np.asarray(d[(b, mode)], float))
        t_cm_um, t_us_cm, fe_us_cm = ratio("c/m", "u/m", ms), ratio("u/s", "c/m", ms), ratio("u/s", "c/m", fes)
        print(f"{m:>8}: c/m : u/m time {t_cm_um:.2f} (target <= 0.75); u/s : c/m time {t_us_cm:.2f}, FEs "
              f"{fe_us_cm:.2f}, time/FE ratio {t_us_cm / fe_us_cm:.2f} (target >= 0.8); c/m median "
              f"{np.median(ms[('c/m', m)]):.2f} ms (target <= 2 ms)")
    if len(modes) == 2:
        speed = {v: np.median(np.asarray(ms[(v, "numpy")]) / np.asarray(ms[(v, "compiled")])) for v in VARIANTS}
        print("numpy / compiled time, median per case: " + ", ".join(f"{v} {x:.1f}x" for v, x in speed.items()))
    bench_cover(planner, paths, rng)


def _timed(fn, arg) -> float:
    t0 = time.perf_counter()
    fn(arg)
    return (time.perf_counter() - t0) * 1e3


def bench_cover(planner: RedundancyPlanner, paths: list[np.ndarray], rng: np.random.Generator,
                repeats: int = 20) -> None:
    """Path cover time, compiled kernel and numpy reference interleaved on the same paths."""
    coverer = planner.coverer
    runs = {"compiled": coverer.cover, "numpy": coverer.cover_numpy}
    ms = {k: [] for k in runs}
    for path in paths:
        X = planner.resample(path)
        for _ in range(repeats):
            for k in rng.permutation(list(runs)):
                ms[k].append(_timed(runs[k], X))
    n = len(planner.resample(paths[0]))
    print(f"path cover, {n}-point circles, {len(paths)} paths x {repeats}: compiled {spread(ms['compiled'])} ms, "
          f"numpy {spread(ms['numpy'])} ms median [p10-p90] (target <= 0.2 ms)")


def bench_motion_check(robot: Robot, cases: int, seed: int, substeps: int = 4, repeats: int = 20) -> None:
    """check_motion (planner's trajectories, with poses) and assemble_waypoints, compiled against numpy.

    Trajectories of about 256 waypoints: 221-point circles of radius 0.1 m planned from home (r = 3);
    assemble_waypoints on 25,000 waypoints (the trajectories' waypoints repeated).
    """
    from prrr_planner.core.execution import motion_check as mc
    from prrr_planner.core.motion import RobotState

    rb = robot.with_redundancy(3)
    planner = RedundancyPlanner(rb, load_map(default_map(3), rb), PlannerSettings(time_budget=None))
    rng = np.random.default_rng(seed)
    start = RobotState.at_rest(rb)
    home = start.pose
    trajectories = []
    while len(trajectories) < cases:
        c = (rng.uniform(0.45, 0.75), rng.uniform(0.35, 0.55))
        m = planner.plan_motion(circle(c, 0.1, 220), start)
        if m.success:
            trajectories.append(m.trajectory)
    print(f"  warm-up of the motion-check kernels: {mc.warm_up():.2f} s")
    sizes = [len(t.times) for t in trajectories]
    ms = {"compiled": [], "numpy": []}
    for tr in trajectories:
        for _ in range(repeats):
            for k in rng.permutation(list(ms)):
                t0 = time.perf_counter()
                mc.check_motion(rb, tr, start_pose=home, min_dexterity=0.05, substeps=substeps,
                                compiled=k == "compiled")
                ms[k].append((time.perf_counter() - t0) * 1e3)
    print(f"\ncheck_motion, {cases} planned trajectories of {min(sizes)}-{max(sizes)} waypoints x {substeps} "
          f"substeps, {repeats} repeats: compiled {spread(ms['compiled'])} ms, numpy {spread(ms['numpy'])} ms "
          "median [p10-p90] (target <= 0.5 ms)")
    q = np.concatenate([t.positions for t in trajectories] * (25_000 // sum(sizes) + 1))[:25_000]
    asm = {"compiled": [], "numpy": []}
    for _ in range(5):
        for k in rng.permutation(list(asm)):
            t0 = time.perf_counter()
            mc.assemble_waypoints(rb, q, home, compiled=k == "compiled")
            asm[k].append((time.perf_counter() - t0) * 1e3)
    print(f"assemble_waypoints, 25,000 waypoints, 5 repeats: compiled {spread(asm['compiled'])} ms, "
          f"Python {spread(asm['numpy'])} ms median [p10-p90] (target <= 50 ms)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_plan", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default=str(default_robot_yaml()))
    ap.add_argument("--redundancy", type=int, nargs="+", default=[3])
    ap.add_argument("--cases", type=int, default=30)
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--compiled-only", action="store_true")
    ap.add_argument("--kernels-only", action="store_true",
                    help="only the path cover and motion check sections (no plan timings)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    seconds = RedundancyPlanner.warm_up()
    print(f"kernels ready in {seconds:.2f} s (numba {'available' if jit.available() else 'MISSING'})")
    modes = ["compiled"] if args.compiled_only else ["compiled", "numpy"]
    robot = Robot.from_yaml(args.robot)
    for r in args.redundancy:
        if args.kernels_only:
            rb = robot.with_redundancy(r)
            planner = RedundancyPlanner(rb, load_map(default_map(r), rb), PlannerSettings(time_budget=None))
            rng = np.random.default_rng(args.seed + r)
            print(f"\nr = {r}:")
            bench_cover(planner, feasible_circles(planner, args.cases, rng), rng)
        else:
            bench_redundancy(robot, r, args.cases, args.seed, modes)
    bench_motion_check(robot, min(args.cases, 10), args.seed)
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
