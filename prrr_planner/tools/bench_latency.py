"""bench_latency: path published -> trajectory received, over DDS, for circles at random feasible places.

Starts the planner (r = 3, its default parameters unless given) and the controller as processes, then
publishes ``--paths`` circles one after another (each after the previous trajectory arrived) and
prints p50/p95/p99 of the end-to-end latency and of the node's own planning time.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.maps.path_cover import PathCoverer
from prrr_planner.resources import default_map
from prrr_planner.tools.paths import circle
from prrr_planner.tools.ros_env import loopback_domain


def feasible_circles(n: int, radius: float, rng: np.random.Generator) -> list[np.ndarray]:
    """Circles whose every resampled point lies in the r = 3 map's domain (reachable for every sample)."""
    m = load_map(default_map(3))
    coverer = PathCoverer(m)
    out = []
    while len(out) < n:
        c = (rng.uniform(radius, 1.2 - radius), rng.uniform(radius, 1.1 - radius))
        path = circle(c, radius, 220)
        if coverer.in_domain(path[:, :2]).all():           # constant yaw: the vertices decide
            out.append(path)
    return out


def percentiles(values) -> str:
    p = np.percentile(values, [50, 95, 99])
    return (f"p50 {p[0]:.2f} ms, p95 {p[1]:.2f} ms, p99 {p[2]:.2f} ms "
            f"(mean {np.mean(values):.2f}, max {np.max(values):.2f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_latency", description=__doc__)
    ap.add_argument("--paths", type=int, default=200)
    ap.add_argument("--radius", type=float, default=0.175, help="circle radius, m (0.175, as in Table II)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE", help="planner parameter")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    domain = loopback_domain()
    from prrr_planner.nodes.client import running_nodes
    paths = feasible_circles(args.paths, args.radius, np.random.default_rng(args.seed))
    logdir = Path(tempfile.mkdtemp(prefix="prrr_latency_"))
    ros_args = [a for p in args.param for a in ("-p", p)]
    nodes = {"planner": ("planner_node", ros_args), "controller": ("controller_node", [])}
    try:
        with running_nodes(nodes, domain_id=domain, log_dir=logdir) as run:
            client = run.client
            latency, planning, handling, splits, failures = [], [], [], [], 0
            reasons = Counter()
            for path in paths:
                n = len(client.inbox["trajectory_raw"].messages)
                stamp = client.publish_path(path)
                t0 = client.published_at
                out = client.outcome(stamp, timeout=10.0)
                if out is None or out["status"] != "ok":
                    failures += 1
                    reasons[(out or {}).get("reason", "no outcome")[:90]] += 1
                    continue
                if client.inbox["trajectory_raw"].wait_for(lambda m: True, 10.0, since=n) is None:
                    failures += 1
                    continue
                latency.append((client.inbox["trajectory_raw"].times[n] - t0) * 1e3)
                planning.append(float(out["planning_time_ms"]))
                handling.append(float(out["handling_time_ms"]))
                splits.append([float(out["queued_ms"])] + [float(v) for v in out["time_split_ms"].split()])
    except RuntimeError as exc:
        print(f"{exc} (logs in {logdir})", file=sys.stderr)
        return 1
    print(f"{len(latency)} of {len(paths)} paths planned ({failures} failed), circles r = {args.radius} m, "
          f"controller running, planner params {args.param or 'defaults'}")
    for reason, count in reasons.most_common(5):
        print(f"  refused {count}x: {reason}")
    print(f"end-to-end latency (path published -> trajectory received): {percentiles(latency)}")
    print(f"node's planning time (optimizer, incl. resampling and cover): {percentiles(planning)}")
    print(f"node's handling time (message in -> outcome, incl. the controller's answer): {percentiles(handling)}")
    med = np.median(np.array(splits), axis=0)
    print("  of it, medians: " + ", ".join(f"{name} {v:.2f} ms" for name, v in
                                          zip(("queued", "decode + robot state", "plan", "motion (trajectory + check)",
                                               "publish", "controller's answer"), med)))
    print("targets: p50 <= 5 ms, p99 <= 15 ms")
    if args.json:
        Path(args.json).write_text(json.dumps({"latency_ms": latency, "planning_ms": planning,
                                               "handling_ms": handling, "failures": failures}))
    return 0 if latency else 1


if __name__ == "__main__":
    raise SystemExit(main())
