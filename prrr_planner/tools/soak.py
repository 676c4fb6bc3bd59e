"""soak: a long run of the planner and the controller over DDS, with the controller executing.

Starts planner_node and controller_node as processes (loopback DDS, their own ROS_DOMAIN_ID), waits
for the first plan (numba compiles on a cold cache), then publishes ``--paths`` valid paths (or for
``--duration`` s) at ``--rate`` Hz: random small circles, arcs and lines around the middle of the
workspace, yaw 0, from a seeded numpy Generator. Optional faults: the controller killed (SIGKILL)
mid-motion and restarted every ``--kill-controller-every`` s, and bursts of ``--burst`` paths
published back to back every ``--burst-every`` s.

At the end it prints: the planner's outcomes per kind (ok / error by reason class / superseded /
missing = no outcome within ``--outcome-timeout`` s after the end, and any path answered twice); how
many of the trajectories reported ok the controller accepted (matched on ``trajectory_stamp``) and
its refusals by reason; the RSS of both node processes (sampled every second from /proc); the gaps
between consecutive ``joint_states`` (arrival at this client, and the controller's own stamps); the
machine's load. Exit 0 only if every path got an outcome.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import re
import signal
import struct
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict, deque
from pathlib import Path

import numpy as np

from prrr_planner.tools.paths import circle
from prrr_planner.tools.ros_env import loopback_domain

GAP_LIMIT_S = 0.050            # issue 8: no gap over 50 ms in the 100 Hz joint_states
ACCEPTANCE_TARGET = 0.999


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


def reason_class(reason: str) -> str:
    """A refusal reason without its numbers, so that reasons of one kind count together."""
    text = re.sub(r"(path|paths) \d+(\.\.\d+)?", r"\1 #", reason or "(no reason)")
    text = re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", text)
    return text[:140]


def code_fingerprint() -> str:
    """The package source the node processes import: a hash of its .py files and the newest one's mtime.

    Others may edit the working tree while a soak runs; this names the version a run measured.
    """
    root = Path(__file__).resolve().parents[1]
    files = sorted(root.rglob("*.py"))
    h = hashlib.sha1()
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    newest = max((f for f in files if f.name != "soak.py"), key=lambda f: f.stat().st_mtime)
    return (f"sha1 {h.hexdigest()[:12]} of {len(files)} files, newest {newest.relative_to(root)} "
            f"{time.strftime('%H:%M:%S', time.localtime(newest.stat().st_mtime))}")


# -- measurements ---------------------------------------------------------------------------------
def rss_kib(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def loadavg() -> float:
    try:
        with open("/proc/loadavg") as f:
            return float(f.read().split()[0])
    except OSError:
        return float("nan")


def _fmt_ms(v) -> str:
    return "n/a" if v is None else f"{v:.1f} ms"


# -- the run --------------------------------------------------------------------------------------
class Soak:
    """The nodes, the client and everything recorded during one run."""

    def __init__(self, args, domain: int, logdir: Path):
        from prrr_planner.nodes.client import PlannerClient, start_node
        self.args, self.domain, self.logdir = args, domain, logdir
        self.start_node = start_node
        self.lock = threading.Lock()
        self.outcomes = defaultdict(list)        # path stamp key -> [(client time, values)]
        self.verdicts = {}                       # trajectory stamp -> ("accepted" | "refused", reason, time)
        self.controller_events = Counter()       # other controller messages (done, execution errors)
        self.controller_state = ""
        self.sent = {}                           # path stamp key -> (kind, shape, client time)
        self.js_arrival = [[]]                   # per controller incarnation: arrival times (monotonic)
        self.js_stamp = [[]]                     # per controller incarnation: header stamps (s)
        self.js_bad = 0
        self.rss = []                            # (t, planner kiB, controller kiB, client kiB, load)
        self.kills = []                          # dicts: kill time, up time, ...
        self.killed = set()                      # pids this run killed on purpose
        self.crashes = []
        self.recent = deque(maxlen=8)            # (monotonic, wall ns, serialized trajectory): the last ones
        self.dumps = []
        self.keep_diagnostics = 0                # > 0 while something waits on the client's inbox
        self.logs = []
        self.code = code_fingerprint()
        self.planner_log = open(logdir / "planner.log", "w")
        self.logs.append(self.planner_log)
        self.planner = start_node("planner_node", *[a for p in args.param for a in ("-p", p)],
                                  domain_id=domain, log=self.planner_log)
        self.controllers = [self._start_controller()]
        soak = self

        class Client(PlannerClient):
            """PlannerClient that keeps only what a long run needs (no trajectory/pose messages in memory)."""

            def _sub(self, kind, topic, key, qos):
                if key == "trajectory":                  # the last few kept raw, for an execution failure
                    self.subscriptions[key] = self.node.create_subscription(
                        kind, topic, lambda d: soak.recent.append((time.monotonic(), time.time_ns(), d)), qos,
                        raw=True)
                elif key == "pose":                      # counted, never deserialized or kept
                    self.subscriptions[key] = self.node.create_subscription(kind, topic, lambda _d: None, qos,
                                                                            raw=True)
                elif key == "joint_states":
                    self.subscriptions[key] = self.node.create_subscription(kind, topic, soak._on_joint_states,
                                                                            qos, raw=True)
                elif key == "diagnostics":
                    self.subscriptions[key] = self.node.create_subscription(
                        kind, topic, lambda msg: soak._on_diagnostics(self, msg), qos)
                elif key == "actuators":                 # counted, never kept
                    self.subscriptions[key] = self.node.create_subscription(kind, topic, lambda _d: None, qos,
                                                                            raw=True)
                else:
                    super()._sub(kind, topic, key, qos)

        self.client = Client()
        # PlannerClient also keeps every trajectory as CDR bytes (latency figures; not through _sub): in a
        # long run that held ~25 MiB/min in this client, so the soak drops that subscription.
        raw = self.client.subscriptions.pop("trajectory_raw", None)
        if raw is not None:
            self.client.node.destroy_subscription(raw)
            self.client.inbox.pop("trajectory_raw", None)

    @property
    def controller(self):
        return self.controllers[-1]

    def _start_controller(self):
        log = open(self.logdir / f"controller.{len(getattr(self, 'controllers', []))}.log", "w")
        self.logs.append(log)
        return self.start_node("controller_node", domain_id=self.domain, log=log)

    # -- callbacks (client executor thread) -----------------------------------------------------
    def _on_joint_states(self, data: bytes) -> None:
        t = time.monotonic()
        if len(data) < 12 or data[1] != 1:               # CDR little endian: header stamp at offset 4
            self.js_bad += 1
            return
        sec, nsec = struct.unpack_from("<iI", data, 4)
        with self.lock:
            self.js_arrival[-1].append(t)
            self.js_stamp[-1].append(sec + nsec * 1e-9)

    def _on_diagnostics(self, client, msg) -> None:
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

    # -- helpers (main and fault threads) -------------------------------------------------------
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
        return key

    def wait_outcome(self, key: str, timeout: float):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if self.outcomes.get(key):
                    return self.outcomes[key][0][1]
            time.sleep(0.02)
        return None

    def sample(self, stop: threading.Event) -> None:
        """Every second: RSS of both nodes (and of this client) and the load average."""
        me = os.getpid()
        while not stop.is_set():
            self.rss.append((time.monotonic(), rss_kib(self.planner.pid), rss_kib(self.controller.pid),
                             rss_kib(me), loadavg()))
            for name, proc in (("planner", self.planner), ("controller", self.controller)):
                if proc.poll() is not None and not any(c["pid"] == proc.pid for c in self.crashes) \
                        and proc.pid not in self.killed:
                    self.crashes.append({"process": name, "pid": proc.pid, "returncode": proc.returncode,
                                         "t": time.monotonic()})
            stop.wait(1.0)

    def kill_loop(self, stop: threading.Event, every: float) -> None:
        """SIGKILL the controller mid-motion every ``every`` s, restart it and wait until it is matched."""
        while not stop.wait(every):
            deadline = time.monotonic() + 3.0           # mid-motion: wait (briefly) for it to execute
            while self.controller_state != "executing" and time.monotonic() < deadline and not stop.is_set():
                time.sleep(0.01)
            old = self.controller
            state = self.controller_state
            t_kill = time.monotonic()
            self.killed.add(old.pid)
            os.kill(old.pid, signal.SIGKILL)
            old.wait()
            with self.lock:
                n_old = len(self.js_arrival[-1])
                self.js_arrival.append([])
                self.js_stamp.append([])
            self.controllers.append(self._start_controller())
            up = self.wait_for_nodes(timeout=60.0)
            t_up = time.monotonic()
            with self.lock:
                first_js = self.js_arrival[-1][0] if self.js_arrival[-1] else None
            self.kills.append({"pid": old.pid, "t_kill": t_kill, "state_at_kill": state, "up": up, "t_up": t_up,
                               "restart_s": t_up - t_kill, "joint_states_before": n_old,
                               "first_joint_state_s": None if first_js is None else first_js - t_kill})
            if not up:
                return

    def close(self) -> None:
        from prrr_planner.nodes.client import stop
        self.client.close()
        self.planner_rc = stop(self.planner)
        self.controller_rc = stop(self.controller)
        for f in self.logs:
            f.close()


def run(args, domain: int, logdir: Path) -> dict:
    soak = Soak(args, domain, logdir)
    stop_sampling = threading.Event()
    threads = []
    try:
        if not soak.wait_for_nodes(timeout=60.0):
            raise SystemExit(f"soak: the nodes did not come up within 60 s (logs in {logdir})")
        # Warm-up: the first plan compiles the kernels (~30 s cold); the stream clock starts after it.
        rng = np.random.default_rng(args.seed)
        t_warm = time.monotonic()
        warm = soak.publish("warm-up", circle((0.6, 0.45), 0.05, 120))
        first = soak.wait_outcome(warm, timeout=args.warmup_timeout)
        warmup_s = time.monotonic() - t_warm
        if first is None:
            raise SystemExit(f"soak: no outcome for the warm-up path within {args.warmup_timeout:g} s "
                             f"(logs in {logdir})")
        print(f"warm-up path: {first.get('status')} {first.get('reason', '')} after {warmup_s:.1f} s", flush=True)
        time.sleep(1.0)
        with soak.lock:                                   # gaps and RSS from the stream's start on
            soak.js_arrival = [[]]
            soak.js_stamp = [[]]
        sampler = threading.Thread(target=soak.sample, args=(stop_sampling,), daemon=True)
        sampler.start()
        threads.append(sampler)
        if args.kill_controller_every:
            killer = threading.Thread(target=soak.kill_loop, args=(stop_sampling, args.kill_controller_every),
                                      daemon=True)
            killer.start()
            threads.append(killer)
        n_total = args.paths if args.duration is None else int(round(args.duration * args.rate))
        stream_s = n_total / args.rate
        burst_every = args.burst_every
        next_burst = min(burst_every, stream_s / 2) if args.burst else float("inf")
        progress = _progress(n_total, args.progress)
        cpu0 = {"planner": cpu_seconds(soak.planner.pid), "controller": cpu_seconds(soak.controller.pid)}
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
                next_burst += burst_every
            kind, poses = random_path(rng)
            soak.publish(kind, poses)
            progress.update(1)
        progress.close()
        t_end = time.monotonic()
        # Drain: every path should get its outcome; wait up to --outcome-timeout for the last ones.
        deadline = t_end + args.outcome_timeout
        while time.monotonic() < deadline:
            with soak.lock:
                if all(soak.outcomes.get(k) for k in soak.sent):
                    break
            time.sleep(0.1)
        time.sleep(1.0)                                   # the controller's verdict on the last trajectory
        t_drained = time.monotonic()
        cpu1 = {"planner": cpu_seconds(soak.planner.pid), "controller": cpu_seconds(soak.controller.pid)}
    finally:
        stop_sampling.set()
        for t in threads:
            t.join(timeout=70.0)
        soak.close()
    return summarize(soak, args, {"t0": t0, "t_end": t_end, "t_drained": t_drained, "late": late, "bursts": bursts,
                                  "warmup_s": warmup_s, "warm": warm, "cpu0": cpu0, "cpu1": cpu1,
                                  "logdir": str(logdir), "domain": domain})


def _progress(total: int, mode: str):
    show = mode == "on" or (mode == "auto" and sys.stderr.isatty())
    if show:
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


def summarize(soak: Soak, args, run_info: dict) -> dict:
    warm = run_info["warm"]
    sent = {k: v for k, v in soak.sent.items() if k != warm}
    kinds = Counter()
    errors = Counter()
    missing, duplicated = [], []
    ok_stamps = []                                        # (path key, trajectory stamp, outcome time)
    for key in sent:
        outs = soak.outcomes.get(key, [])
        if not outs:
            missing.append(key)
            kinds["missing"] += 1
            continue
        if len(outs) > 1:
            duplicated.append(key)
        t, v = outs[0]
        status = v.get("status", "?")
        kinds[status] += 1
        if status == "error":
            errors[reason_class(v.get("reason", ""))] += 1
        elif status == "ok":
            ok_stamps.append((key, v.get("trajectory_stamp", ""), t))
    # The controller's verdicts on the trajectories reported ok; during a controller outage (killed ..
    # matched again) a trajectory may reach no controller: counted apart.
    windows = [(k["t_kill"] - 1.0, k["t_up"]) for k in soak.kills]
    accepted = refused = unanswered = unanswered_outage = 0
    refusals = Counter()
    refusal_examples = {}
    for key, tstamp, t in ok_stamps:
        verdict = soak.verdicts.get(tstamp)
        if verdict is None:
            if any(a <= t <= b for a, b in windows):
                unanswered_outage += 1
            else:
                unanswered += 1
        elif verdict[0] == "accepted":
            accepted += 1
        else:
            refused += 1
            refusals[reason_class(verdict[1])] += 1
            refusal_examples.setdefault(reason_class(verdict[1]), (key, verdict[1]))
    judged = accepted + refused
    rss = soak.rss

    def rss_stats(col: int) -> dict:
        # The controller's growth from its last (re)start on: a restarted process starts small.
        since = soak.kills[-1]["t_kill"] if col == 2 and soak.kills else -np.inf
        vals = [r[col] for r in rss if r[col] is not None]
        if not vals:
            return {}
        ts = np.array([r[0] for r in rss if r[col] is not None and r[0] >= since]) - run_info["t0"]
        last = np.array([r[col] for r in rss if r[col] is not None and r[0] >= since])
        half = ts >= (ts[0] + ts[-1]) / 2
        slope = float(np.polyfit(ts[half] / 60.0, last[half] / 1024.0, 1)[0]) if half.sum() > 2 else None
        return {"start_mib": vals[0] / 1024, "max_mib": max(vals) / 1024, "end_mib": vals[-1] / 1024,
                "second_half_slope_mib_per_min": slope}

    # Gaps per controller incarnation (a restart's outage is not a gap of one controller's stream).
    arrival = [g for g in soak.js_arrival if len(g) > 1]
    stamps = [g for g in soak.js_stamp if len(g) > 1]
    arr_gaps = np.concatenate([np.diff(g) for g in arrival]) if arrival else np.array([])
    stamp_gaps = np.concatenate([np.diff(g) for g in stamps]) if stamps else np.array([])

    def gaps(g):
        if not g.size:
            return {"samples": 0}
        return {"samples": int(g.size), "max_ms": float(g.max() * 1e3),
                "p99_ms": float(np.percentile(g, 99) * 1e3), "p999_ms": float(np.percentile(g, 99.9) * 1e3),
                "over_50ms": int((g > GAP_LIMIT_S).sum()), "mean_ms": float(g.mean() * 1e3)}

    def big_gaps(series):                                 # when (s after the stream's start) and how long (ms)
        return [(round(g[i] - run_info["t0"], 3) if series is arrival else round(g[i], 3),
                 round((g[i + 1] - g[i]) * 1e3, 1))
                for g in series for i in np.flatnonzero(np.diff(g) > GAP_LIMIT_S)]

    cpu = {}
    span = run_info["t_drained"] - run_info["t0"]
    for name in ("planner", "controller"):
        a, b = run_info["cpu0"].get(name), run_info["cpu1"].get(name)
        if a is not None and b is not None and not soak.kills:
            cpu[name] = (b - a) / span
    loads = [r[4] for r in rss if np.isfinite(r[4])]
    return {
        "command": "soak " + " ".join(args.argv), "code": soak.code,
        "domain_id": run_info["domain"], "logdir": run_info["logdir"],
        "paths_sent": len(sent), "stream_s": run_info["t_end"] - run_info["t0"], "late_publishes": run_info["late"],
        "bursts": run_info["bursts"], "warmup_s": run_info["warmup_s"],
        "outcomes": dict(kinds), "errors": dict(errors.most_common()), "missing": len(missing),
        "missing_examples": missing[:10], "answered_twice": len(duplicated),
        "ok": len(ok_stamps), "accepted": accepted, "refused": refused, "no_verdict": unanswered,
        "no_verdict_controller_down": unanswered_outage,
        "acceptance": accepted / judged if judged else None,
        "acceptance_of_all_ok": accepted / len(ok_stamps) if ok_stamps else None,
        "refusals_top5": refusals.most_common(5),
        "refusal_examples": {k: v for k, v in refusal_examples.items() if k in dict(refusals.most_common(5))},
        "controller_events": dict(soak.controller_events.most_common()),
        "rss": {"planner": rss_stats(1), "controller": rss_stats(2), "client": rss_stats(3)},
        "rss_samples": len(rss),
        "rss_series_mib": [(round(r[0] - run_info["t0"], 1),
                            *(None if v is None else round(v / 1024, 1) for v in r[1:4]), r[4]) for r in rss],
        "controller_rss_per_incarnation": _per_incarnation_rss(soak),
        "joint_states_arrival": gaps(arr_gaps), "joint_states_stamps": gaps(stamp_gaps),
        "joint_states_undecodable": soak.js_bad,
        "joint_states_gaps_over_50ms": {"arrival": big_gaps(arrival), "stamps (ROS time)": big_gaps(stamps)},
        "kills": [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in d.items() if not k.startswith("t_")}
                  for d in soak.kills],
        "first_after_restart": _first_after_restart(soak, sent),
        "execution_failure_dumps": soak.dumps, "crashes": soak.crashes,
        "exit_codes": {"planner": soak.planner_rc, "controller": soak.controller_rc},
        "cpu_cores_used": cpu,
        "load": {"mean": float(np.mean(loads)) if loads else None, "max": float(np.max(loads)) if loads else None,
                 "cores": os.cpu_count()},
    }


def _per_incarnation_rss(soak: Soak) -> list:
    """Controller RSS start/max/end per process (the pid changes at each restart)."""
    out = []
    bounds = [k["t_kill"] for k in soak.kills] + [float("inf")]
    lo = -float("inf")
    for hi in bounds:
        vals = [r[2] for r in soak.rss if lo <= r[0] < hi and r[2] is not None]
        if vals:
            out.append((vals[0] / 1024, max(vals) / 1024, vals[-1] / 1024))
        lo = hi
    return out


def _first_after_restart(soak: Soak, sent: dict) -> list:
    """Per restart: the first path published after the new controller was matched, its outcome and verdict."""
    out = []
    for k in soak.kills:
        after = sorted((v[2], key) for key, v in sent.items() if v[2] >= k["t_up"])
        if not after:
            continue
        # The first one that was planned (a superseded path says nothing about the restarted controller).
        planned = [key for _, key in after
                   if soak.outcomes.get(key) and soak.outcomes[key][0][1].get("status") != "superseded"]
        key = planned[0] if planned else after[0][1]
        outs = soak.outcomes.get(key)
        if not outs:
            out.append({"path": key, "outcome": "missing"})
            continue
        v = outs[0][1]
        verdict = soak.verdicts.get(v.get("trajectory_stamp", ""), ("none", "", 0))
        out.append({"path": key, "outcome": v.get("status"), "reason": v.get("reason", ""),
                    "controller": verdict[0], "controller_reason": verdict[1]})
    return out


def report(s: dict) -> None:
    p = print
    p(f"\n== soak: {s['command']}")
    p(f"code: {s['code']}")
    p(f"ROS_DOMAIN_ID {s['domain_id']}, logs in {s['logdir']}; warm-up (first plan) {s['warmup_s']:.1f} s")
    p(f"paths sent: {s['paths_sent']} over {s['stream_s']:.1f} s ({s['late_publishes']} published > 1 period late)"
      + (f"; bursts: {', '.join(str(b['paths']) + ' at ' + format(b['t'], '.1f') + ' s' for b in s['bursts'])}"
         if s["bursts"] else ""))
    o = s["outcomes"]
    p("outcomes: " + ", ".join(f"{k} {o.get(k, 0)}" for k in ("ok", "error", "superseded", "missing"))
      + (f", other {sum(v for k, v in o.items() if k not in ('ok', 'error', 'superseded', 'missing'))}"
         if set(o) - {"ok", "error", "superseded", "missing"} else "")
      + f"; answered twice: {s['answered_twice']}")
    for reason, n in s["errors"].items():
        p(f"   error x{n}: {reason}")
    if s["missing"]:
        p(f"   missing (first): {', '.join(s['missing_examples'])}")
    acc = s["acceptance"]
    p(f"controller on the {s['ok']} trajectories reported ok: accepted {s['accepted']}, refused {s['refused']}, "
      f"no verdict {s['no_verdict']} (+ {s['no_verdict_controller_down']} while the controller was down); "
      f"acceptance {'n/a' if acc is None else f'{acc * 100:.3f} %'}"
      + ("" if s["acceptance_of_all_ok"] is None else f" (of all ok: {s['acceptance_of_all_ok'] * 100:.3f} %)"))
    for reason, n in s["refusals_top5"]:
        p(f"   refused x{n}: {reason}")
    if s["controller_events"]:
        p("controller events: " + "; ".join(f"{k} x{v}" for k, v in s["controller_events"].items()))
    for name in ("planner", "controller", "client"):
        r = s["rss"].get(name)
        if r:
            slope = r["second_half_slope_mib_per_min"]
            p(f"RSS {name:10}: start {r['start_mib']:.1f} MiB, max {r['max_mib']:.1f} MiB, end {r['end_mib']:.1f} MiB"
              + ("" if slope is None else f" (second half {slope:+.2f} MiB/min"
                                          + (" of the last process)" if name == "controller" and s["kills"] else ")")))
    if len(s["controller_rss_per_incarnation"]) > 1:
        p("   controller per process (start/max/end MiB): "
          + ", ".join(f"{a:.0f}/{b:.0f}/{c:.0f}" for a, b, c in s["controller_rss_per_incarnation"]))
    for label, key in (("arrival at this client", "joint_states_arrival"),
                       ("controller's stamps", "joint_states_stamps")):
        g = s[key]
        if g.get("samples"):
            p(f"joint_states gaps ({label}): max {_fmt_ms(g['max_ms'])}, p99 {_fmt_ms(g['p99_ms'])}, "
              f"p99.9 {_fmt_ms(g['p999_ms'])}, {g['over_50ms']} over 50 ms, {g['samples']} messages")
    if s["kills"]:
        p(f"controller kills: {len(s['kills'])}; restart (kill -> matched again) "
          + ", ".join(f"{k['restart_s']:.1f} s" for k in s["kills"])
          + "; state at kill: " + ", ".join(k["state_at_kill"] or "?" for k in s["kills"]))
        for f in s["first_after_restart"]:
            p(f"   first path after restart {f['path']}: {f['outcome']} {f.get('reason', '')}"
              f" -> controller {f.get('controller', '')} {f.get('controller_reason', '')}")
    if s["execution_failure_dumps"]:
        p(f"execution failures: the last trajectories before each in {', '.join(s['execution_failure_dumps'])}")
    if s["crashes"]:
        p(f"CRASHES: {s['crashes']}")
    p(f"exit codes at stop (SIGTERM): {s['exit_codes']}")
    if s["cpu_cores_used"]:
        p("CPU (cores busy): " + ", ".join(f"{k} {v:.2f}" for k, v in s["cpu_cores_used"].items()))
    ld = s["load"]
    if ld["mean"] is not None:
        p(f"machine: {ld['cores']} cores, 1-min load average mean {ld['mean']:.2f}, max {ld['max']:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="soak", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    amount = ap.add_mutually_exclusive_group()
    amount.add_argument("--paths", type=int, default=1000, help="paths to send (1000)")
    amount.add_argument("--duration", type=float, default=None, help="send for this many seconds instead of --paths")
    ap.add_argument("--rate", type=float, default=20.0, help="paths per second (20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the paths' random generator (0)")
    ap.add_argument("--kill-controller-every", type=float, default=0.0, metavar="S",
                    help="SIGKILL the controller mid-motion every S s and restart it (0 = never)")
    ap.add_argument("--burst", type=int, default=0, metavar="N", help="also publish N paths back to back ...")
    ap.add_argument("--burst-every", type=float, default=30.0, metavar="S",
                    help="... every S s, the first at min(S, half the stream) (30)")
    ap.add_argument("--outcome-timeout", type=float, default=30.0,
                    help="after the end, wait this long for the last outcomes (30 s)")
    ap.add_argument("--warmup-timeout", type=float, default=180.0,
                    help="wait this long for the first plan (numba compiles on a cold cache; 180 s)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE", help="planner parameter")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 60..69)")
    ap.add_argument("--logdir", default=None, help="node logs here (default: a new temporary directory)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("--progress", choices=["auto", "on", "off"], default="auto", help="tqdm progress bar (auto)")
    args = ap.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if args.rate <= 0 or (args.duration is not None and args.duration <= 0) or args.paths < 1:
        ap.error("--rate, --duration and --paths must be positive")
    domain = loopback_domain(args.domain_id, 60, 70)
    try:
        import prrr_planner.nodes.client  # noqa: F401
    except ImportError as exc:
        print(f"soak needs ROS 2 Jazzy (rclpy): {exc}. Run scripts/setup.sh first.", file=sys.stderr)
        return 2
    logdir = Path(args.logdir) if args.logdir else Path(tempfile.mkdtemp(prefix="prrr_soak_"))
    logdir.mkdir(parents=True, exist_ok=True)
    print(f"soak: ROS_DOMAIN_ID={domain}, node logs in {logdir}", flush=True)
    summary = run(args, domain, logdir)
    report(summary)
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1, default=str))
    return 0 if summary["missing"] == 0 and not summary["crashes"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
