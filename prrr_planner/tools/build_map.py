"""build_map: build a radius map (Alg. 1) and workspace cover (Alg. 2) and save it as .npz."""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.map_file import save_map
from prrr_planner.core.maps.orientation_map import OrientationMapSettings, build_orientation_map
from prrr_planner.core.maps.radius_map import RadiusMapSettings, build_radius_map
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
    p.add_argument("--orientation", nargs="*", type=float, default=None, metavar="RANGE STEP",
                   help="build a map over (x, y, phi) instead: slices every STEP rad over phi0 +- RANGE rad "
                        "(default 1.2 0.0349 = 2 deg); default output config/maps/orientation_map_r<r>.npz")
    p.add_argument("--workers", type=int, default=None, help="processes for --orientation (default: all cores)")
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
    if args.orientation is not None:
        return build_orientation(args, robot)
    out = args.out or str(default_map(robot.redundancy))
    bars = ProgressBars(args.quiet, lambda stage: "step")
    t0 = time.perf_counter()
    m = build_radius_map(robot, settings, progress=bars.update)
    wall = time.perf_counter() - t0
    bars.close()
    save_map(out, m)
    print(f"map for r = {robot.redundancy} (free actuators {[i + 1 for i in robot.free_actuators]}), "
          f"epsilon = {settings.epsilon}, N_q = {settings.samples}, seed = {settings.seed} -> {out}")
    print(summary(m, wall))
    return 0


class ProgressBars:
    """One tqdm bar per build stage, fed by the builders' ``progress(stage, done, total)`` callbacks."""

    def __init__(self, quiet: bool, unit):
        self.quiet, self.unit, self.bars = quiet, unit, {}

    def update(self, stage: str, done: int, total: int) -> None:
        if self.quiet:
            return
        bar = self.bars.get(stage)
        if bar is None:
            bar = self.bars[stage] = tqdm(total=total, desc=f"{stage:9s}", unit=self.unit(stage), leave=True)
        bar.total = total
        bar.n = done
        bar.refresh()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def build_orientation(args, robot) -> int:
    """--orientation: Alg. 1 over (x, y, phi) in parallel over slices, with a tqdm bar per stage."""
    values = args.orientation or [1.2, float(np.deg2rad(2.0))]
    if len(values) != 2:
        print("build_map: --orientation takes RANGE STEP (rad) or nothing for 1.2 0.0349", file=sys.stderr)
        return 2
    try:
        settings = OrientationMapSettings(delta=args.delta, phi_step=values[1], phi_range=values[0], phi0=args.phi0,
                                          epsilon=args.epsilon, samples=args.samples, seed=args.seed,
                                          max_radius=args.max_radius)
    except ValueError as exc:
        print(f"build_map: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or Path(default_map(robot.redundancy)).with_name(f"orientation_map_r{robot.redundancy}.npz"))
    bars = ProgressBars(args.quiet, lambda stage: "point" if stage == "cover" else "slice")
    t0 = time.perf_counter()
    m = build_orientation_map(robot, settings, workers=args.workers, progress=bars.update)
    wall = time.perf_counter() - t0
    bars.close()
    save_map(out, m)
    rho = m.radius[m.domain]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"orientation map for r = {robot.redundancy}: {m.phi.size} slices {m.phi[0]:.4f} .. {m.phi[-1]:.4f} rad "
          f"(step {m.phi_step:.5f} rad), {m.x.size} x {m.y.size} grid, delta = {m.delta} m -> {out}")
    print(f"domain: {int(m.domain.sum())} of {m.domain.size} grid points; radius median {np.median(rho):.4f} m, "
          f"max {rho.max():.4f} m; zero radius at {np.mean(rho == 0):.1%} of the domain")
    print(f"cover: {len(m.cover)} balls (Alg. 2 over (x, y, phi))")
    print(f"wall time: {wall:.1f} s, file size {out.stat().st_size / 1e6:.1f} MB, peak memory (RSS, this "
          f"process): {peak:.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
