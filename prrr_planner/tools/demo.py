"""demo: start the planner and the simulated controller, send a circle and a figure-eight, show results.

Everything goes over real DDS topics between separate processes, as with ``ros2 run``; the values
printed are read back from the topics (diagnostics, joint states, end-effector pose).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from prrr_planner.tools.paths import circle, figure_eight
from prrr_planner.tools.ros_env import loopback_domain

# The demo's planner parameters (also what plot_motion draws the demo paths with).
SPEED_MPS = 0.25
RECONFIGURATION_SPEED_MPS = 0.2


def demo_paths() -> dict[str, tuple[str, np.ndarray]]:
    """The demo's paths by short name (circle, figure8, turning): (description, poses (N, 3))."""
    turning = circle((0.6, 0.45), 0.1, 200)
    turning[:, 2] = 0.4 * np.sin(np.linspace(0.0, 2.0 * np.pi, len(turning)))
    return {"circle": ("circle r = 0.15 m around (0.60, 0.45)", circle((0.6, 0.45), 0.15, 200)),
            "figure8": ("figure-eight 0.2 m wide around (0.60, 0.50)", figure_eight((0.6, 0.5), 0.1, 200)),
            "turning": ("circle r = 0.10 m turning the platform by up to ±0.4 rad", turning)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="demo", description=__doc__)
    ap.add_argument("--speed", type=float, default=SPEED_MPS,
                    help=f"largest Cartesian speed along the paths, m/s ({SPEED_MPS})")
    ap.add_argument("--variant", default="c/m", help="planner variant (c/m)")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random 5..94)")
    args = ap.parse_args(argv)
    domain = loopback_domain(args.domain_id)
    try:
        from prrr_planner.nodes.client import running_nodes
    except ImportError as exc:
        print(f"demo needs ROS 2 Jazzy (rclpy): {exc}. Run scripts/setup.sh first.", file=sys.stderr)
        return 2
    logdir = Path(tempfile.mkdtemp(prefix="prrr_demo_"))
    print(f"starting prrr_planner and prrr_controller (ROS_DOMAIN_ID={domain}, logs in {logdir}); the first "
          "start compiles the planner's kernels (cached afterwards)")
    planner_args = ["-p", f"variant:={args.variant}", "-p", f"cartesian_speed_mps:={args.speed}",
                    "-p", f"reconfiguration_speed_mps:={RECONFIGURATION_SPEED_MPS}"]
    try:
        with running_nodes({"planner": ("planner_node", planner_args), "controller": ("controller_node", [])},
                           domain_id=domain, log_dir=logdir) as run:
            failures = sum(not run_one(run.client, name, path) for name, path in demo_paths().values())
            return 1 if failures else 0
    except RuntimeError as exc:
        print(f"{exc}\n(logs in {logdir})", file=sys.stderr)
        return 1


def run_one(client, name: str, path: np.ndarray) -> bool:
    print(f"\n== {name}: {len(path)} poses")
    mark = client.mark()
    t0 = time.monotonic()
    stamp = client.publish_path(path)
    out = client.outcome(stamp, timeout=30.0)
    if out is None:
        print("   no answer from the planner")
        return False
    latency = (time.monotonic() - t0) * 1e3
    if out["status"] != "ok":
        print(f"   refused: {out['reason']}")
        return False
    print(f"   q_r = [{out['q_r'].replace(' ', ', ')}] m   (variant {out['variant']})")
    print(f"   planning time {float(out['planning_time_ms']):.1f} ms, {out['evaluations']} FEs, "
          f"{out['optimization_points']} optimization points for {out['trajectory_points']} trajectory points "
          f"(answer after {latency:.1f} ms)")
    print(f"   dexterity over the whole path F = {float(out['objective']):.4f} "
          f"(over the optimization points {float(out['reduced_objective']):.4f})")
    shares = float(out["peak_velocity_share"]), float(out["peak_acceleration_share"])
    print(f"   trajectory: {out['trajectory_points_sent']} waypoints, {out['trajectory_duration_s']} s; peak velocity "
          f"{shares[0]:.0%} and acceleration {shares[1]:.0%} of the joints' limits; executing ...")
    duration = float(out["trajectory_duration_s"])
    done = client.controller_status(lambda v: v["message"] == "trajectory done", duration + 30.0, since=mark)
    if done is None:
        print("   the controller did not finish")
        return False
    end = np.array(done["pose"].split(), dtype=float)
    error = float(np.hypot(*(end[:2] - path[-1, :2])))
    turn = float(abs(np.angle(np.exp(1j * (end[2] - path[-1, 2])))))
    print(f"   controller done: final pose ({end[0]:.6f}, {end[1]:.6f}, {end[2]:.6f}), off the path's last pose by "
          f"{error:.2e} m and {turn:.2e} rad; largest joint error against the controller's desired state "
          f"{done['max_joint_error']} (m, rad); lowest dexterity met {done['min_dexterity']}")
    return True


if __name__ == "__main__":
    raise SystemExit(main())
