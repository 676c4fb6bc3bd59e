"""The motion from a moving robot, as the planner node builds it, split by part (issue 17 item 1, "motion").

For r = 3, ``--cases`` random 221-pose circles (radius 0.175 m, the centres of ``bench_latency``), each path
is planned from where the previous motion has brought the robot and its motion built from a moving robot:
the take-over 100 ms after the path "arrives" (the node's ``takeover_lead_ms``), the next path 315 ms after
that take-over (``bench_latency --gap 0.3`` plus a round trip). What is timed is the node's "motion" mark:
``tracker.state_at(takeover)``, ``motion_for_plan`` (stop along the running motion, reconfiguration,
timing, motion check, joint-limit check), ``hand_over`` and ``tracker.send``. The parts inside are timed
by wrapping the names ``motion_for_plan`` and ``build_trajectory`` call (so their sum is a little below the
total). No ROS: the tracker and the hand-over are the core's.

``--idle-ms`` sleeps that long before each path, which is then planned (timed too) and its motion built at
once, as in the node: after a pause the same work takes longer on these machines (what the core had in its
caches is gone), which is what a node that waits between paths sees.

    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_motion_moving --cases 40
    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_motion_moving --cases 40 --idle-ms 300
    OMP_NUM_THREADS=1 python -m prrr_planner.tools.bench_motion_moving --cases 40 --idle-ms 300 --substeps 1
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

import prrr_planner.core.execution.trajectory as trajectory_module
import prrr_planner.core.motion as motion_module
from prrr_planner.core.execution.handover import hand_over
from prrr_planner.core.execution.tracker import JointReading, Tracker
from prrr_planner.core.motion import MotionSettings, RobotState, motion_for_plan
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools.bench_latency import feasible_circles

MS = 1_000_000
LEAD_NS = 100 * MS                   # the node's takeover_lead_ms
NEXT_NS = 315 * MS                   # from a take-over to the next path's arrival
EARLY_NS = 20 * MS                   # the node's max_clock_offset_ms
PARTS = ((trajectory_module, "smooth_stop", "stop along the running motion"),
         (trajectory_module, "search", "reconfiguration search"),
         (trajectory_module, "_timed_motion", "timing (incl. waypoint poses)"),
         (motion_module, "build_trajectory", "build (stop + reconfiguration + IK + timing)"),
         (motion_module, "check_motion", "motion check"),
         (motion_module, "limits_exceeded", "joint-limit check"))


def timed_parts(times: dict[str, list[float]]) -> None:
    """Wrap the parts' names in their modules so that each call's wall time [ms] lands in ``times``."""
    for module, name, label in PARTS:
        inner = getattr(module, name)

        def timed(*args, _inner=inner, _label=label, **kwargs):
            t = time.perf_counter()
            out = _inner(*args, **kwargs)
            times[_label].append((time.perf_counter() - t) * 1e3)
            return out
        setattr(module, name, timed)


def run(cases: int, idle_s: float, seed: int, warmup: int = 3, substeps: int | None = None) -> dict[str, list[float]]:
    """Motions from a moving robot; per part the wall times [ms] of the timed cases (after ``warmup``).

    ``substeps``: the motion check's samples per segment (None: ``MotionSettings``' default).
    """
    planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(3), time_budget=None, stagnation=8,
                                           stagnation_tol=1e-2, seed=seed)
    robot = planner.robot
    settings = MotionSettings() if substeps is None else MotionSettings(substeps=substeps)
    circles = feasible_circles(cases + warmup, 0.175, 221, 3, np.random.default_rng(seed))
    times: dict[str, list[float]] = defaultdict(list)
    timed_parts(times)
    tracker = Tracker(robot)
    now = 10**18
    home = RobotState.at_rest(robot)
    tracker.follow([JointReading(now - k * 50 * MS, home.joints, None) for k in (3, 2, 1, 0)])
    for i, path in enumerate(circles):
        time.sleep(idle_s)
        t0 = time.perf_counter()
        plan = planner.plan(path, tracker.state_at(now))
        planned = (time.perf_counter() - t0) * 1e3
        if plan.success:
            before = {label: len(times[label]) for _, _, label in PARTS}
            t0 = time.perf_counter()
            takeover = now + LEAD_NS
            motion = motion_for_plan(planner, plan, tracker.state_at(takeover), settings)
            if motion.success:
                ho = hand_over(robot, tracker.timeline, now - EARLY_NS, takeover, motion.trajectory, tracker.hold_pose)
                tracker.send(ho.stamp_ns, takeover, ho.trajectory, now - 5 * LEAD_NS)
                tracker.commit()
            total = (time.perf_counter() - t0) * 1e3
            if i < warmup or not motion.success:
                for k, n in before.items():
                    del times[k][n:]
            else:
                times["plan (from the robot's state)"].append(planned)
                times["motion (the node's mark)"].append(total)
        now += LEAD_NS + NEXT_NS
    return times


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="bench_motion_moving", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=40, help="circles (default 40)")
    ap.add_argument("--idle-ms", type=float, default=0.0, help="sleep before each path, ms (default 0)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the centres and the optimizer")
    ap.add_argument("--substeps", type=int, default=None,
                    help=f"the motion check's samples per segment (default {MotionSettings().substeps})")
    args = ap.parse_args(argv)
    times = run(args.cases, args.idle_ms / 1e3, args.seed, substeps=args.substeps)
    n = len(times["motion (the node's mark)"])
    substeps = MotionSettings().substeps if args.substeps is None else args.substeps
    print(f"{n} motions from a moving robot (r = 3, 221-pose circles), {args.idle_ms:g} ms idle before each, "
          f"{substeps} check samples a segment; medians [p95], ms:")
    for label, values in times.items():
        print(f"  {label:46s} {np.median(values):6.3f} [{np.percentile(values, 95):6.3f}]  ({len(values)} calls)")


if __name__ == "__main__":
    main()
