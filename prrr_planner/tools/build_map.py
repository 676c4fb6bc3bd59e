"""build_map: build a radius map (Alg. 1) and workspace cover (Alg. 2) and save it as .npz."""

from __future__ import annotations

import argparse
import resource
import sys
import time

import numpy as np
from tqdm import tqdm

from prrr_planner.core.map_file import save_map
from prrr_planner.core.radius_map import RadiusMapSettings, build_radius_map
from prrr_planner.core.robot import Robot
from prrr_planner.resources import default_map, default_robot_yaml


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="build_map", description=__doc__)
    p.add_argument("--robot", default=str(default_robot_yaml()), help="robot.yaml (default: shipped)")
    p.add_argument("--redundancy", type=int, default=None, help="r, free actuators (default: config)")
    p.add_argument("--epsilon", type=float, default=0.05, help="tolerance on the criterion (0.05)")
    p.add_argument("--delta", type=float, default=0.005, help="grid spacing, m (0.005)")
    p.add_argument("--samples", type=int, default=64, help="N_q, random actuator settings (64)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples (0)")
    p.add_argument("--phi0", type=float, default=0.0, help="platform orientation of the grid, rad (0)")
    p.add_argument("--max-radius", type=float, default=0.05, help="largest disc radius, m (0.05)")
    p.add_argument("--out", default=None, help="output .npz (default: config/maps/radius_map_r<r>.npz)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def summary(m, wall: float) -> str:
    rho = m.radius[m.domain]
    i, j = np.unravel_index(np.argmax(m.radius), m.radius.shape)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return "\n".join([
        f"domain: {int(m.domain.sum())} of {m.domain.size} grid points "
        f"({m.x.size} x {m.y.size}, delta = {m.delta} m)",
        f"radius: min {rho.min():.4f} m, median {np.median(rho):.4f} m, max {rho.max():.4f} m "
        f"at (x, y) = ({m.x[i]:.3f}, {m.y[j]:.3f}) m; zero radius at {np.mean(rho == 0):.1%} of the domain",
        f"cover: {len(m.cover)} optimization points",
        f"wall time: {wall:.2f} s, peak memory (RSS): {peak:.0f} MiB",
    ])


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        robot = Robot.from_yaml(args.robot)
        if args.redundancy is not None:
            robot = robot.with_redundancy(args.redundancy)
        settings = RadiusMapSettings(delta=args.delta, epsilon=args.epsilon, samples=args.samples,
                                     seed=args.seed, phi0=args.phi0, max_radius=args.max_radius)
    except ValueError as exc:
        print(f"build_map: {exc}", file=sys.stderr)
        return 2
    out = args.out or str(default_map(robot.redundancy))
    bars: dict[str, tqdm] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if args.quiet:
            return
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = tqdm(total=total, desc=f"{stage:9s}", unit="step", leave=True)
        bar.total = total
        bar.n = done
        bar.refresh()

    t0 = time.perf_counter()
    m = build_radius_map(robot, settings, progress=progress)
    wall = time.perf_counter() - t0
    for bar in bars.values():
        bar.close()
    save_map(out, m)
    print(f"map for r = {robot.redundancy} (free actuators {[i + 1 for i in robot.free_actuators]}), "
          f"epsilon = {settings.epsilon}, N_q = {settings.samples}, seed = {settings.seed} -> {out}")
    print(summary(m, wall))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
