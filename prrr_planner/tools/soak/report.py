"""The soak's figures as text on stdout (the summary dict of :func:`prrr_planner.tools.soak.summary.summarize`)."""

from __future__ import annotations

MAIN_KINDS = ("ok", "error", "superseded", "missing")


def _fmt_ms(v) -> str:
    return "n/a" if v is None else f"{v:.1f} ms"


def _percent(v) -> str:
    return "n/a" if v is None else f"{v * 100:.3f} %"


def outcome_lines(s: dict) -> list[str]:
    """What was sent, the planner's outcomes and the controller's verdicts."""
    bursts = ", ".join(f"{b['paths']} at {b['t']:.1f} s" for b in s["bursts"])
    lines = [f"paths sent: {s['paths_sent']} over {s['stream_s']:.1f} s ({s['late_publishes']} published > 1 period "
             f"late)" + (f"; bursts: {bursts}" if bursts else "")]
    o = s["outcomes"]
    other = sum(v for k, v in o.items() if k not in MAIN_KINDS)
    lines.append("outcomes: " + ", ".join(f"{k} {o.get(k, 0)}" for k in MAIN_KINDS)
                 + (f", other {other}" if set(o) - set(MAIN_KINDS) else "")
                 + f"; answered twice: {s['answered_twice']}")
    lines += [f"   error x{n}: {reason}" for reason, n in s["errors"].items()]
    if s["missing"]:
        lines.append(f"   missing (first): {', '.join(s['missing_examples'])}")
    of_all = s["acceptance_of_all_ok"]
    lines.append(f"controller on the {s['ok']} trajectories reported ok: accepted {s['accepted']}, refused "
                 f"{s['refused']}, no verdict {s['no_verdict']} (+ {s['no_verdict_controller_down']} while the "
                 f"controller was down); acceptance {_percent(s['acceptance'])}"
                 + ("" if of_all is None else f" (of all ok: {_percent(of_all)})"))
    lines += [f"   refused x{n}: {reason}" for reason, n in s["refusals_top5"]]
    if s["controller_events"]:
        lines.append("controller events: " + "; ".join(f"{k} x{v}" for k, v in s["controller_events"].items()))
    return lines


def execution_lines(s: dict) -> list[str]:
    """The independent execution check of the ok and error paths, the refusals the targets name, the stalls."""
    lines = [f"hardware: {s['hardware']}; refused 'did not send': {s['refusals']['did_not_send']}, for no or "
             f"stale joint states: {s['refusals']['no_or_stale_joint_states']}"]
    if s["planner_executions"]:
        counts = s["planner_executions"].items()
        lines.append("planner's execution statuses: " + ", ".join(f"{k} {v}" for k, v in counts))
    if s["stalls"]:
        lines.append(f"controller stalls (SIGSTOP): {len(s['stalls'])}, "
                     + ", ".join(f"{d['length_s']:.1f} s at {d['at_s']:.1f} s ({d['state_at_stop'] or '?'})"
                                 for d in s["stalls"]))
    e = s["execution"]
    if e is None:
        return lines + ["execution check: no trajectories recorded"]
    t = e["tolerances"]
    lines.append(f"execution check (tolerance {t['tolerance']:g}, lag {t['lag_ms']:g} ms, pose {t['pose_tolerance']:g}"
                 f"): {e['ok_executed_as_planned']} of {e['ok_outcomes']} ok outcomes executed as planned "
                 f"({_percent(e['executed_share'])}); checked {e['ok_checked']}, without a trajectory "
                 f"{e['ok_without_trajectory']}; max deviation {_num(e['ok_max_deviation'])}, p99 "
                 f"{_num(e['ok_p99_deviation'])}; ran to the end {e['ran_to_end']}, final pose error max "
                 f"{_num(e['final_pose_error_max'])}")
    lines.append(f"   judged by on-time joint states only: {e['ok_executed_on_time_states']} "
                 f"({_percent(e['executed_share_on_time_states'])}); joint states after a late controller cycle "
                 f"in the ok windows: {e['late_cycle_states']}")
    lines += [f"   ok not as planned x{n}: {kind}" for kind, n in e["ok_failures_by_kind"].items()]
    lines += [f"   e.g. path {key}: {why}" for key, why in e["ok_failure_examples"]]
    lines.append(f"error paths with a trajectory published: {e['error_trajectories']}, that moved the robot: "
                 f"{e['error_paths_moved']} (and {e.get('error_paths_moved_reported_running', 0)} the planner "
                 f"reported running); trajectories without a path {e['trajectories_without_path']}, "
                 f"undecodable {e['trajectories_undecodable']}; joint states {e['joint_states_decoded']}")
    lines += [f"   moved: path {key}: {why}" for key, why in e["error_moved_examples"]]
    return lines


def _num(v) -> str:
    return "n/a" if v is None else f"{v:.3g}"


def memory_lines(s: dict) -> list[str]:
    """Resident memory of the nodes and the client, and the controller's per process."""
    lines = []
    for name in ("planner", "controller", "client"):
        r = s["rss"].get(name)
        if not r:
            continue
        slope = r["second_half_slope_mib_per_min"]
        of = " of the last process" if name == "controller" and s["kills"] else ""
        trend = "" if slope is None else f" (second half {slope:+.2f} MiB/min{of})"
        lines.append(f"RSS {name:10}: start {r['start_mib']:.1f} MiB, max {r['max_mib']:.1f} MiB, "
                     f"end {r['end_mib']:.1f} MiB" + trend)
    if len(s["controller_rss_per_incarnation"]) > 1:
        lines.append("   controller per process (start/max/end MiB): "
                     + ", ".join(f"{a:.0f}/{b:.0f}/{c:.0f}" for a, b, c in s["controller_rss_per_incarnation"]))
    return lines


def timing_lines(s: dict) -> list[str]:
    """joint_states gaps, kills and restarts, failures, crashes, exit codes, CPU and load."""
    lines = []
    for label, key in (("arrival at this client", "joint_states_arrival"),
                       ("controller's stamps", "joint_states_stamps")):
        g = s[key]
        if g.get("samples"):
            lines.append(f"joint_states gaps ({label}): max {_fmt_ms(g['max_ms'])}, p99 {_fmt_ms(g['p99_ms'])}, "
                         f"p99.9 {_fmt_ms(g['p999_ms'])}, {g['over_50ms']} over 50 ms, {g['samples']} messages")
    if s["kills"]:
        lines.append(f"controller kills: {len(s['kills'])}; restart (kill -> matched again) "
                     + ", ".join(f"{k['restart_s']:.1f} s" for k in s["kills"])
                     + "; state at kill: " + ", ".join(k["state_at_kill"] or "?" for k in s["kills"]))
        lines += [f"   first path after restart {f['path']}: {f['outcome']} {f.get('reason', '')}"
                  f" -> controller {f.get('controller', '')} {f.get('controller_reason', '')}"
                  for f in s["first_after_restart"]]
    if s["execution_failure_dumps"]:
        dumps = ", ".join(s["execution_failure_dumps"])
        lines.append(f"execution failures: the last trajectories before each in {dumps}")
    if s["crashes"]:
        lines.append(f"CRASHES: {s['crashes']}")
    lines.append(f"exit codes at stop (SIGTERM): {s['exit_codes']}")
    if s["cpu_cores_used"]:
        lines.append("CPU (cores busy): " + ", ".join(f"{k} {v:.2f}" for k, v in s["cpu_cores_used"].items()))
    ld = s["load"]
    if ld["mean"] is not None:
        lines.append(f"machine: {ld['cores']} cores, 1-min load average mean {ld['mean']:.2f}, max {ld['max']:.2f}")
    return lines


def report_lines(s: dict) -> list[str]:
    """The whole report, one string per line."""
    head = [f"\n== soak: {s['command']}", f"code: {s['code']}",
            f"ROS_DOMAIN_ID {s['domain_id']}, logs in {s['logdir']}; warm-up (first plan) {s['warmup_s']:.1f} s"]
    return head + outcome_lines(s) + execution_lines(s) + memory_lines(s) + timing_lines(s)


def report(s: dict) -> None:
    """Print the report of one run."""
    print("\n".join(report_lines(s)))
