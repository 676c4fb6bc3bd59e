"""The soak's execution figures: the independent check (:mod:`prrr_planner.tools.execution_check`) of a recording.

After a run, every trajectory the planner published and every joint state the controller published are
decoded, each path is linked to its trajectory (by ``path_seq``: the planner's ``execution`` statuses name
the trajectory's header stamp), and

- each ok path's trajectory is checked against the joint states from its stamp until the next ok path's
  take-over (its outcome's ``trajectory_stamp``), or its end + settle, and its end against the path's
  last pose;
- each error path's published trajectory is checked for having moved the robot, against the last ok
  path's trajectory before it (or the robot at rest before the first).

The figures say how many ok outcomes were executed as planned and why the others were not; and how many
were, judged only by the joint states of controller cycles on time (a joint state more than lag + lead
after the one before comes from a late cycle of the controller's loop: its joint stood still meanwhile,
which says something of the controller's process, not of the plan).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from prrr_planner.nodes.protocol import parse_stamp_key
from prrr_planner.tools.execution_check import (
    Commanded,
    JointStates,
    Tolerances,
    check_error_path,
    check_ok_path,
    trajectory_from_message,
)

EXAMPLES = 5


def decode_states(raw, joint_names) -> JointStates:
    """The robot's joint states from CDR bytes, sorted by stamp (others' and garbled ones skipped)."""
    from prrr_planner.nodes.cdr import decode_joint_state
    from prrr_planner.nodes.conversions import MessageError
    stamps, rows = [], []
    for data in raw:
        try:
            msg = decode_joint_state(data)
        except MessageError:
            continue
        if len(msg.position) != len(msg.names) or not set(joint_names) <= set(msg.names):
            continue
        stamps.append(msg.stamp_ns)
        rows.append(msg.position[[msg.names.index(n) for n in joint_names]])
    order = np.argsort(np.array(stamps, dtype=np.int64), kind="stable")
    positions = np.array(rows, dtype=float).reshape(-1, len(joint_names))[order]
    return JointStates(tuple(joint_names), np.array(stamps, dtype=np.int64)[order], positions)


def decode_trajectories(raw) -> tuple[dict[int, Commanded], int]:
    """Trajectories by header stamp (ns) from (arrival time, CDR bytes) pairs (the first of each stamp); undecodable."""
    out, bad = {}, 0
    for _t, data in raw:
        try:
            traj = trajectory_from_message(data)
        except Exception:          # noqa: BLE001 - anyone may publish anything on the topic: counted, not fatal
            bad += 1
            continue
        out.setdefault(traj.stamp_ns, traj)
    return out, bad


@dataclass(frozen=True)
class Linked:
    """A path with an outcome: its key, status, trajectory (None if none was published), take-over, last pose."""

    key: str
    status: str
    trajectory: Commanded | None
    takeover_ns: int | None
    last_pose: np.ndarray | None
    streamed: bool
    reported_running: bool = False      # the planner reported it running (taken_over_late, runs_after_all)


def link_paths(rec, trajectories: dict[int, Commanded]) -> list[Linked]:
    """Every path with an outcome, linked to the trajectory published for it (if any)."""
    out = []
    for key in rec.sent:
        outs = rec.outcomes.get(key)
        if not outs:
            continue
        values = outs[0][1]
        status = values.get("status", "?")
        statuses = rec.executions.get(str(values.get("path_seq")), [])
        named = {parse_stamp_key(v.get("trajectory_stamp")) for v in statuses}
        named.discard(None)
        stamp = min(named) if named else None
        takeover = parse_stamp_key(values.get("trajectory_stamp")) if status == "ok" else None
        if stamp is None and takeover is not None:        # no execution status: the last one stamped before it
            earlier = [s for s in trajectories if s < takeover]
            stamp = max(earlier) if earlier else None
        running = any(v.get("execution") in ("taken_over_late", "runs_after_all") for v in statuses)
        out.append(Linked(key, status, trajectories.get(stamp), takeover, rec.last_poses.get(key), key != rec.warm,
                          running))
    return out


def _expected_before(ok: list[Linked], stamp_ns: int, states: JointStates, names) -> Commanded:
    """What the robot should do without a trajectory stamped ``stamp_ns``: the last ok one, or rest before it."""
    before = [p for p in ok if p.trajectory.stamp_ns < stamp_ns]
    if before:
        return before[-1].trajectory
    earlier = states.stamps_ns < stamp_ns
    held = states.positions[earlier][-1] if earlier.any() else states.positions[0]
    return Commanded.hold(names, held)


def _takeover(p: Linked) -> int:
    t = p.takeover_ns
    return p.trajectory.stamp_ns if t is None or t == p.trajectory.stamp_ns else t


def check_recording(rec, geometry, tol: Tolerances | None = None) -> dict:
    """The execution figures of a recording (JSON-ready), with the first examples of each failure."""
    tol = Tolerances() if tol is None else tol
    trajectories, bad = decode_trajectories(rec.trajectories)
    states = decode_states(rec.joint_states, geometry.joint_names)
    links = link_paths(rec, trajectories)
    ok = sorted((p for p in links if p.status == "ok" and p.trajectory is not None),
                key=lambda p: p.trajectory.stamp_ns)
    takeovers = np.array([_takeover(p) for p in ok], dtype=np.int64)
    # An ok path is judged until the next trajectory that ran takes over: an ok one, or an error the planner
    # reported running (taken over late after a stall; it ran from its stamp at the latest).
    errors_ran = np.array([p.trajectory.stamp_ns for p in links if p.status == "error" and p.reported_running
                           and p.trajectory is not None], dtype=np.int64)
    ran = np.sort(np.concatenate([takeovers, errors_ran]))       # int64 throughout: ns stamps exceed float precision
    failures, reasons, deviations, finals, on_time, late = [], Counter(), [], [], 0, 0
    for i, p in enumerate(ok):
        later = ran[ran > takeovers[i]]
        until = int(later[0]) if later.size else None
        result = check_ok_path(p.trajectory, states, geometry, p.last_pose, until, tol)
        if not p.streamed:
            continue
        deviations.append(result.max_deviation)
        on_time += result.on_time
        late += result.late_states
        if result.final_pose_error is not None:
            finals.append(result.final_pose_error)
        if not result.executed:
            failures.append((p.key, result.reason))
            late_cycle = result.gap_before_ns > tol.lag_ns + tol.lead_ns
            before_takeover = result.checked > 0 and result.worst_ns < int(takeovers[i])
            reasons.update(_reason_kinds(result.reason, late_cycle, before_takeover))
    moved, reported = [], 0
    errors = [p for p in links if p.status == "error" and p.trajectory is not None and p.streamed]
    for p in errors:
        later = takeovers[takeovers > p.trajectory.stamp_ns]
        result = check_error_path(p.trajectory, states, _expected_before(ok, p.trajectory.stamp_ns, states,
                                                                        geometry.joint_names),
                                  int(later[0]) if later.size else None, tol)
        if result.moved and p.reported_running:
            reported += 1                   # an error the planner reported as executing: not a silent move
        elif result.moved:
            moved.append((p.key, f"followed it at {result.moved_ns} ns, {result.deviation_from_expected:.3g} "
                                 "off the motion without it"))
    ok_streamed = sum(p.status == "ok" and p.streamed for p in links)
    checked = sum(p.streamed for p in ok)
    linked = {p.trajectory.stamp_ns for p in links if p.trajectory is not None}
    dev = np.array(deviations)
    return {
        "tolerances": {"tolerance": tol.tolerance, "lag_ms": tol.lag_ns / 1e6, "settle_ms": tol.settle_ns / 1e6,
                       "pose_tolerance": tol.pose_tolerance},
        "joint_states_decoded": int(states.stamps_ns.size), "trajectories_decoded": len(trajectories),
        "trajectories_undecodable": bad, "trajectories_without_path": len(set(trajectories) - linked),
        "ok_outcomes": ok_streamed, "ok_checked": checked, "ok_without_trajectory": ok_streamed - checked,
        "ok_executed_as_planned": checked - len(failures),
        "executed_share": (checked - len(failures)) / ok_streamed if ok_streamed else None,
        "ok_executed_on_time_states": on_time, "late_cycle_states": late,
        "executed_share_on_time_states": on_time / ok_streamed if ok_streamed else None,
        "ok_failures_by_kind": dict(reasons), "ok_failure_examples": failures[:EXAMPLES],
        "ok_max_deviation": float(dev.max()) if dev.size else None,
        "ok_p99_deviation": float(np.percentile(dev, 99)) if dev.size else None,
        "ran_to_end": len(finals), "final_pose_error_max": max(finals) if finals else None,
        "error_trajectories": len(errors), "error_paths_moved": len(moved), "error_moved_examples": moved[:EXAMPLES],
        "error_paths_moved_reported_running": reported,
    }


def _reason_kinds(reason: str, late_cycle: bool = False, before_takeover: bool = False) -> list[str]:
    """The kinds of failure a check's reason names (one reason may name several).

    ``late_cycle``: the worst joint state came more than the lag + lead after the one before it (the
    controller's cycle was late: the joint stood still meanwhile). ``before_takeover``: it is stamped
    before the path's take-over, on the continuation of the running motion (the path was planned from a
    state the robot was not in, e.g. a stale one).
    """
    off = "off its motion" + (" before its take-over (on its continuation)" if before_takeover else "") + (
        " after a joint_states gap beyond lag + lead (a late controller cycle)" if late_cycle else "")
    kinds = {"off its motion": off, "no joint states": "no joint states in its window",
             "last point": "last point not at the path's last pose", "ended": "ended off the path's last pose",
             "no settled": "no settled joint state after its end"}
    return [kind for text, kind in kinds.items() if text in reason]


def refusal_counts(errors: dict) -> dict:
    """Error reasons (classes) the issue's targets name: 'did not send', and no/stale joint states."""
    return {"did_not_send": sum(n for r, n in errors.items() if "did not send" in r),
            "no_or_stale_joint_states": sum(n for r, n in errors.items() if "no joint states" in r
                                            or "joint_states stamps" in r)}


def execution_counts(rec) -> dict:
    """The planner's own ``execution`` statuses by kind (taken_over, done, deviated, ...)."""
    return dict(Counter(v.get("execution", "?") for vs in rec.executions.values() for v in vs).most_common())
