"""What the robot reaches from home: rotated circles, online against an offline search (issue 11).

Random circles (radius 0.06-0.1 m, constant yaw uniform in ±1.2 rad, centres in the workspace), each
plannable with F ≥ 0.1 when planned without the robot's state. For each, from the home state (config
``home_pose``, λ = 0):

* today: the plan without the start state and the straight-line reconfigurations only;
* online: ``plan_motion`` (the plan on the robot's side of the type-two singularities, then the
  straight lines and the search with the 50 ms budget, the motion checked as executed);
* offline: the same plan, the search with a generous budget (``--offline-budget``, default 10 s): the
  reference of what is physically reachable.

Prints the shares that get a verified motion, online against offline, and the search time p50/p95
(all cases, and those where the straight lines failed).

The circles rarely need the search once the plan is on the robot's side, so ``--goals`` more cases
exercise it directly: random goal configurations (pose in the workspace, yaw in ±1.2 rad, λ in the
strokes) on the robot's side with dexterity ≥ the minimum; the share the online search (50 ms) reaches
against the offline one, and its time where the straight lines fail.

    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_reach --cases 60
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from prrr_planner.core.execution.reconfiguration import search
from prrr_planner.core.kinematics.robot import Robot
from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.motion import MotionSettings, RobotState, motion_for_plan
from prrr_planner.core.planner import PlannerSettings, RedundancyPlanner
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools.paths import circle

YAW = 1.2                      # rad
RADII = (0.06, 0.1)            # m
MIN_F = 0.1


def home_state(robot: Robot) -> RobotState:
    """The robot at rest at ``home_pose`` with λ = 0."""
    return RobotState.at_rest(robot)


def rotated_circles(planner: RedundancyPlanner, n: int, rng: np.random.Generator, points: int = 60) -> list:
    """``n`` circles (radius, yaw random) that ``planner`` plans with F ≥ 0.1 without a start state."""
    (x0, x1), (y0, y1) = planner.robot.config.workspace
    out, tries = [], 0
    while len(out) < n:
        tries += 1
        if tries > 200 * n:
            raise RuntimeError(f"found only {len(out)} plannable circles in {tries} tries")
        radius, yaw = rng.uniform(*RADII), rng.uniform(-YAW, YAW)
        centre = (rng.uniform(x0 + radius, x1 - radius), rng.uniform(y0 + radius, y1 - radius))
        path = circle(centre, radius, points, phi=yaw)
        plan = planner.plan(path)
        if plan.success and plan.objective >= MIN_F:
            out.append(path)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bench_reach", description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0, help="seed of the circles")
    parser.add_argument("--redundancy", type=int, default=3)
    parser.add_argument("--min-dexterity", type=float, default=0.05, help="the node's default")
    parser.add_argument("--online-budget", type=float, default=0.05, help="s")
    parser.add_argument("--offline-budget", type=float, default=10.0, help="s per case")
    parser.add_argument("--goals", type=int, default=0, help="random goal configurations (0: none)")
    parser.add_argument("--goal-min-dexterity", type=float, default=None,
                        help="minimum dexterity of the goal cases (default: --min-dexterity)")
    args = parser.parse_args(argv)

    RedundancyPlanner.warm_up()
    robot = Robot.from_yaml(default_robot_yaml()).with_redundancy(args.redundancy)
    planner = RedundancyPlanner(robot, load_map(default_map(args.redundancy), robot),
                                PlannerSettings(min_dexterity=args.min_dexterity))
    start = home_state(robot)
    t0 = time.perf_counter()
    paths = rotated_circles(planner.with_settings(min_dexterity=0.0), args.cases, np.random.default_rng(args.seed))
    print(f"{len(paths)} circles, radius {RADII[0]}-{RADII[1]} m, yaw uniform in ±{YAW} rad, F ≥ {MIN_F} "
          f"without start ({time.perf_counter() - t0:.1f} s to draw); r = {args.redundancy}, min dexterity "
          f"{args.min_dexterity}")
    straight_only = MotionSettings(reconfiguration_budget=1e-9)
    online, offline = MotionSettings(reconfiguration_budget=args.online_budget), \
        MotionSettings(reconfiguration_budget=args.offline_budget)
    today, on_ok, off_ok, side_ok, searched, search_ms, all_ms = [], [], [], [], [], [], []
    for k, path in enumerate(paths):
        today.append(motion_for_plan(planner, planner.plan(path), start, straight_only).success)
        plan = planner.plan(path, start)
        side_ok.append(plan.success)
        motion = motion_for_plan(planner, plan, start, online)
        on_ok.append(motion.success)
        if plan.success:
            r = search(robot, start.pose, start.joints[:3], plan.trajectory_points[0], plan.lambdas,
                       spacing=planner.map.delta, min_dexterity=args.min_dexterity, time_budget=args.online_budget,
                       rng=online.seed)
            all_ms.append(r.elapsed_s * 1e3)
            if r.method not in ("together", "actuators first", "platform first"):
                searched.append(k)
                search_ms.append(r.elapsed_s * 1e3)
        off_ok.append(motion.success or motion_for_plan(planner, plan, start, offline).success)
        if not motion.success:
            print(f"  case {k}: yaw {path[0, 2]:+.3f} rad, online refused: {motion.message[:160]}")
    n = len(paths)
    today, on_ok, off_ok, side_ok = map(np.asarray, (today, on_ok, off_ok, side_ok))
    print(f"today (no start, straight lines):  {today.sum()}/{n} = {today.mean():.1%}")
    print(f"plans on the robot's side:          {side_ok.sum()}/{n} = {side_ok.mean():.1%}")
    print(f"online  (50 ms search) motions:     {on_ok.sum()}/{n} = {on_ok.mean():.1%}")
    print(f"offline ({args.offline_budget:g} s search) motions:     {off_ok.sum()}/{n} = {off_ok.mean():.1%}")
    print(f"online / offline:                   {on_ok.sum() / max(off_ok.sum(), 1):.1%}  (target ≥ 99 %)")
    if all_ms:
        print(f"reconfiguration time, all {len(all_ms)} plans: p50 {np.percentile(all_ms, 50):.2f} ms, "
              f"p95 {np.percentile(all_ms, 95):.2f} ms, max {max(all_ms):.2f} ms")
    if search_ms:
        print(f"search time, {len(search_ms)} cases where the straight lines failed: p50 "
              f"{np.percentile(search_ms, 50):.2f} ms, p95 {np.percentile(search_ms, 95):.2f} ms, max "
              f"{max(search_ms):.2f} ms (target p95 ≤ 50 ms)")
    else:
        print("search time: the straight lines sufficed in every case")
    if args.goals:
        goals(robot, start, args, planner.map.delta)
    return 0


def goals(robot: Robot, start: RobotState, args, spacing: float) -> None:
    """The search on random goal configurations from ``start``: online against offline, search times."""
    rng = np.random.default_rng(args.seed + 1)
    cfg = robot.config
    (x0, x1), (y0, y1) = cfg.workspace
    side = robot.singularity_side(start.pose[None], start.joints[:3])[0]
    min_dex = args.min_dexterity if args.goal_min_dexterity is None else args.goal_min_dexterity
    kinds, on_ok, off_ok, search_ms = [], [], [], []
    while len(kinds) < args.goals:
        pose = np.r_[rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-YAW, YAW)]
        lam = robot.lambdas_from_q(rng.uniform(*robot.stroke_bounds().T))
        usable = robot.dexterity(pose[None], lam)[0] >= min_dex
        if robot.singularity_side(pose[None], lam)[0] != side or not usable:
            continue
        common = {"spacing": spacing, "min_dexterity": min_dex, "rng": 0}
        r = search(robot, start.pose, start.joints[:3], pose, lam, time_budget=args.online_budget, **common)
        kinds.append(r.method or "refused")
        on_ok.append(r.success)
        if r.method == "search" or not r.success:
            search_ms.append(r.elapsed_s * 1e3)
        off_ok.append(r.success or search(robot, start.pose, start.joints[:3], pose, lam,
                                          time_budget=args.offline_budget, **common).success)
    on_ok, off_ok = np.asarray(on_ok), np.asarray(off_ok)
    counts = {k: kinds.count(k) for k in dict.fromkeys(kinds)}
    print(f"\n{args.goals} random goal configurations on the robot's side (dexterity ≥ {min_dex}): "
          + ", ".join(f"{k} {v}" for k, v in counts.items()))
    print(f"online  reaches {on_ok.sum()}/{len(on_ok)}, offline ({args.offline_budget:g} s) {off_ok.sum()}/"
          f"{len(off_ok)}: online / offline {on_ok.sum() / max(off_ok.sum(), 1):.1%}")
    if search_ms:
        print(f"search time where the straight lines failed ({len(search_ms)} cases, the refused ones at the "
              f"budget): p50 {np.percentile(search_ms, 50):.2f} ms, p95 {np.percentile(search_ms, 95):.2f} ms")


if __name__ == "__main__":
    raise SystemExit(main())
