"""The soak run: starts the nodes, streams random paths (with optional faults) and records what comes back."""

from __future__ import annotations

import hashlib
import os
import pickle
import struct
import sys
import threading
import time
from collections import Counter, defaultdict, deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prrr_planner.nodes.protocol import EXECUTION_STATUS, PATH_STATUS
from prrr_planner.tools.paths import circle
from prrr_planner.tools.soak.faults import controller_parameters, kill_loop, stall_loop
from prrr_planner.tools.soak.processes import ProcessProbe, load_average
from prrr_planner.tools.soak.summary import Recording, Sample

PACKAGE = Path(__file__).resolve().parents[2]          # prrr_planner/: what the node processes import


# -- paths ----------------------------------------------------------------------------------------
def random_path(rng: np.random.Generator) -> tuple[str, np.ndarray]:
    """A small circle, arc or line around the middle of the workspace, yaw 0: (kind, poses (N, 3))."""
    kind = rng.choice(["circle", "arc", "line"], p=[0.4, 0.3, 0.3])
    c = np.array([rng.uniform(0.50, 0.70), rng.uniform(0.38, 0.52)])
    r = rng.uniform(0.03, 0.08)
    if kind == "circle":
        return "circle", circle(c, r, int(rng.integers(60, 201)))
    if kind == "arc":
        a0 = rng.uniform(0.0, 2.0 * np.pi)
        t = a0 + np.linspace(0.0, rng.uniform(0.5, 1.5) * np.pi, int(rng.integers(30, 151)))
        return "arc", np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t), np.zeros(t.size)])
    a = rng.uniform(0.0, 2.0 * np.pi)
    d = np.array([np.cos(a), np.sin(a)]) * r          # a line of length 2r through c
    s = np.linspace(-1.0, 1.0, int(rng.integers(8, 81)))[:, None]
    xy = c + s * d
    return "line", np.column_stack([xy, np.zeros(len(xy))])


def code_fingerprint(root: Path = PACKAGE) -> str:
    """The package source the node processes import: a hash of its .py files and the newest one's mtime.

    Others may edit the working tree while a soak runs; this names the version a run measured (the
    soak's own files count in the hash, not as the newest).
    """
    files = sorted(root.rglob("*.py"))
    h = hashlib.sha1()
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    own = Path(__file__).resolve().parent
    newest = max((f for f in files if own not in f.resolve().parents), key=lambda f: f.stat().st_mtime)
    return (f"sha1 {h.hexdigest()[:12]} of {len(files)} files, newest {newest.relative_to(root)} "
            f"{time.strftime('%H:%M:%S', time.localtime(newest.stat().st_mtime))}")


def _soak_client(soak: Soak):
    """A PlannerClient that keeps only what a long run needs (no trajectory/pose messages in memory)."""
    from prrr_planner.nodes.client import PlannerClient

    class Client(PlannerClient):
        def _sub(self, kind, topic, key, qos):
            sub = self.node.create_subscription
            if key == "trajectory":                  # every one kept raw, for the execution check after the run
                self.subscriptions[key] = sub(kind, topic, soak.on_trajectory, qos, raw=True)
            elif key in ("pose", "actuators"):       # counted, never deserialized or kept
                self.subscriptions[key] = sub(kind, topic, lambda _d: None, qos, raw=True)
            elif key == "joint_states":
                self.subscriptions[key] = sub(kind, topic, soak.on_joint_states, qos, raw=True)
            elif key == "diagnostics":
                self.subscriptions[key] = sub(kind, topic, lambda msg: soak.on_diagnostics(self, msg), qos)
            else:
                super()._sub(kind, topic, key, qos)

    client = Client()
    # PlannerClient also keeps every trajectory as CDR bytes (latency figures; not through _sub): a long
    # run would hold them all, so the soak drops that subscription.
    raw = client.subscriptions.pop("trajectory_raw", None)
    if raw is not None:
        client.node.destroy_subscription(raw)
        client.inbox.pop("trajectory_raw", None)
    return client


# -- the nodes, the client and what they say -------------------------------------------------------
class Soak:
    """The nodes, the client and everything recorded during one run (callbacks on the client's thread)."""

    def __init__(self, args, domain: int, logdir: Path):
        from prrr_planner.nodes.client import start_node
        self.args, self.domain, self.logdir = args, domain, logdir
        self.start_node = start_node
        self.lock = threading.Lock()
        self.outcomes = defaultdict(list)        # path stamp key -> [(client time, values)]
        self.verdicts = {}                       # trajectory stamp -> ("accepted" | "refused", reason, time)
        self.controller_events = Counter()       # other controller messages (done, execution errors)
        self.controller_state = ""
        self.sent = {}                           # path stamp key -> (kind, poses, client time)
        self.js_arrival = [[]]                   # per controller process: arrival times (monotonic)
        self.js_stamp = [[]]                     # per controller process: header stamps (s)
        self.js_bad = 0
        self.js_raw = []                         # every joint state (CDR bytes), for the execution check
        self.trajectories = []                   # (client time, CDR bytes) of every trajectory published
        self.executions = defaultdict(list)      # path_seq -> the planner's execution statuses' values
        self.last_poses = {}                     # path stamp key -> its last pose (3,)
        self.stalls = []                         # dicts: SIGSTOP time, SIGCONT time, controller state
        self.samples: list[Sample] = []
        self.probe = ProcessProbe()
        self.kills = []                          # dicts: kill time, up time, ...
        self.killed = set()                      # pids this run killed on purpose
        self.crashes = []
        self.recent = deque(maxlen=8)            # (monotonic, wall ns, serialized trajectory): the last ones
        self.dumps = []
        self.keep_diagnostics = 0                # > 0 while something waits on the client's inbox
        self.logs = []
        self.exit_codes = {}
        self.code = code_fingerprint()
        self.planner = start_node("planner_node", *[a for p in args.param for a in ("-p", p)],
                                  domain_id=domain, log=self._log("planner.log"))
        self.controllers = [self.start_controller()]
        self.client = _soak_client(self)
        self.execution_status = self.client.path_status.removesuffix(PATH_STATUS) + EXECUTION_STATUS

    @property
    def controller(self):
        return self.controllers[-1]

    def _log(self, name: str):
        log = open(self.logdir / name, "w")
        self.logs.append(log)
        return log

    def start_controller(self):
        log = self._log(f"controller.{len(getattr(self, 'controllers', []))}.log")
        params = controller_parameters(self.args.hardware, self.args.controller_param)
        return self.start_node("controller_node", *[a for p in params for a in ("-p", p)], domain_id=self.domain,
                               log=log)

    def on_trajectory(self, data: bytes) -> None:
        t = time.monotonic()
        self.recent.append((t, time.time_ns(), data))
        with self.lock:
            self.trajectories.append((t, data))

    def on_joint_states(self, data: bytes) -> None:
        t = time.monotonic()
        if len(data) < 12 or data[1] != 1:               # CDR little endian: header stamp at offset 4
            self.js_bad += 1
            return
        sec, nsec = struct.unpack_from("<iI", data, 4)
        with self.lock:
            self.js_arrival[-1].append(t)
            self.js_stamp[-1].append(sec + nsec * 1e-9)
            self.js_raw.append(data)

    def on_diagnostics(self, client, msg) -> None:
        t = time.monotonic()
        if self.keep_diagnostics:
            client.inbox["diagnostics"].add(msg)
        with self.lock:
            for s in msg.status:
                if s.name == client.path_status:
                    v = {kv.key: kv.value for kv in s.values}
                    if "path_stamp" in v:
                        self.outcomes[v["path_stamp"]].append((t, v))
                elif s.name == client.controller_status_name:
                    self._on_controller_status(t, s)
                elif s.name == self.execution_status:
                    v = {kv.key: kv.value for kv in s.values}
                    self.executions[v.get("path_seq", "")].append(v)

    def _on_controller_status(self, t: float, s) -> None:
        v = {kv.key: kv.value for kv in s.values}
        self.controller_state = v.get("state", self.controller_state)
        if v.get("accepted") == "true":
            self.verdicts.setdefault(v.get("trajectory_stamp", ""), ("accepted", "", t))
        elif v.get("refused") == "true":
            reason = s.message.removeprefix("trajectory refused: ")
            self.verdicts.setdefault(v.get("trajectory_stamp", ""), ("refused", reason, t))
        elif "trajectory_publishers" not in v:     # not the 1 Hz status: done, execution errors
            self.controller_events[s.message] += 1
            if "failed" in s.message:
                self._dump(t, s.message, v)

    def _dump(self, t: float, message: str, values: dict) -> None:
        """Keep the last trajectories the controller got before an execution failure (pickle in the logdir)."""
        path = self.logdir / f"execution_failure_{len(self.dumps)}.pkl"
        with open(path, "wb") as f:
            pickle.dump({"t": t, "wall_ns": time.time_ns(), "message": message, "values": values,
                         "trajectories": list(self.recent)}, f)
        self.dumps.append(str(path))

    # -- main and fault threads -------------------------------------------------------------------
    def wait_for_nodes(self, timeout: float) -> bool:
        with self.lock:
            self.keep_diagnostics += 1
        try:
            with self.client.inbox["diagnostics"].event:
                self.client.inbox["diagnostics"].messages.clear()
                self.client.inbox["diagnostics"].times.clear()
            return self.client.wait_for_nodes(timeout=timeout)
        finally:
            with self.lock:
                self.keep_diagnostics -= 1

    def publish(self, kind: str, poses: np.ndarray) -> str:
        sec, nsec = self.client.publish_path(poses)
        key = f"{sec}.{nsec:09d}"
        self.sent[key] = (kind, len(poses), time.monotonic())
        self.last_poses[key] = np.asarray(poses, dtype=float)[-1].copy()
        return key

    def wait_outcome(self, key: str, timeout: float):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if self.outcomes.get(key):
                    return self.outcomes[key][0][1]
            time.sleep(0.02)
        return None

    def cpu_seconds(self) -> dict:
        return {"planner": self.probe.cpu_seconds(self.planner.pid),
                "controller": self.probe.cpu_seconds(self.controller.pid)}

    def sample(self, stop: threading.Event) -> None:
        """Every second: resident memory of both nodes (and of this client), the load, any crash."""
        me = os.getpid()
        while not stop.is_set():
            self.samples.append(Sample(time.monotonic(), self.probe.rss_mib(self.planner.pid),
                                       self.probe.rss_mib(self.controller.pid), self.probe.rss_mib(me),
                                       load_average()))
            for name, proc in (("planner", self.planner), ("controller", self.controller)):
                if proc.poll() is not None and not any(c["pid"] == proc.pid for c in self.crashes) \
                        and proc.pid not in self.killed:
                    self.crashes.append({"process": name, "pid": proc.pid, "returncode": proc.returncode,
                                         "t": time.monotonic()})
            stop.wait(1.0)

    def close(self) -> None:
        from prrr_planner.nodes.client import stop
        self.client.close()
        self.exit_codes = {"planner": stop(self.planner), "controller": stop(self.controller)}
        for f in self.logs:
            f.close()


# -- the run --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Stream:
    """The stream of paths: its start and end [s, monotonic], publishes over one period late, bursts."""

    t0: float
    t_end: float
    late: int
    bursts: list


def warm_up(soak: Soak, timeout: float) -> tuple[str, float]:
    """Publish one path and wait for its outcome (the first plan compiles the kernels): (its key, wait [s])."""
    t_warm = time.monotonic()
    warm = soak.publish("warm-up", circle((0.6, 0.45), 0.05, 120))
    first = soak.wait_outcome(warm, timeout=timeout)
    warmup_s = time.monotonic() - t_warm
    if first is None:
        raise SystemExit(f"soak: no outcome for the warm-up path within {timeout:g} s (logs in {soak.logdir})")
    print(f"warm-up path: {first.get('status')} {first.get('reason', '')} after {warmup_s:.1f} s", flush=True)
    return warm, warmup_s


def stream(soak: Soak, args, rng: np.random.Generator) -> Stream:
    """Publish the paths at ``args.rate`` Hz (and the bursts) until done or the planner exits."""
    n_total = args.paths if args.duration is None else int(round(args.duration * args.rate))
    next_burst = min(args.burst_every, n_total / args.rate / 2) if args.burst else float("inf")
    progress = _progress(n_total, args.progress)
    t0 = time.monotonic()
    late = 0
    bursts = []
    for i in range(n_total):
        due = t0 + i / args.rate
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)
        elif now - due > 1.0 / args.rate:
            late += 1
        if soak.planner.poll() is not None:
            print(f"soak: the planner exited (rc {soak.planner.returncode}) at path {i}", file=sys.stderr)
            break
        if time.monotonic() - t0 >= next_burst:
            tb = time.monotonic()
            for _ in range(args.burst):
                soak.publish("burst", random_path(rng)[1])
            bursts.append({"t": tb - t0, "paths": args.burst, "publish_s": time.monotonic() - tb})
            next_burst += args.burst_every
        soak.publish(*random_path(rng))
        progress.update(1)
    progress.close()
    return Stream(t0, time.monotonic(), late, bursts)


def drain(soak: Soak, timeout: float) -> float:
    """Wait up to ``timeout`` s for every path's outcome, then 1 s for the last verdict; the time after."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with soak.lock:
            if all(soak.outcomes.get(k) for k in soak.sent):
                break
        time.sleep(0.1)
    time.sleep(1.0)                                   # the controller's verdict on the last trajectory
    _wait_for_the_last_end(soak, at_most=timeout)
    return time.monotonic()


def _wait_for_the_last_end(soak: Soak, at_most: float, settle_s: float = 0.5) -> None:
    """Sleep until the last trajectory published has ended (system clock) + ``settle_s``, at most ``at_most`` s.

    The execution check needs settled joint states after it to check the last path's end pose.
    """
    from prrr_planner.tools.execution_check import trajectory_from_message
    with soak.lock:
        last = soak.trajectories[-1][1] if soak.trajectories else None
    if last is None:
        return
    try:
        end_ns = trajectory_from_message(last).end_ns
    except Exception:                  # noqa: BLE001 - not ours to judge here: the check counts it
        return
    time.sleep(min(max((end_ns - time.time_ns()) * 1e-9 + settle_s, 0.0), at_most))


def _start(target, *args) -> threading.Thread:
    thread = threading.Thread(target=target, args=args, daemon=True)
    thread.start()
    return thread


def run(args, domain: int, logdir: Path) -> Recording:
    """One soak run as ``args`` (see :mod:`prrr_planner.tools.soak.cli`) asks; the nodes are stopped after."""
    soak = Soak(args, domain, logdir)
    stop_threads = threading.Event()
    threads = []
    try:
        if not soak.wait_for_nodes(timeout=60.0):
            raise SystemExit(f"soak: the nodes did not come up within 60 s (logs in {logdir})")
        rng = np.random.default_rng(args.seed)
        warm, warmup_s = warm_up(soak, args.warmup_timeout)   # the stream clock starts after it
        time.sleep(1.0)
        with soak.lock:                                   # gaps and memory from the stream's start on
            soak.js_arrival = [[]]
            soak.js_stamp = [[]]
        threads.append(_start(soak.sample, stop_threads))
        if args.kill_controller_every:
            threads.append(_start(kill_loop, soak, stop_threads, args.kill_controller_every))
        if args.stall_every:
            threads.append(_start(stall_loop, soak, stop_threads, args.stall_every,
                                  np.random.default_rng([args.seed, 1])))
        cpu0 = soak.cpu_seconds()
        streamed = stream(soak, args, rng)
        t_drained = drain(soak, args.outcome_timeout)
        cpu1 = soak.cpu_seconds()
    finally:
        stop_threads.set()
        for t in threads:
            t.join(timeout=70.0)
        soak.close()
    return Recording(
        command="soak " + " ".join(args.argv), code=soak.code, domain=domain, logdir=str(logdir), warm=warm,
        warmup_s=warmup_s, t0=streamed.t0, t_end=streamed.t_end, t_drained=t_drained, late=streamed.late,
        sent=dict(soak.sent), outcomes=dict(soak.outcomes), verdicts=dict(soak.verdicts),
        js_arrival=soak.js_arrival, js_stamp=soak.js_stamp, samples=list(soak.samples), bursts=streamed.bursts,
        kills=soak.kills, crashes=soak.crashes, dumps=soak.dumps, controller_events=dict(soak.controller_events),
        js_bad=soak.js_bad, cpu0=cpu0, cpu1=cpu1, exit_codes=soak.exit_codes, hardware=args.hardware or "default",
        trajectories=list(soak.trajectories), joint_states=list(soak.js_raw), executions=dict(soak.executions),
        last_poses=dict(soak.last_poses), stalls=list(soak.stalls))


def _progress(total: int, mode: str):
    """A tqdm bar on a terminal (or when asked), else an object that ignores the updates."""
    if mode == "on" or (mode == "auto" and sys.stderr.isatty()):
        try:
            from tqdm import tqdm
            return tqdm(total=total, unit="path", mininterval=1.0)
        except ImportError:
            pass

    class Quiet:
        def update(self, n):
            pass

        def close(self):
            pass
    return Quiet()
