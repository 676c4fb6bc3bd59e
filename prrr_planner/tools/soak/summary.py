"""The figures of one soak run: from what the run recorded to a JSON-ready dict (no ROS, no processes)."""

from __future__ import annotations

import os
import re
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from prrr_planner.tools.soak.executed import check_recording, execution_counts, refusal_counts

GAP_LIMIT_S = 0.050            # issue 8: no gap over 50 ms in the 100 Hz joint_states
NODES = ("planner", "controller", "client")


@dataclass(frozen=True)
class Sample:
    """One sampling instant: client time [s, monotonic], resident memory [MiB] (None: gone), 1-min load."""

    t: float
    planner_mib: float | None
    controller_mib: float | None
    client_mib: float | None
    load: float

    def mib(self, name: str) -> float | None:
        return getattr(self, f"{name}_mib")


@dataclass(frozen=True)
class Recording:
    """Everything one run recorded; times are the client's monotonic clock [s] unless named otherwise.

    ``sent``: path stamp key -> (kind, poses, publish time), the warm-up path ``warm`` included.
    ``outcomes``: path stamp key -> [(arrival time, the planner's status values)], in arrival order.
    ``verdicts``: trajectory stamp -> ("accepted" | "refused", reason, time), the controller's first word.
    ``js_arrival`` / ``js_stamp``: per controller process, the arrival times and header stamps [s, ROS
    time] of its ``joint_states``; ``joint_states``: all of them as CDR bytes, in arrival order;
    ``trajectories``: (arrival time, CDR bytes) of every trajectory published to the controller;
    ``executions``: path_seq -> the values of the planner's ``execution`` statuses for it; ``last_poses``:
    path stamp key -> its last pose (3,); ``stalls``: per SIGSTOP of the controller, a dict. ``kills``:
    per SIGKILL of the controller, a dict (``t_kill``, ``t_up``
    and figures). ``cpu0`` / ``cpu1``: CPU seconds per node at the stream's start / after the drain.
    """

    command: str
    code: str
    domain: int
    logdir: str
    warm: str
    warmup_s: float
    t0: float
    t_end: float
    t_drained: float
    late: int
    sent: dict
    outcomes: dict
    verdicts: dict
    js_arrival: list
    js_stamp: list
    samples: list
    bursts: list = field(default_factory=list)
    kills: list = field(default_factory=list)
    crashes: list = field(default_factory=list)
    dumps: list = field(default_factory=list)
    controller_events: dict = field(default_factory=dict)
    js_bad: int = 0
    cpu0: dict = field(default_factory=dict)
    cpu1: dict = field(default_factory=dict)
    exit_codes: dict = field(default_factory=dict)
    hardware: str = "default"
    trajectories: list = field(default_factory=list)
    joint_states: list = field(default_factory=list)
    executions: dict = field(default_factory=dict)
    last_poses: dict = field(default_factory=dict)
    stalls: list = field(default_factory=list)


def reason_class(reason: str) -> str:
    """A refusal reason without its numbers, so that reasons of one kind count together.

    >>> reason_class("path 12: q_r 0.31 m beyond the stroke")
    'path #: q_r # m beyond the stroke'
    """
    text = re.sub(r"(path|paths) \d+(\.\.\d+)?", r"\1 #", reason or "(no reason)")
    text = re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", text)
    return text[:140]


def _header_stamp(rec: Recording, values: dict) -> str:
    """The header stamp key of an ok path's trajectory (the controller answers by it).

    The one its execution statuses name, else its outcome's ``trajectory_stamp`` (which names its take-over).
    """
    named = [v.get("trajectory_stamp", "") for v in rec.executions.get(str(values.get("path_seq")), [])]
    return named[0] if named else values.get("trajectory_stamp", "")


def planner_outcomes(rec: Recording) -> dict:
    """The planner's outcomes of the streamed paths: counts per status, error classes, missing, twice, ok."""
    kinds, errors = Counter(), Counter()
    missing, twice, ok = [], [], []            # ok: (path key, trajectory stamp, outcome time)
    for key in (k for k in rec.sent if k != rec.warm):
        outs = rec.outcomes.get(key, [])
        if not outs:
            missing.append(key)
            kinds["missing"] += 1
            continue
        if len(outs) > 1:
            twice.append(key)
        t, values = outs[0]
        status = values.get("status", "?")
        kinds[status] += 1
        if status == "error":
            errors[reason_class(values.get("reason", ""))] += 1
        elif status == "ok":
            ok.append((key, _header_stamp(rec, values), t))
    return {"kinds": kinds, "errors": errors, "missing": missing, "twice": twice, "ok": ok}


def controller_verdicts(rec: Recording, ok: list) -> dict:
    """The controller's verdicts on the trajectories reported ok.

    During a controller outage (1 s before a kill until matched again) a trajectory may reach no
    controller: counted apart from the ones a running controller never answered.
    """
    windows = [(k["t_kill"] - 1.0, k["t_up"]) for k in rec.kills]
    counts = Counter()
    refusals, examples = Counter(), {}
    for key, stamp, t in ok:
        verdict = rec.verdicts.get(stamp)
        if verdict is None:
            counts["outage" if any(a <= t <= b for a, b in windows) else "none"] += 1
        elif verdict[0] == "accepted":
            counts["accepted"] += 1
        else:
            counts["refused"] += 1
            refusals[reason_class(verdict[1])] += 1
            examples.setdefault(reason_class(verdict[1]), (key, verdict[1]))
    top = refusals.most_common(5)
    judged = counts["accepted"] + counts["refused"]
    return {"accepted": counts["accepted"], "refused": counts["refused"], "no_verdict": counts["none"],
            "no_verdict_controller_down": counts["outage"],
            "acceptance": counts["accepted"] / judged if judged else None,
            "acceptance_of_all_ok": counts["accepted"] / len(ok) if ok else None,
            "refusals_top5": top, "refusal_examples": {k: v for k, v in examples.items() if k in dict(top)}}


def memory_stats(rec: Recording, name: str) -> dict:
    """Resident memory of one process over the stream [MiB]: start, max, end, slope of the second half.

    The controller's slope is taken from its last (re)start on: a restarted process starts small.
    """
    vals = [s.mib(name) for s in rec.samples if s.mib(name) is not None]
    if not vals:
        return {}
    since = rec.kills[-1]["t_kill"] if name == "controller" and rec.kills else -np.inf
    last = [(s.t - rec.t0, s.mib(name)) for s in rec.samples if s.mib(name) is not None and s.t >= since]
    ts, mib = (np.array(c) for c in zip(*last)) if last else (np.array([]), np.array([]))
    half = ts >= (ts[0] + ts[-1]) / 2 if ts.size else ts.astype(bool)
    slope = float(np.polyfit(ts[half] / 60.0, mib[half], 1)[0]) if half.sum() > 2 else None
    return {"start_mib": vals[0], "max_mib": max(vals), "end_mib": vals[-1], "second_half_slope_mib_per_min": slope}


def controller_memory_per_process(rec: Recording) -> list:
    """Controller resident memory (start, max, end) [MiB] per process (the pid changes at each restart)."""
    out = []
    bounds = [k["t_kill"] for k in rec.kills] + [np.inf]
    lo = -np.inf
    for hi in bounds:
        vals = [s.controller_mib for s in rec.samples if lo <= s.t < hi and s.controller_mib is not None]
        if vals:
            out.append((vals[0], max(vals), vals[-1]))
        lo = hi
    return out


def gap_stats(gaps: np.ndarray) -> dict:
    """Max, percentiles, mean [ms] and the count over :data:`GAP_LIMIT_S` of the gaps [s]."""
    if not gaps.size:
        return {"samples": 0}
    return {"samples": int(gaps.size), "max_ms": float(gaps.max() * 1e3),
            "p99_ms": float(np.percentile(gaps, 99) * 1e3), "p999_ms": float(np.percentile(gaps, 99.9) * 1e3),
            "over_50ms": int((gaps > GAP_LIMIT_S).sum()), "mean_ms": float(gaps.mean() * 1e3)}


def joint_states_gaps(rec: Recording) -> dict:
    """Gaps between consecutive joint_states, per controller process (a restart's outage is no gap)."""
    arrival = [g for g in rec.js_arrival if len(g) > 1]
    stamps = [g for g in rec.js_stamp if len(g) > 1]

    def all_gaps(series):
        return np.concatenate([np.diff(g) for g in series]) if series else np.array([])

    def big(series, origin):                   # (when: s after origin, how long: ms) of each gap over the limit
        return [(round(g[i] - origin, 3), round((g[i + 1] - g[i]) * 1e3, 1))
                for g in series for i in np.flatnonzero(np.diff(g) > GAP_LIMIT_S)]

    return {"joint_states_arrival": gap_stats(all_gaps(arrival)), "joint_states_stamps": gap_stats(all_gaps(stamps)),
            "joint_states_undecodable": rec.js_bad,
            "joint_states_gaps_over_50ms": {"arrival": big(arrival, rec.t0), "stamps (ROS time)": big(stamps, 0.0)}}


def first_after_restart(rec: Recording) -> list:
    """Per restart: the first path published after the new controller was matched, its outcome and verdict."""
    out = []
    for k in rec.kills:
        after = sorted((v[2], key) for key, v in rec.sent.items() if key != rec.warm and v[2] >= k["t_up"])
        if not after:
            continue
        # The first one that was planned (a superseded path says nothing about the restarted controller).
        planned = [key for _, key in after
                   if rec.outcomes.get(key) and rec.outcomes[key][0][1].get("status") != "superseded"]
        key = planned[0] if planned else after[0][1]
        outs = rec.outcomes.get(key)
        if not outs:
            out.append({"path": key, "outcome": "missing"})
            continue
        v = outs[0][1]
        verdict = rec.verdicts.get(v.get("trajectory_stamp", ""), ("none", "", 0))
        out.append({"path": key, "outcome": v.get("status"), "reason": v.get("reason", ""),
                    "controller": verdict[0], "controller_reason": verdict[1]})
    return out


def machine(rec: Recording) -> dict:
    """CPU cores each node kept busy over the stream (only without kills: a new pid restarts the count), load."""
    span = rec.t_drained - rec.t0
    cpu = {}
    for name in ("planner", "controller"):
        a, b = rec.cpu0.get(name), rec.cpu1.get(name)
        if a is not None and b is not None and not rec.kills and span > 0:
            cpu[name] = (b - a) / span
    loads = [s.load for s in rec.samples if np.isfinite(s.load)]
    return {"cpu_cores_used": cpu,
            "load": {"mean": float(np.mean(loads)) if loads else None, "max": float(np.max(loads)) if loads else None,
                     "cores": os.cpu_count()}}


def default_geometry():
    """The shipped robot's geometry (the soak's nodes run it)."""
    from prrr_planner.core.kinematics.config import load_robot_config
    from prrr_planner.resources import default_robot_yaml
    from prrr_planner.tools.loop_closure_fk import Geometry
    return Geometry.from_config(load_robot_config(default_robot_yaml()))


def execution_summary(rec: Recording, geometry=None) -> dict:
    """The execution figures (the independent check of every path), the refusals the targets name, the stalls."""
    errors = planner_outcomes(rec)["errors"]
    checked = check_recording(rec, default_geometry() if geometry is None else geometry) if rec.trajectories \
        else None
    stalls = [{"at_s": round(d["t_stop"] - rec.t0, 3), "length_s": round(d["length_s"], 3),
               "state_at_stop": d.get("state_at_stop", "")} for d in rec.stalls]
    return {"hardware": rec.hardware, "execution": checked, "refusals": refusal_counts(errors),
            "planner_executions": execution_counts(rec), "stalls": stalls}


def summarize(rec: Recording, geometry=None) -> dict:
    """The figures of one run (the keys :func:`prrr_planner.tools.soak.report.report` prints and --json writes)."""
    out = planner_outcomes(rec)
    return {
        **execution_summary(rec, geometry),
        "command": rec.command, "code": rec.code, "domain_id": rec.domain, "logdir": rec.logdir,
        "paths_sent": len(rec.sent) - (rec.warm in rec.sent), "stream_s": rec.t_end - rec.t0,
        "late_publishes": rec.late, "bursts": rec.bursts, "warmup_s": rec.warmup_s,
        "outcomes": dict(out["kinds"]), "errors": dict(out["errors"].most_common()), "missing": len(out["missing"]),
        "missing_examples": out["missing"][:10], "answered_twice": len(out["twice"]), "ok": len(out["ok"]),
        **controller_verdicts(rec, out["ok"]),
        "controller_events": dict(Counter(rec.controller_events).most_common()),
        "rss": {name: memory_stats(rec, name) for name in NODES},
        "rss_samples": len(rec.samples),
        "rss_series_mib": [(round(s.t - rec.t0, 1), *(None if s.mib(n) is None else round(s.mib(n), 1) for n in NODES),
                            s.load) for s in rec.samples],
        "controller_rss_per_incarnation": controller_memory_per_process(rec),
        **joint_states_gaps(rec),
        "kills": [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in d.items() if not k.startswith("t_")}
                  for d in rec.kills],
        "first_after_restart": first_after_restart(rec),
        "execution_failure_dumps": rec.dumps, "crashes": rec.crashes, "exit_codes": rec.exit_codes,
        **machine(rec),
    }
