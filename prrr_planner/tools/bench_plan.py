"""Plan wall time, compiled kernels against the numpy reference, side by side in one run (issue 10).

For random 221-point circles (radius 0.175 m, resampled at δ = 5 mm) and seeds, every case runs each
variant in both implementations in a shuffled order, so machine drift hits all of them alike. Stop
rules are the online defaults (50,000 FEs, stagnation 8 / 0.01) without the wall-clock budget (a
budget would cut the slow runs and hide the difference). Prints medians with the 10th-90th
percentile spread, the FE counts, the ratios of the targets (c/m : u/m time, u/s : c/m time against
u/s : c/m FEs, each the median of per-case ratios) and the path cover time.

    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_plan --redundancy 3 --cases 30
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from prrr_planner.core import kernels
from prrr_planner.core.map_file import load_map
from prrr_planner.core.paths import circle
from prrr_planner.core.planner import VARIANTS, PlannerSettings, RedundancyPlanner
from prrr_planner.core.robot import Robot
from prrr_planner.resources import default_map, default_robot_yaml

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
    cover = []
    for path in paths:
        X = planner.resample(path)
        planner.coverer.cover(X)
        for _ in range(20):
            t0 = time.perf_counter()
            planner.coverer.cover(X)
            cover.append((time.perf_counter() - t0) * 1e3)
    print(f"path cover (compiled greedy): {spread(cover)} ms median [p10-p90] (target <= 0.2 ms)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default=str(default_robot_yaml()))
    ap.add_argument("--redundancy", type=int, nargs="+", default=[3])
    ap.add_argument("--cases", type=int, default=30)
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--compiled-only", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    seconds = kernels.warm_up()
    print(f"kernels ready in {seconds:.2f} s (numba {'available' if kernels.available() else 'MISSING'})")
    modes = ["compiled"] if args.compiled_only else ["compiled", "numpy"]
    robot = Robot.from_yaml(args.robot)
    for r in args.redundancy:
        bench_redundancy(robot, r, args.cases, args.seed, modes)
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
