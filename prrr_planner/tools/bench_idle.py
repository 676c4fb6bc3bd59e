"""bench_idle: the CPU a robot at rest costs, per node process, for one robot or several side by side.

Starts ``--robots`` planner + controller pairs (one robot: in the root namespace; several: ``/robot_1`` ...
``/robot_N``, as ``multi_robot.launch.py``) and, for the floor, a trivial rclpy echo node; waits until they
are ready, lets discovery settle, then reads each process's CPU time (user + system, all threads) over
``--seconds`` with the robots at rest and no client.

    python -m prrr_planner.tools.bench_idle --seconds 30
    python -m prrr_planner.tools.bench_idle --seconds 30 --robots 3
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path as FilePath

from prrr_planner.nodes.client import start_node, stop
from prrr_planner.tools import echo_node
from prrr_planner.tools.bench_latency import FLOOR, robot_args, wait_ready
from prrr_planner.tools.ros_env import loopback_domain
from prrr_planner.tools.soak.processes import ProcessProbe


def start_robots(stack: ExitStack, domain: int, log_dir: FilePath, robots: int, redundancy: int) -> dict:
    """Planner and controller processes of ``robots`` robots, once all are ready (stopped with ``stack``)."""
    procs, logs = {}, {}
    namespaces = [""] if robots == 1 else [f"/robot_{k + 1}" for k in range(robots)]
    for ns in namespaces:
        remap = ["-r", f"__ns:={ns}"] if ns else []
        for name, module in (("planner", "planner_node"), ("controller", "controller_node")):
            key = f"{ns.strip('/') + ' ' if ns else ''}{name}"
            logs[key] = log_dir / f"{key.replace(' ', '_')}.log"
            procs[key] = start_node(module, *remap, *robot_args(redundancy, log_dir), domain_id=domain,
                                    log=stack.enter_context(open(logs[key], "w")))
            stack.callback(stop, procs[key])
    wait_ready(procs, logs, timeout=240.0)               # the first start compiles the kernels
    return procs


def measure(procs: dict, seconds: float) -> tuple[dict, float]:
    """CPU seconds of each process over ``seconds`` of wall time, and the wall time."""
    probe = ProcessProbe()
    before = {name: probe.cpu_seconds(p.pid) for name, p in procs.items()}
    t0 = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - t0
    after = {name: probe.cpu_seconds(p.pid) for name, p in procs.items()}
    gone = [name for name in procs if before[name] is None or after[name] is None]
    if gone:
        raise RuntimeError(f"{', '.join(gone)} exited during the measurement")
    return {name: after[name] - before[name] for name in procs}, wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_idle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="measured window, s (default 30)")
    ap.add_argument("--robots", type=int, default=1, help="planner + controller pairs (default 1)")
    ap.add_argument("--redundancy", type=int, default=3, choices=(1, 2, 3), help="the planners' r (default 3)")
    ap.add_argument("--no-floor", dest="floor", action="store_false", help="no echo node")
    args = ap.parse_args(argv)
    if args.robots < 1 or args.seconds <= 0:
        ap.error("--robots must be >= 1 and --seconds > 0")
    domain, log_dir = loopback_domain(), FilePath(tempfile.mkdtemp(prefix="prrr_idle_"))
    try:
        with ExitStack() as stack:
            procs = start_robots(stack, domain, log_dir, args.robots, args.redundancy)
            if args.floor:
                log = log_dir / "echo.log"
                procs["echo (floor)"] = echo_node.start(domain, stack.enter_context(open(log, "w")), None, FLOOR)
                stack.callback(stop, procs["echo (floor)"])
                wait_ready({"echo (floor)": procs["echo (floor)"]}, {"echo (floor)": log}, 30.0)
            time.sleep(2.0)                          # discovery's start-up traffic stays out of the window
            spent, wall = measure(procs, args.seconds)
    except RuntimeError as exc:
        print(f"{exc} (logs in {log_dir})", file=sys.stderr)
        return 1
    print(f"idle over {wall:.1f} s, {args.robots} robot(s) at rest, no client (load {os.getloadavg()[0]:.2f}):")
    for name, cpu in spent.items():
        print(f"  {name}: {100 * cpu / wall:.2f} % of a core ({cpu:.2f} s CPU)")
    nodes = [cpu for name, cpu in spent.items() if not name.startswith("echo")]
    print(f"  all robots' nodes: {100 * sum(nodes) / wall:.2f} % of a core")
    print("issue 17 targets: planner <= 3 %, controller <= 6 % at 100 Hz; three robots <= 25 % in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
