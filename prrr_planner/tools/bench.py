"""bench: Table II of the paper on this machine, with two peer optimizers (results: docs/benchmark.md).

Protocol: circular paths of radius 0.175 m placed at random where the problem is feasible, δ = 5 mm;
each problem is first solved with long runs to get its best value F* (F*_X over all trajectory
points for the s-variants, F*_O over the optimization points for the m-variants); then every variant
is run ``--runs`` times per problem, each run stopping when it reaches F* - tol or after 50,000 FEs.
The same problems are solved by pyswarms' GlobalBestPSO and scipy's differential_evolution
(vectorized=True) on the s and m point sets, reporting FEs and time to reach the same F* - tol.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.optimize.fitness import PathObjective
from prrr_planner.core.optimize.spso import spso
from prrr_planner.core.planner import VARIANTS, PlannerSettings, RedundancyPlanner
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools.paths import circle

# Table II of Niemann et al. (AIM 2013): mean FEs and mean time [ms] (Matlab, i7-2640M).
PAPER = {
    1: {"u/s": (10175, 1545.98), "c/s": (8327, 1265.20), "u/m": (374, 56.83), "c/m": (304, 46.19)},
    2: {"u/s": (8844, 1343.75), "c/s": (7279, 1105.97), "u/m": (415, 63.10), "c/m": (341, 51.81)},
    3: {"u/s": (10108, 1535.80), "c/s": (7701, 1170.10), "u/m": (732, 111.22), "c/m": (593, 90.10)},
}
RADIUS = 0.175
BUDGET = 50_000


@dataclass(frozen=True)
class Problem:
    """One benchmark problem: a circle, its resampled path X and optimization points O."""

    index: int
    centre: tuple[float, float]
    trajectory: np.ndarray        # (M, 3)
    points: np.ndarray            # (K, 3)
    f_star_s: float               # best F over X
    q_star_s: np.ndarray
    f_star_m: float               # best F over O
    q_star_m: np.ndarray


def long_run(robot: Robot, points: np.ndarray, seeds, iterations: int) -> tuple[float, np.ndarray]:
    """Best F over ``points`` from several long SPSO runs (no FE limit, stop on stagnation)."""
    best, best_q = -np.inf, None
    for seed in seeds:
        res = spso(PathObjective(robot, points), robot.stroke_bounds(), max_evaluations=10**12,
                   stagnation=iterations // 3, stagnation_tol=1e-9, rng=np.random.default_rng(seed),
                   callback=lambda r, n=iterations: r.iterations >= n)
        if -res.value > best:
            best, best_q = -res.value, res.x
    return best, best_q


def make_problems(planner: RedundancyPlanner, n: int, seed: int, long_iterations: int,
                  log=print) -> list[Problem]:
    """``n`` feasible circle problems at random centres (seeded)."""
    robot, rng = planner.robot, np.random.default_rng(seed)
    (x0, x1), (y0, y1) = robot.config.workspace
    problems, tries = [], 0
    while len(problems) < n:
        tries += 1
        if tries > 200 * n:
            raise RuntimeError(f"found only {len(problems)} feasible problems in {tries} tries")
        centre = (rng.uniform(x0 + RADIUS, x1 - RADIUS), rng.uniform(y0 + RADIUS, y1 - RADIUS))
        X = planner.resample(circle(centre, RADIUS, 220))
        if robot.objective(X, robot.lambdas_from_q(robot.stroke_bounds().mean(axis=1))).min() < -0.2:
            continue                  # far out of reach even at mid-stroke: skip the long runs
        seeds = [int(s) for s in rng.integers(0, 2**31, 3)]
        f_s, q_s = long_run(robot, X, seeds, long_iterations)
        if f_s <= 0.0:
            continue                  # infeasible for every q_r found
        O = planner.coverer.cover(X).optimization_points
        f_m, q_m = long_run(robot, O, seeds, long_iterations)
        problems.append(Problem(len(problems), centre, X, O, f_s, q_s, f_m, q_m))
        log(f"  problem {len(problems):2d}: centre ({centre[0]:.3f}, {centre[1]:.3f}) m, M = {len(X)}, "
            f"K = {len(O)}, F*_X = {f_s:.4f}, F*_O = {f_m:.4f}")
    return problems


def run_variant(planner: RedundancyPlanner, problem: Problem, variant: str, seed: int, tol: float) -> dict:
    target = (problem.f_star_m if VARIANTS[variant].reduced_points else problem.f_star_s) - tol
    p = planner.with_settings(variant=variant, seed=seed, target=target, time_budget=None,
                              stagnation=None, max_evaluations=BUDGET)
    plan = p.plan(problem.trajectory)
    return {"fes": plan.evaluations, "time_ms": plan.elapsed_s * 1e3, "reached": plan.reduced_objective >= target,
            "f_x": plan.objective, "k": len(plan.optimization_points)}


class _Recorder:
    """Wraps a PathObjective for peers: counts FEs and notes when F* - tol is first reached."""

    def __init__(self, objective: PathObjective, target: float):
        self.objective, self.target = objective, target
        self.start = time.perf_counter()
        self.reached_fes = self.reached_s = None

    def __call__(self, q: np.ndarray) -> np.ndarray:
        f = self.objective.full(np.atleast_2d(q))
        if self.reached_fes is None and f.max() >= self.target:
            # Count only up to the first particle that reached it, like the sequential reference.
            k = len(self.objective.points)
            first = int(np.argmax(f >= self.target))
            self.reached_fes = self.objective.evaluations - (len(f) - first - 1) * k
            self.reached_s = time.perf_counter() - self.start
        return -f


def run_peer(peer: str, robot: Robot, problem: Problem, points: str, seed: int, tol: float) -> dict:
    pts = problem.trajectory if points == "s" else problem.points
    target = (problem.f_star_s if points == "s" else problem.f_star_m) - tol
    rec = _Recorder(PathObjective(robot, pts), target)
    box = robot.stroke_bounds()
    per_particle = len(pts)
    if peer == "pyswarms":
        import pyswarms as ps
        # pyswarms draws from numpy's global RNG, which this project never seeds (so figures vary).
        opt = ps.single.GlobalBestPSO(n_particles=40, dimensions=len(box), bounds=(box[:, 0], box[:, 1]),
                                      options={"c1": 0.5, "c2": 0.3, "w": 0.9})
        iters = max(BUDGET // (40 * per_particle), 1)
        for _ in range(iters):                   # one step at a time so we can stop at the target
            opt.optimize(rec, iters=1, verbose=False)
            if rec.reached_fes is not None:
                break
    else:
        from scipy.optimize import differential_evolution
        popsize = 15
        maxiter = max(BUDGET // (popsize * len(box) * per_particle) - 1, 1)
        differential_evolution(lambda q: rec(q.T), box, vectorized=True, updating="deferred", popsize=popsize,
                               maxiter=maxiter, tol=0, polish=False, rng=np.random.default_rng(seed),
                               callback=lambda intermediate_result: rec.reached_fes is not None)
    reached = rec.reached_fes is not None
    return {"fes": rec.reached_fes if reached else rec.objective.evaluations,
            "time_ms": (rec.reached_s if reached else time.perf_counter() - rec.start) * 1e3, "reached": reached}


def online_check(planner: RedundancyPlanner, problem: Problem, seed: int) -> dict:
    """The online default (c/m, 50 ms budget, stagnation): F over all trajectory points vs F*_X."""
    plan = planner.with_settings(seed=seed).plan(problem.trajectory)
    return {"f_x": plan.objective, "time_ms": plan.elapsed_s * 1e3, "fes": plan.evaluations}


def markdown(summary: dict, peers: dict, online: dict, args) -> str:
    rs = sorted(summary)
    lines = [f"Mean over {args.problems} problems x {args.runs} runs; stop at F* - {args.tol} or {BUDGET:,} FEs.",
             "", "| variant | " + " | ".join(f"r = {r} #FEs | r = {r} time [ms] | paper #FEs | paper [ms]"
                                           for r in rs) + " |",
             "|---|" + "---|" * (4 * len(rs))]
    for v in VARIANTS:
        cells = []
        for r in rs:
            s = summary[r][v]
            cells += [f"{s['fes']:,.0f}", f"{s['time_ms']:.2f}", f"{PAPER[r][v][0]:,}", f"{PAPER[r][v][1]:.2f}"]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    def ratio(r: int, key: str, col: int) -> str:
        ours = summary[r]["u/s"][key] / summary[r]["c/m"][key]
        return f"{ours:.1f} (paper {PAPER[r]['u/s'][col] / PAPER[r]['c/m'][col]:.0f})"

    lines += ["", "| ratio u/s : c/m | " + " | ".join(
        f"FEs {ratio(r, 'fes', 0)}, time {ratio(r, 'time_ms', 1)}" for r in rs) + " |", "|---|" + "---|" * len(rs)]
    lines += ["", "Share of runs that reached F* - tol within the budget:", "",
              "| variant | " + " | ".join(f"r = {r}" for r in rs) + " |", "|---|" + "---|" * len(rs)]
    for v in VARIANTS:
        lines.append(f"| {v} | " + " | ".join(f"{summary[r][v]['reached']:.0%}" for r in rs) + " |")
    if peers:
        lines += ["", "Peers on the same problems (unchanged fitness; s = all trajectory points, "
                  "m = our optimization points):", "",
                  "| optimizer | " + " | ".join(f"r = {r} #FEs | r = {r} time [ms] | r = {r} reached" for r in rs)
                  + " |", "|---|" + "---|" * (3 * len(rs))]
        for name in sorted({k for r in rs for k in peers.get(r, {})}):
            cells = []
            for r in rs:
                s = peers[r][name]
                cells += [f"{s['fes']:,.0f}", f"{s['time_ms']:.2f}", f"{s['reached']:.0%}"]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("| SPSO-2011 (ours) c/m | " + " | ".join(
            f"{summary[r]['c/m']['fes']:,.0f} | {summary[r]['c/m']['time_ms']:.2f} | {summary[r]['c/m']['reached']:.0%}"
            for r in rs) + " |")
    lines += ["", f"Online mode (planner defaults: c/m, {PlannerSettings().time_budget * 1e3:.0f} ms budget, "
              "stagnation stop), one run per problem:", "",
              "| r | share with F_X >= F*_X - eps | mean time [ms] | p95 time [ms] | mean FEs |",
              "|---|---|---|---|---|"]
    for r in rs:
        o = online[r]
        lines.append(f"| {r} | {o['share']:.0%} (eps = {o['eps']}) | {o['mean_ms']:.2f} | {o['p95_ms']:.2f} | "
                     f"{o['fes']:,.0f} |")
    return "\n".join(lines)


def figures(rows: list[dict], problems_by_r: dict, out: Path) -> list[Path]:
    try:
        import matplotlib
    except ImportError:
        print("bench: matplotlib missing, no figures (pip install matplotlib)", file=sys.stderr)
        return []
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    written = []
    fig, axes = plt.subplots(1, len(problems_by_r), figsize=(4.2 * len(problems_by_r), 3.4), squeeze=False,
                             constrained_layout=True)
    for ax, (r, (robot, problems)) in zip(axes[0], sorted(problems_by_r.items())):
        dev = [float(robot.objective(p.trajectory, robot.lambdas_from_q(p.q_star_m)).min()) - p.f_star_s
               for p in problems]
        ax.bar(np.arange(1, len(dev) + 1), dev, color="tab:blue")
        ax.axhline(0, color="k", lw=0.6)
        ax.set(title=f"r = {r}", xlabel="optimization problem (circular path)",
               ylabel="F_X(q*_O) - F_X(q*_X)")
    fig.suptitle("Fig. 6: deviation of the fitness over all trajectory points")
    written.append(out / "fig6_deviation.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(problems_by_r), figsize=(4.2 * len(problems_by_r), 3.4), squeeze=False,
                             constrained_layout=True)
    styles = {"u/s": ("tab:red", ":", None), "c/s": ("tab:red", "-", None),
              "u/m": ("tab:blue", ":", "o"), "c/m": ("tab:blue", "-", "o")}
    for ax, r in zip(axes[0], sorted(problems_by_r)):
        for v, (color, ls, marker) in styles.items():
            sel = [row for row in rows if row["r"] == r and row["variant"] == v]
            n = max(row["problem"] for row in sel) + 1
            mean = [np.mean([row["fes"] for row in sel if row["problem"] == i]) for i in range(n)]
            ax.semilogy(np.arange(1, n + 1), mean, color=color, ls=ls, marker=marker, ms=3, label=v)
        ax.set(title=f"r = {r}", xlabel="optimization problem", ylabel="#FEs to reach F* - tol")
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 7: function evaluations per problem")
    written.append(out / "fig7_evaluations.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default=str(default_robot_yaml()))
    ap.add_argument("--redundancy", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--problems", type=int, default=50)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--tol", type=float, default=0.01, help="runs stop at F* - tol (0.01, a fifth of the map's eps)")
    ap.add_argument("--long-iterations", type=int, default=300, help="iterations of each F* run (300)")
    ap.add_argument("--peer-runs", type=int, default=5, help="runs per problem for each peer (5)")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--seed", type=int, default=2013)
    ap.add_argument("--numpy", action="store_true", help="plan with the numpy reference instead of the compiled "
                                                         "kernels (same FEs with --block-growth 1)")
    ap.add_argument("--block-growth", type=int, default=4, help="numpy reference only: points per block (4)")
    ap.add_argument("--out-dir", default="results/bench")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = Robot.from_yaml(args.robot)
    rows, peer_rows, summary, peers, online, problems_by_r = [], [], {}, {}, {}, {}
    t0 = time.perf_counter()
    for r in args.redundancy:
        robot = base.with_redundancy(r)
        planner = RedundancyPlanner(robot, load_map(default_map(r), robot),
                                    PlannerSettings(compiled=not args.numpy, block_growth=args.block_growth))
        print(f"r = {r}: making {args.problems} problems (long runs for F*)", flush=True)
        problems = make_problems(planner, args.problems, args.seed + r, args.long_iterations)
        problems_by_r[r] = (robot, problems)
        rng = np.random.default_rng(args.seed * 10 + r)
        for prob in problems:
            for run in range(args.runs):
                seed = int(rng.integers(0, 2**31))
                for v in VARIANTS:
                    rows.append({"r": r, "problem": prob.index, "run": run, "variant": v, "seed": seed,
                                 **run_variant(planner, prob, v, seed, args.tol)})
            if not args.no_peers:
                for run in range(args.peer_runs):
                    seed = int(rng.integers(0, 2**31))
                    for peer in ("pyswarms", "scipy-DE"):
                        for pts in ("s", "m"):
                            peer_rows.append({"r": r, "problem": prob.index, "run": run, "optimizer": f"{peer} {pts}",
                                              **run_peer(peer, robot, prob, pts, seed, args.tol)})
            print(f"  r = {r} problem {prob.index + 1}/{len(problems)} done ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
        summary[r] = {v: {k: float(np.mean([row[k] for row in rows if row["r"] == r and row["variant"] == v]))
                          for k in ("fes", "time_ms", "reached")} for v in VARIANTS}
        peers[r] = {name: {k: float(np.mean([row[k] for row in peer_rows if row["r"] == r
                                             and row["optimizer"] == name])) for k in ("fes", "time_ms", "reached")}
                    for name in {row["optimizer"] for row in peer_rows if row["r"] == r}}
        checks = [online_check(planner, prob, args.seed + prob.index) for prob in problems]
        eps = planner.map.epsilon
        times = np.array([c["time_ms"] for c in checks])
        online[r] = {"share": float(np.mean([c["f_x"] >= prob.f_star_s - eps for c, prob in zip(checks, problems)])),
                     "eps": eps, "mean_ms": float(times.mean()), "p95_ms": float(np.percentile(times, 95)),
                     "fes": float(np.mean([c["fes"] for c in checks]))}
    problem_rows = [{"r": r, "problem": p.index, "centre_x": p.centre[0], "centre_y": p.centre[1],
                     "trajectory_points": len(p.trajectory), "optimization_points": len(p.points),
                     "f_star_x": p.f_star_s, "f_star_o": p.f_star_m,
                     "deviation": float(robot.objective(p.trajectory, robot.lambdas_from_q(p.q_star_m)).min())
                     - p.f_star_s}
                    for r, (robot, problems) in sorted(problems_by_r.items()) for p in problems]
    for name, data in (("runs.csv", rows), ("peers.csv", peer_rows), ("problems.csv", problem_rows)):
        if data:
            with open(out / name, "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=list(data[0]))
                writer.writeheader()
                writer.writerows(data)
    table = markdown(summary, peers, online, args)
    (out / "table2.md").write_text(table + "\n")
    print(table)
    for f in figures(rows, problems_by_r, out):
        print(f"wrote {f}")
    print(f"total wall time {time.perf_counter() - t0:.0f} s; results in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
