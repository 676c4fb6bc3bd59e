"""bench_motion_moving: each timed motion's parts were timed inside it (the wrappers see the same calls)."""

from __future__ import annotations

from prrr_planner.tools import bench_motion_moving as bench


def test_the_parts_are_timed_inside_each_motion():
    times = bench.run(cases=3, idle_s=0.0, seed=0, warmup=1)
    total = times["motion (the node's mark)"]
    assert len(total) == 3
    build, check = times["build (stop + reconfiguration + IK + timing)"], times["motion check"]
    limits = times["joint-limit check"]
    assert len(build) == len(check) == len(limits) == 3            # warm-up calls dropped, one per motion
    for t, b, c, lim in zip(total, build, check, limits):
        assert b + c + lim <= t
    # Every motion starts from a moving robot: the stop along the running motion is built each time.
    assert len(times["stop along the running motion"]) == 3
    plans = times["plan (from the robot's state)"]            # timed apart from its motion, one per motion
    assert len(plans) == 3 and all(p > 0 for p in plans)
