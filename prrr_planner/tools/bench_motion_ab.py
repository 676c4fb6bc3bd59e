"""Plan + motion from home, one tree against another (issue 16: "plan + motion p50 not more than 1 ms above").

Runs on any tree that has ``RedundancyPlanner.from_files``, ``core.motion.motion_for_plan`` and
``RobotState`` (this round's and the one before it), so it imports nothing else of the package and is
started as a file with the tree to measure first on ``PYTHONPATH``. For r = 3, ``--cases`` random
221-point circles (radius 0.175 m, seeded centres; the first ones the planner can plan), the planner
without a wall-clock budget plans each path from the robot at rest at home, then the motion is built
and checked (``motion_for_plan``); the build (``build_trajectory``, incl. the timing) and the check
(``check_motion`` and, where present, the joint-limit check) are timed by wrapping the facade's names.
Writes one JSON line per path (centre, F, success, message, times in ms) to ``--out``; ``--compare A B``
prints the medians of two such files and whether every F is bitwise the same.

    OMP_NUM_THREADS=1 PYTHONPATH=/path/to/tree python prrr_planner/tools/bench_motion_ab.py --out new.jsonl
    python prrr_planner/tools/bench_motion_ab.py --compare old.jsonl new.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

RADIUS = 0.175


def _circle(center, n: int = 220) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.column_stack([center[0] + RADIUS * np.cos(t), center[1] + RADIUS * np.sin(t), np.zeros(n + 1)])


class _Timer:
    """Wraps a function and adds its wall time (ms) to ``self.ms``."""

    def __init__(self, fn):
        self.fn, self.ms = fn, 0.0

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.ms += (time.perf_counter() - t0) * 1e3


def measure(cases: int, seed: int, out: str) -> None:
    from prrr_planner.core import motion as motion_facade
    from prrr_planner.core.planner import RedundancyPlanner
    from prrr_planner.resources import default_map, default_robot_yaml

    warm_up = getattr(RedundancyPlanner, "warm_up", None)     # this round's trees compile every kernel here
    if warm_up is not None:
        warm_up()
    planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(3), time_budget=None)
    robot = planner.robot
    pose = robot.config.home_pose
    start = motion_facade.RobotState(pose, np.r_[np.zeros(3), robot.inverse_kinematics(pose[None],
                                                                                           np.zeros(3)).theta[0]])
    timers = {name: _Timer(getattr(motion_facade, name))
              for name in ("build_trajectory", "check_motion", "limits_exceeded") if hasattr(motion_facade, name)}
    for name, timer in timers.items():
        setattr(motion_facade, name, timer)
    # Inside the build, where the trees have them: the reconfiguration, the timing of both parts (incl. the
    # waypoints' poses), the timing's pieces (the numpy form's) and the waypoints' poses (forward kinematics).
    build_module = sys.modules[timers["build_trajectory"].fn.__module__]
    inner = {name: _Timer(getattr(build_module, name))
             for name in ("search", "_timed_motion", "timed_pieces", "waypoint_poses") if hasattr(build_module, name)}
    for name, timer in inner.items():
        setattr(build_module, name, timer)
    (x0, x1), (y0, y1) = np.asarray(robot.config.workspace)
    rng = np.random.default_rng(seed)
    paths = []
    while len(paths) < cases:
        c = (float(rng.uniform(x0 + RADIUS, x1 - RADIUS)), float(rng.uniform(y0 + RADIUS, y1 - RADIUS)))
        if planner.plan(_circle(c)).success:
            paths.append(c)
    for c in paths[:3]:                                     # compile or load the remaining kernels, untimed
        motion_facade.motion_for_plan(planner, planner.plan(_circle(c), start), start)
    with open(out, "w", encoding="utf-8") as f:
        for c in paths:
            path = _circle(c)
            for timer in (*timers.values(), *inner.values()):
                timer.ms = 0.0
            t0 = time.perf_counter()
            plan = planner.plan(path, start)
            t1 = time.perf_counter()
            m = motion_facade.motion_for_plan(planner, plan, start)
            t2 = time.perf_counter()
            check = sum(timers[k].ms for k in ("check_motion", "limits_exceeded") if k in timers)
            f.write(json.dumps({"center": c, "F": float(plan.objective).hex(), "plan_ok": bool(plan.success),
                                "ok": bool(m.success), "message": m.message, "plan_ms": (t1 - t0) * 1e3,
                                "motion_ms": (t2 - t1) * 1e3, "build_ms": timers["build_trajectory"].ms,
                                "check_ms": check,
                                "parts_ms": {k: t.ms for k, t in (*timers.items(), *inner.items())}}) + "\n")


def _spread(v) -> str:
    v = np.asarray(v, dtype=float)
    return f"{np.median(v):6.2f} [{np.percentile(v, 10):.2f}-{np.percentile(v, 90):.2f}]"


def compare(a: str, b: str) -> None:
    rows = {}
    for name in (a, b):
        with open(name, encoding="utf-8") as f:
            rows[name] = [json.loads(line) for line in f]
    ra, rb = rows[a], rows[b]
    same_paths = [x["center"] for x in ra] == [x["center"] for x in rb]
    same_f = same_paths and all(x["F"] == y["F"] for x, y in zip(ra, rb))
    print(f"{len(ra)} paths; same paths: {same_paths}; F bitwise identical on every path: {same_f}")
    print("| tree | plan [ms] | motion [ms] | build incl. timing [ms] | check [ms] | rest of motion [ms] | "
          "plan + motion [ms] | motions ok |")
    print("|---|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        col = {k: [x[k] for x in r] for k in ("plan_ms", "motion_ms", "build_ms", "check_ms")}
        total = [x["plan_ms"] + x["motion_ms"] for x in r]
        rest = [x["motion_ms"] - x["build_ms"] - x["check_ms"] for x in r]
        print(f"| {name} | {_spread(col['plan_ms'])} | {_spread(col['motion_ms'])} | {_spread(col['build_ms'])} | "
              f"{_spread(col['check_ms'])} | {_spread(rest)} | {_spread(total)} | {sum(x['ok'] for x in r)}/{len(r)} |")
    for name, r in rows.items():
        parts = sorted({k for x in r for k in x.get("parts_ms", {})})
        print(f"  {name} medians [ms]: " + ", ".join(f"{k} {np.median([x['parts_ms'].get(k, 0.0) for x in r]):.2f}"
                                                     for k in parts))
    for name, r in rows.items():
        refused = sorted({x["message"] for x in r if not x["ok"]})
        for msg in refused:
            print(f"  {name} refused ({sum(x['message'] == msg for x in r)}x): {msg}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_motion_ab", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=50)
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--out", help="JSON lines file to write (one line per path)")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two --out files")
    args = ap.parse_args(argv)
    if args.compare:
        compare(*args.compare)
    elif args.out:
        measure(args.cases, args.seed, args.out)
    else:
        ap.error("give --out FILE or --compare A B")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
