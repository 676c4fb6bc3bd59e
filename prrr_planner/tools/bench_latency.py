"""bench_latency: path published -> trajectory received over DDS, the planner against its floor, in one run.

Starts the planner and the controller as processes (and, for the floor, ``tools/echo_node`` in the
namespace ``/floor``: raw Path in, the bytes of a trajectory the planner sent in the warm-up out, the
same relative topic names). A lean client (one raw Path publisher and one raw trajectory subscription
per target, gc off) sends pre-serialized circles, one after another, and times each path -> trajectory
round trip; rounds alternate between the planner and the floor. The planner's own split (queued, decode + robot state,
plan, motion, publish, controller's answer) is read from /diagnostics after the timed trips, never
during them. The idle cost of a robot at rest is measured by ``tools/bench_idle``.

    python -m prrr_planner.tools.bench_latency --rounds 4 --trips 30 --redundancy 3 --points 221
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import tempfile
import threading
import time
from collections import Counter
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path as FilePath

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.maps.path_cover import PathCoverer
from prrr_planner.nodes.cdr import encode_path
from prrr_planner.nodes.client import node_code, start_node, stop
from prrr_planner.nodes.common import PATHS, TRAJECTORIES
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools import echo_node
from prrr_planner.tools.paths import circle
from prrr_planner.tools.ros_env import loopback_domain

PLANNER, FLOOR = "", "/floor"            # the targets' namespaces: the planner's, the echo node's
SPLIT = ("decode + robot state", "plan", "motion (trajectory + check)", "publish", "controller's answer")


def feasible_circles(n: int, radius: float, poses: int, redundancy: int,
                     rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` circles of ``poses`` poses whose every resampled point lies in the r-map's domain."""
    coverer = PathCoverer(load_map(default_map(redundancy)))
    out = []
    while len(out) < n:
        c = (rng.uniform(radius, 1.2 - radius), rng.uniform(radius, 1.1 - radius))
        path = circle(c, radius, poses - 1)                 # closed: poses - 1 segments
        if coverer.in_domain(path[:, :2]).all():           # constant yaw: the vertices decide
            out.append(path)
    return out


# -- the lean client ------------------------------------------------------------------------------
@dataclass
class RoundTrip:
    """One path -> trajectory round trip [ms]: end to end, and of it the client's own pickup.

    ``pickup_ms`` is the time from the client's rmw receiving the trajectory (its receive info) to
    the callback: executor wake-up and take, on the client's side only.
    """

    latency_ms: float
    pickup_ms: float


@dataclass
class Target:
    """One publisher and one raw subscription, and the arrivals on it (perf_counter_ns, rmw received ns)."""

    publisher: object
    subscription: object = None
    arrivals: list = field(default_factory=list)
    last: bytes = b""
    cond: threading.Condition = field(default_factory=threading.Condition)

    def arrive(self, data: bytes, info) -> None:
        now = time.perf_counter_ns()                        # first thing: the arrival as the client sees it
        with self.cond:
            self.arrivals.append((now, info["received_timestamp"]))
            self.last = data
            self.cond.notify_all()


class LeanClient:
    """Per namespace one Path publisher and one raw trajectory subscription, spun in one thread; nothing else.

    A /diagnostics reader sits in a second node that is not spun while trips are timed: DDS keeps
    what arrives in its history, and :meth:`outcomes` reads it afterwards.
    """

    def __init__(self, namespaces, name: str = "prrr_latency_client"):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(f"{name}_{os.getpid()}", context=self.context)
        self.targets = {}
        for ns in namespaces:
            t = Target(self.node.create_publisher(Path, f"{ns}/prrr_planner/path", PATHS))
            t.subscription = self.node.create_subscription(JointTrajectory, f"{ns}/prrr_controller/joint_trajectory",
                                                           t.arrive, TRAJECTORIES, raw=True)
            self.targets[ns] = t
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin.start()
        self._diag_node = Node(f"{name}_diagnostics_{os.getpid()}", context=self.context)
        self._statuses = []
        # KEEP_LAST (not KEEP_ALL): an unread history never holds back the nodes' writers.
        self._diag_node.create_subscription(DiagnosticArray, "/diagnostics", self._statuses.append,
                                            QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
        self._diag_executor = SingleThreadedExecutor(context=self.context)
        self._diag_executor.add_node(self._diag_node)

    def wait_matched(self, ns: str, timeout: float) -> bool:
        """Until our path publisher has a reader and our trajectory reader a writer (both for ``ns``)."""
        t = self.targets[ns]
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if t.publisher.get_subscription_count() >= 1 and t.subscription.get_publisher_count() >= 1:
                return True
            time.sleep(0.02)
        return False

    def trip(self, ns: str, data: bytes, timeout: float) -> RoundTrip | None:
        """Publish ``data`` (CDR bytes of a Path) and wait for the next trajectory on ``ns``; None on timeout."""
        t = self.targets[ns]
        with t.cond:
            n = len(t.arrivals)
        wall = time.time_ns()
        t0 = time.perf_counter_ns()
        t.publisher.publish(data)
        with t.cond:
            if not t.cond.wait_for(lambda: len(t.arrivals) > n, timeout):
                return None
            arrived, received = t.arrivals[n]
        latency = arrived - t0
        return RoundTrip(latency / 1e6, (latency - (received - wall)) / 1e6)

    def outcomes(self, settle: float = 0.2) -> dict[str, dict]:
        """The planner's path outcomes on /diagnostics so far, by path stamp ('sec.nanosec')."""
        seen = -1
        while seen != len(self._statuses):
            seen = len(self._statuses)
            self._diag_executor.spin_once(timeout_sec=settle)
        out = {}
        for arr in self._statuses:
            for s in arr.status:
                if s.name.endswith("prrr_planner: path"):
                    values = {kv.key: kv.value for kv in s.values}
                    out[values.get("path_stamp", "")] = values
        return out

    def close(self) -> None:
        self._diag_executor.shutdown()
        self.executor.shutdown()
        self._diag_node.destroy_node()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._spin.join(timeout=2.0)


# -- the processes --------------------------------------------------------------------------------
def wait_ready(procs: dict, logs: dict, timeout: float) -> None:
    """Until every process logged its 'ready:' line; RuntimeError (with the log's tail) if one exits first."""
    deadline = time.monotonic() + timeout
    waiting = set(procs)
    while waiting:
        for name in list(waiting):
            text = FilePath(logs[name]).read_text(errors="replace")
            if "ready:" in text:
                waiting.discard(name)
            elif procs[name].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{name} did not come up (rc {procs[name].poll()}): {text[-1500:]}")
        time.sleep(0.1)


@contextmanager
def node_processes(domain: int, log_dir: FilePath, planner_args: list[str], controller_args: list[str]):
    """The planner and the controller as processes, once both are ready; yields (procs, logs); stops them."""
    with ExitStack() as stack:
        procs, logs = {}, {name: log_dir / f"{name}.log" for name in ("planner", "controller")}
        try:
            for name, module, args in (("planner", "planner_node", planner_args),
                                       ("controller", "controller_node", controller_args)):
                procs[name] = start_node(module, *args, domain_id=domain,
                                         log=stack.enter_context(open(logs[name], "w")))
            wait_ready(procs, logs, timeout=180.0)          # the first start compiles the kernels
            yield procs, logs
        finally:
            for proc in procs.values():
                stop(proc)


def floor_process(stack: ExitStack, domain: int, log_dir: FilePath, answer: FilePath | None = None):
    """The echo node in /floor, stopped when ``stack`` closes, once it is ready."""
    log = log_dir / "echo.log"
    proc = echo_node.start(domain, stack.enter_context(open(log, "w")), answer, FLOOR)
    stack.callback(stop, proc)
    wait_ready({"echo": proc}, {"echo": log}, 30.0)
    return proc


def robot_args(redundancy: int, log_dir: FilePath) -> list[str]:
    """``-p robot_config:=`` of a copy of the shipped robot with ``redundancy``; none for the shipped r."""
    data = yaml.safe_load(default_robot_yaml().read_text())
    robot = data.get("robot", data)
    if robot.get("redundancy") == redundancy:
        return []
    robot["redundancy"] = redundancy
    path = log_dir / f"robot_r{redundancy}.yaml"
    path.write_text(yaml.safe_dump(data))
    return ["-p", f"robot_config:={path}"]


# -- the timed run --------------------------------------------------------------------------------
def warm(client: LeanClient, ns: str, paths: list[bytes], timeout: float) -> None:
    """Untimed trips until every one of ``paths`` came back in a row (the first may meet a node still discovering)."""
    deadline, done = time.monotonic() + timeout, 0
    while done < len(paths):
        if time.monotonic() > deadline:
            raise RuntimeError(f"no trajectory back from {ns or '/'} in {timeout:g} s")
        done = done + 1 if client.trip(ns, paths[done], 5.0) else 0


def run_rounds(client: LeanClient, paths: list[bytes], args, floor: bool) -> dict:
    """Alternating rounds of ``args.trips`` round trips to the planner and the floor; RoundTrips by target."""
    results = {PLANNER: [], FLOOR: []}
    lost = {PLANNER: 0, FLOOR: 0}
    order = [PLANNER, FLOOR] if floor else [PLANNER]
    for r in range(args.rounds):
        for ns in order if r % 2 == 0 else order[::-1]:
            for data in paths[r * args.trips:(r + 1) * args.trips]:      # the floor echoes the same paths
                trip = client.trip(ns, data, args.timeout)
                if trip is None:
                    lost[ns] += 1
                else:
                    results[ns].append(trip)
                time.sleep(args.gap)          # the planner answers the controller and draws markers after sending
    return {"trips": results, "lost": lost}


def percentiles(values) -> str:
    if not len(values):
        return "no data"
    p = np.percentile(values, [50, 95, 99])
    return f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} ms (mean {np.mean(values):.2f}, max {np.max(values):.2f})"


def split_table(outcomes: list[dict]) -> tuple[np.ndarray, list[str]]:
    """(rows of queued, the five split times, planning, handling [ms]; the column names) of ok outcomes."""
    names = ["queued", *SPLIT, "planning_time (optimizer)", "handling (in -> outcome)"]
    rows = [[float(o["queued_ms"]), *map(float, o["time_split_ms"].split()), float(o["planning_time_ms"]),
             float(o["handling_time_ms"])] for o in outcomes if o.get("status") == "ok"]
    return np.array(rows).reshape(-1, len(names)), names


def report(res: dict, outcomes: list[dict], args) -> dict:
    """Print the figures; returns them (for --json)."""
    lat = {ns: np.array([t.latency_ms for t in trips]) for ns, trips in res["trips"].items()}
    pick = {ns: np.array([t.pickup_ms for t in trips]) for ns, trips in res["trips"].items()}
    print(f"{args.rounds} rounds x {args.trips} round trips, r = {args.redundancy}, {args.points}-pose circles "
          f"(radius {args.radius} m), controller running, gap {args.gap * 1e3:g} ms, load {os.getloadavg()[0]:.2f}")
    print(f"the nodes' code: {node_code()}")
    for ns, label in ((PLANNER, "planner + controller"), (FLOOR, "floor (echo node)   ")):
        if len(lat[ns]) or res["lost"][ns]:
            print(f"{label} p50 / p95 / p99: {percentiles(lat[ns])}; {res['lost'][ns]} lost; client pickup "
                  f"median {np.median(pick[ns]) if len(pick[ns]) else float('nan'):.2f} ms")
    table, names = split_table(outcomes)
    ok = len(table)
    print(f"inside the planner ({ok} ok outcomes of {len(outcomes)}; medians, p95 in brackets):")
    for reason, count in Counter(o.get("reason", "")[:100] for o in outcomes if o.get("status") != "ok").items():
        print(f"  not ok {count}x: {reason}")
    if ok:
        med, p95 = np.median(table, axis=0), np.percentile(table, 95, axis=0)
        print("  " + ", ".join(f"{n} {m:.2f} [{p:.2f}]" for n, m, p in zip(names, med, p95)))
        until = table[:, :5].sum(axis=1)
        print(f"  path in -> trajectory published: {np.median(until):.2f} ms median")
    if ok and len(lat[PLANNER]) and len(lat[FLOOR]):
        bound = np.median(table[:, 2]) + np.median(lat[FLOOR]) + 1.5
        print(f"issue 17 targets: p50 {np.median(lat[PLANNER]):.2f} <= plan + floor + 1.5 = {bound:.2f} ms; "
              f"p99 {np.percentile(lat[PLANNER], 99):.2f} <= 15 ms; motion p50 {np.median(table[:, 3]):.2f} <= 1.5 ms")
        # Read with "the plan's own time" = the planner's own work (in -> published), the bound is on the edge.
        edge = np.median(until) + np.median(lat[FLOOR]) + 1.5
        print(f"  the same p50 against the planner's own time: <= in -> published + floor + 1.5 = {edge:.2f} ms")
    return {"latency_ms": {ns or "/": v.tolist() for ns, v in lat.items()},
            "pickup_ms": {ns or "/": v.tolist() for ns, v in pick.items()}, "lost": res["lost"],
            "split_names": names, "split_ms": table.tolist()}


def bench(args) -> int:
    domain = loopback_domain()
    log_dir = FilePath(tempfile.mkdtemp(prefix="prrr_latency_"))
    n = args.rounds * args.trips
    circles = feasible_circles(n + args.warmup, args.radius, args.points, args.redundancy,
                               np.random.default_rng(args.seed))
    paths = [encode_path(c, "prrr_base", (i + 1, 0)) for i, c in enumerate(circles)]
    planner_args = robot_args(args.redundancy, log_dir) + [a for p in args.param for a in ("-p", p)]
    gc.disable()                               # no collection pause inside a timed trip (the client's side)
    client = None
    try:
        with node_processes(domain, log_dir, planner_args, robot_args(args.redundancy, log_dir)) as _, \
                ExitStack() as stack:
            client = LeanClient([PLANNER, FLOOR] if args.floor else [PLANNER])
            if not client.wait_matched(PLANNER, 30.0):
                raise RuntimeError("the planner's path and trajectory topics did not match")
            warm(client, PLANNER, paths[:args.warmup], 60.0)
            if args.floor:                     # the floor answers with the planner's own bytes
                answer = log_dir / "trajectory.cdr"
                answer.write_bytes(client.targets[PLANNER].last)
                floor_process(stack, domain, log_dir, answer)
                if not client.wait_matched(FLOOR, 30.0):
                    raise RuntimeError("the echo node's topics did not match")
                warm(client, FLOOR, paths[:args.warmup], 30.0)
            gc.freeze()
            time.sleep(args.gap)               # the last warm-up path is confirmed first, as between timed trips
            res = run_rounds(client, paths[args.warmup:], args, args.floor)
            time.sleep(0.5)                    # the last outcome follows the last trajectory
            outcomes = list(client.outcomes().values())
    except RuntimeError as exc:
        print(f"{exc} (logs in {log_dir})", file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
        gc.enable()
    stamps = {f"{i + 1}.{0:09d}" for i in range(args.warmup, args.warmup + n)}
    figures = report(res, [o for o in outcomes if o.get("path_stamp") in stamps], args)
    if args.json:
        FilePath(args.json).write_text(json.dumps(figures))
    return 0 if len(figures["latency_ms"]["/"]) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_latency", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=4, help="rounds per target, alternating (default 4)")
    ap.add_argument("--trips", type=int, default=50, help="round trips per round (default 50)")
    ap.add_argument("--redundancy", type=int, default=3, choices=(1, 2, 3), help="the planner's r (default 3)")
    ap.add_argument("--points", type=int, default=221, help="poses per circle (default 221)")
    ap.add_argument("--radius", type=float, default=0.175, help="circle radius, m (0.175, as in Table II)")
    ap.add_argument("--no-floor", dest="floor", action="store_false", help="planner only, no echo node")
    ap.add_argument("--gap", type=float, default=0.3,
                    help="pause after each trajectory arrived, s (default 0.3: the planner confirms each path "
                         "from the joint states for about 0.2 s, a path sent sooner waits for that)")
    ap.add_argument("--timeout", type=float, default=2.0, help="a trip without answer this long is lost, s")
    ap.add_argument("--warmup", type=int, default=3, help="untimed paths before the rounds (default 3)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the circles' centres")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE", help="planner parameter")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    if min(args.rounds, args.trips, args.points - 1, args.warmup) < 1:
        ap.error("--rounds, --trips and --warmup must be >= 1, --points >= 2")
    return bench(args)


if __name__ == "__main__":
    raise SystemExit(main())
