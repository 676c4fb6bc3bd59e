"""The soak tool without ROS: its random paths, the process probe, the figures of a recorded run, the report."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from prrr_planner.tools.soak import cli
from prrr_planner.tools.soak.faults import controller_parameters, stall_times
from prrr_planner.tools.soak.processes import ProcessProbe, load_average
from prrr_planner.tools.soak.report import report_lines
from prrr_planner.tools.soak.run import code_fingerprint, random_path
from prrr_planner.tools.soak.summary import GAP_LIMIT_S, Recording, Sample, reason_class, summarize


def test_random_paths_are_seeded_small_and_flat():
    a = [random_path(np.random.default_rng(7)) for _ in range(2)]
    assert a[0][0] == a[1][0] and np.array_equal(a[0][1], a[1][1])
    rng = np.random.default_rng(3)
    kinds = set()
    for _ in range(60):
        kind, poses = random_path(rng)
        kinds.add(kind)
        assert poses.ndim == 2 and poses.shape[1] == 3 and len(poses) >= 8
        assert np.all(poses[:, 2] == 0.0)
        assert np.all((0.40 < poses[:, 0]) & (poses[:, 0] < 0.80) & (0.28 < poses[:, 1]) & (poses[:, 1] < 0.62))
    assert kinds == {"circle", "arc", "line"}


def test_reason_class_drops_the_numbers_only():
    assert reason_class("path 12: q_r 0.31 m beyond the stroke") == "path #: q_r # m beyond the stroke"
    assert reason_class("paths 3..7 too far, 1e-3 off") == reason_class("paths 4..9 too far, 2.5e-4 off")
    assert reason_class("") == "(no reason)"


def test_process_probe_reads_a_live_process_and_none_once_it_ended():
    probe = ProcessProbe()
    me = os.getpid()
    rss, cpu = probe.rss_mib(me), probe.cpu_seconds(me)
    assert rss is not None and 1.0 < rss < 1e5
    assert cpu is not None and cpu > 0.0
    child = subprocess.Popen([sys.executable, "-c", "x = b'1' * (64 * 2**20); print(flush=True); input()"],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        child.stdout.readline()                                  # the child holds its 64 MiB now
        assert probe.rss_mib(child.pid) >= 64.0
        assert probe.cpu_seconds(child.pid) is not None
    finally:
        child.communicate(b"\n")
    assert probe.rss_mib(child.pid) is None and probe.cpu_seconds(child.pid) is None
    load = load_average()
    assert np.isnan(load) or load >= 0.0


def test_code_fingerprint_names_the_package_source(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    first = code_fingerprint(tmp_path)
    assert "of 2 files" in first
    (tmp_path / "a.py").write_text("x = 3\n")
    assert code_fingerprint(tmp_path).split()[1] != first.split()[1]


def _recording(**over) -> Recording:
    """A run of 5 paths (plus the warm-up) with one of each case the summary tells apart."""
    def ok(t, stamp):
        return [(t, {"status": "ok", "trajectory_stamp": stamp})]
    outcomes = {
        "w": ok(0.5, "tw"),
        "p1": ok(11.0, "t1"),
        "p2": ok(12.0, "t2") + ok(12.5, "t2"),                              # answered twice
        "p3": [(13.0, {"status": "error", "reason": "path 3: q_r 0.2 m out of stroke"})],
        "p4": [(14.0, {"status": "superseded"})],
        "p5": ok(15.0, "t5"),
    }
    sent = {"w": ("warm-up", 120, 0.0), **{f"p{i}": ("circle", 60, 10.0 + i) for i in range(1, 7)}}  # p6: missing
    arrival = list(10.0 + 0.01 * np.arange(101))
    arrival[50:] = [t + 0.2 for t in arrival[50:]]                          # one 210 ms gap
    rec = Recording(command="soak --paths 6", code="sha1 x", domain=61, logdir="/tmp/x", warm="w", warmup_s=0.5,
                    t0=10.0, t_end=16.0, t_drained=20.0, late=1, sent=sent, outcomes=outcomes,
                    verdicts={"t1": ("accepted", "", 11.1), "t2": ("refused", "stroke 0.3 m", 12.1)},
                    js_arrival=[arrival], js_stamp=[[100.0 + 0.01 * i for i in range(101)]],
                    samples=[Sample(10.0 + i, 100.0 + i, 50.0, 30.0, 1.5) for i in range(10)],
                    cpu0={"planner": 1.0, "controller": 2.0}, cpu1={"planner": 6.0, "controller": 3.0},
                    exit_codes={"planner": 0, "controller": 0})
    return replace(rec, **over)


def test_summary_counts_every_outcome_and_verdict():
    s = summarize(_recording())
    assert s["paths_sent"] == 6 and s["late_publishes"] == 1
    assert s["outcomes"] == {"ok": 3, "error": 1, "superseded": 1, "missing": 1}
    assert s["missing_examples"] == ["p6"] and s["answered_twice"] == 1
    assert s["errors"] == {"path #: q_r # m out of stroke": 1}
    assert (s["ok"], s["accepted"], s["refused"], s["no_verdict"]) == (3, 1, 1, 1)
    assert s["acceptance"] == 0.5 and s["acceptance_of_all_ok"] == pytest.approx(1 / 3)
    assert s["refusals_top5"] == [("stroke # m", 1)]


def test_summary_counts_no_verdict_during_a_controller_outage_apart():
    kill = {"pid": 1, "t_kill": 14.5, "t_up": 16.0, "state_at_kill": "executing", "restart_s": 1.5}
    s = summarize(_recording(kills=[kill]))
    assert (s["no_verdict"], s["no_verdict_controller_down"]) == (0, 1)        # p5 (t5) at 15 s: in the outage
    assert s["kills"] == [{"pid": 1, "state_at_kill": "executing", "restart_s": 1.5}]
    assert s["cpu_cores_used"] == {}                                            # a new pid restarts the count


def test_summary_memory_gaps_and_cpu():
    s = summarize(_recording())
    planner = s["rss"]["planner"]
    assert (planner["start_mib"], planner["max_mib"], planner["end_mib"]) == (100.0, 109.0, 109.0)
    assert planner["second_half_slope_mib_per_min"] == pytest.approx(60.0)    # 1 MiB per second
    assert s["rss"]["controller"]["second_half_slope_mib_per_min"] == pytest.approx(0.0, abs=1e-9)
    arrival = s["joint_states_arrival"]
    assert arrival["samples"] == 100 and arrival["over_50ms"] == 1
    assert arrival["max_ms"] == pytest.approx(210.0) and arrival["max_ms"] > GAP_LIMIT_S * 1e3
    assert s["joint_states_gaps_over_50ms"]["arrival"] == [(0.49, 210.0)]
    assert s["joint_states_stamps"]["over_50ms"] == 0
    assert s["cpu_cores_used"] == {"planner": pytest.approx(0.5), "controller": pytest.approx(0.1)}
    assert s["load"]["mean"] == 1.5 and s["rss_samples"] == 10


def test_report_prints_the_figures():
    text = "\n".join(report_lines(summarize(_recording())))
    assert "outcomes: ok 3, error 1, superseded 1, missing 1; answered twice: 1" in text
    assert "acceptance 50.000 %" in text and "missing (first): p6" in text
    assert "RSS planner   : start 100.0 MiB, max 109.0 MiB, end 109.0 MiB (second half +60.00 MiB/min)" in text
    assert "1 over 50 ms" in text and "CRASHES" not in text


@pytest.mark.parametrize("argv", [["--rate", "0"], ["--paths", "0"], ["--duration", "-1"],
                                  ["--paths", "5", "--duration", "5"]])
def test_cli_refuses_a_run_of_nothing(argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2


# -- the execution check of a recorded run ---------------------------------------------------------
def _cubic(q0, q1, t0, t1, t):
    """Rest-to-rest cubic from q0 at t0 to q1 at t1 (what a two-point trajectory with zero velocities runs)."""
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)[:, None]
    return q0 + (q1 - q0) * (3 * s**2 - 2 * s**3)


def _executed_recording(robot):
    """Four paths: A ok and followed, B error and not followed, C ok and followed 0.01 rad off, D error and followed."""
    pytest.importorskip("rclpy.serialization", reason="ROS 2 Jazzy (rclpy) is not installed")
    from prrr_planner.nodes.cdr import encode_joint_state, encode_joint_trajectory
    cfg = robot.config
    names = cfg.joint_names
    lam = (cfg.stroke_min + cfg.stroke_max) / 2
    poses = np.array([[0.60, 0.45, 0.0], [0.63, 0.46, 0.02], [0.58, 0.48, -0.03]])
    theta, ok = robot.inverse_kinematics(poses, lam)
    assert ok.all()
    q = np.column_stack([np.broadcast_to(lam, (3, 3)), theta])
    plan = {"A": (10.0, 0, 1, "ok"), "B": (11.5, 1, 2, "error"), "C": (13.0, 1, 2, "ok"), "D": (15.0, 2, 0, "error")}
    trajectories, outcomes, executions, last_poses, sent = [], {}, {}, {}, {}
    for seq, (key, (t0, a, b, status)) in enumerate(plan.items(), start=1):
        sec, nsec = int(t0), round((t0 % 1) * 1e9)
        stamp = f"{sec}.{nsec:09d}"
        data = encode_joint_trajectory(names, [0.0, 1.0], q[[a, b]], np.zeros((2, 6)), "prrr_base", (sec, nsec))
        trajectories.append((t0, data))
        values = {"path_seq": str(seq), "status": status}
        if status == "ok":
            values["trajectory_stamp"] = stamp               # its take-over: at its stamp (no continuation)
        outcomes[key] = [(t0 + 0.2, values)]
        executions[str(seq)] = [{"path_seq": str(seq), "trajectory_stamp": stamp, "execution": "taken_over"}]
        last_poses[key] = poses[b]
        sent[key] = ("line", 10, t0 - 0.1)
    t_ns = np.arange(9_500_000_000, 16_500_000_000, 10_000_000)
    t = t_ns * 1e-9
    js = np.where((t < 13.0)[:, None], _cubic(q[0], q[1], 10.0, 11.0, t), _cubic(q[1], q[2], 13.0, 14.0, t))
    js[t >= 13.5, 3] += 0.01                                  # C: off its motion, and off its last pose
    js[t >= 15.0] = _cubic(q[2], q[0], 15.0, 16.0, t[t >= 15.0])    # D: followed after all
    states = [encode_joint_state(names, p, np.zeros(6), "prrr_base", divmod(int(s), 1_000_000_000))
              for s, p in zip(t_ns, js)]
    return _recording(sent={"w": ("warm-up", 120, 0.0), **sent}, outcomes=outcomes, trajectories=trajectories,
                      joint_states=states, executions=executions, last_poses=last_poses, hardware="lag")


def test_execution_figures_check_every_path_of_a_recording(robot):
    s = summarize(_executed_recording(robot))
    e = s["execution"]
    assert (e["ok_outcomes"], e["ok_checked"], e["ok_executed_as_planned"]) == (2, 2, 1)
    assert e["executed_share"] == 0.5 and e["trajectories_without_path"] == 0
    assert e["ok_executed_on_time_states"] == 1 and e["late_cycle_states"] == 0
    assert e["ok_failures_by_kind"] == {"off its motion": 1, "ended off the path's last pose": 1}
    assert [key for key, _ in e["ok_failure_examples"]] == ["C"]
    assert e["ok_max_deviation"] == pytest.approx(0.01, rel=1e-6)
    assert (e["error_trajectories"], e["error_paths_moved"]) == (2, 1)
    assert [key for key, _ in e["error_moved_examples"]] == ["D"]
    assert e["ran_to_end"] == 2 and e["final_pose_error_max"] > 1e-3
    text = "\n".join(report_lines(s))
    assert "1 of 2 ok outcomes executed as planned (50.000 %)" in text and "that moved the robot: 1" in text


def test_refusals_the_targets_name_and_the_stalls_are_counted():
    rec = _recording(outcomes={**_recording().outcomes,
                               "p6": [(16.0, {"status": "error", "reason": "the robot is moving on a motion this "
                                                                          "planner did not send (...)"})]},
                     stalls=[{"t_stop": 12.0, "t_cont": 14.0, "length_s": 2.0, "state_at_stop": "executing"}])
    s = summarize(rec)
    assert s["refusals"] == {"did_not_send": 1, "no_or_stale_joint_states": 0}
    assert s["stalls"] == [{"at_s": 2.0, "length_s": 2.0, "state_at_stop": "executing"}]
    assert s["execution"] is None and "execution check: no trajectories recorded" in "\n".join(report_lines(s))


def test_hardware_choices_are_controller_parameters():
    assert controller_parameters("lag", ["receipt_delay_ms:=40.0"]) == [
        "hardware:=lag", "hardware_time_constant_ms:=10.0", "receipt_delay_ms:=40.0"]
    assert controller_parameters("position") == ["state_interfaces:=[position]"]
    assert controller_parameters(None) == []
    with pytest.raises(ValueError):
        controller_parameters("servo")
    waits = stall_times(np.random.default_rng(4), 10.0, 50)
    assert waits == stall_times(np.random.default_rng(4), 10.0, 50)
    assert all(5.0 <= w <= 15.0 and 1.5 <= length <= 2.5 for w, length in waits)


def test_failure_kinds_name_where_and_why():
    from prrr_planner.tools.soak.executed import _reason_kinds
    assert _reason_kinds("joint states 0.1 off its motion at 5 ns; the robot ended 0.1 from the path's last pose") \
        == ["off its motion", "ended off the path's last pose"]
    assert _reason_kinds("joint states 0.1 off its motion at 5 ns", True, True) == [
        "off its motion before its take-over (on its continuation) after a joint_states gap beyond lag + lead "
        "(a late controller cycle)"]
