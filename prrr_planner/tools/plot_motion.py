"""plot_motion: a PNG of one planned motion, its joints against their limits, its dexterity, its path.

The motion is planned from home with the core API (``RedundancyPlanner.plan_motion``, the robot at
rest at ``home_pose``) under the robot's joint limits (config/robot.yaml ``joint_limits``), with the
demo's speeds. The figure shows, over time (the reconfiguration shaded):

- the rails' positions λ [m] and the revolute joints' angles θ [rad], with their position limits;
- every joint's velocity and acceleration as a share of its limit (dashed at ±1);
- the dexterity along the continuous motion (the quintics sampled at ``--rate``, the pose by FK),
  with the planner's ``min_dexterity``;
- the path in the plane: the trajectory points, the optimization points with their discs ρ, and the
  reconfiguration from home.

    python -m prrr_planner.tools.plot_motion --path circle --out docs/motion.png
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prrr_planner.core.execution.limit_check import limit_ratios
from prrr_planner.core.motion import MotionSettings, RobotState
from prrr_planner.core.planner import RedundancyPlanner
from prrr_planner.resources import default_map, default_robot_yaml
from prrr_planner.tools.demo import RECONFIGURATION_SPEED_MPS, SPEED_MPS, demo_paths

TITLES = {"positions": "joint positions", "velocities": "joint velocities (share of max_velocity)",
          "accelerations": "joint accelerations (share of max_acceleration)", "dexterity": "dexterity over time",
          "path": "path in the plane"}
COLORS = ("tab:blue", "tab:orange", "tab:green")


@dataclass(frozen=True)
class MotionSamples:
    """The continuous motion sampled in time: t (n,) s, joints (n, 6) m/rad, poses (n, 3), dexterity (n,)."""

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    poses: np.ndarray
    dexterity: np.ndarray


def sample_motion(robot, trajectory, rate: float = 200.0) -> MotionSamples:
    """Sample ``trajectory`` at ``rate`` Hz (and its end); poses by FK from the waypoint poses.

    Each sample's FK starts from the pose of the waypoint that begins its segment, so Newton stays on
    the motion's assembly; NaN pose and dexterity where it does not converge.
    """
    t = np.r_[np.arange(0.0, trajectory.duration, 1.0 / rate), trajectory.duration]
    s = trajectory.sample(t)
    guess = trajectory.poses[s.segment]
    fallback = np.where(np.isfinite(guess).all(axis=1, keepdims=True), guess, trajectory.poses[0])
    fk = robot.forward_kinematics_batch(s.positions[:, 3:], s.positions[:, :3], fallback)
    poses = np.where(fk.converged[:, None], fk.poses, np.nan)
    dex = np.full(len(t), np.nan)
    dex[fk.converged] = robot.dexterity(poses[fk.converged], s.positions[fk.converged, :3])
    return MotionSamples(t, s.positions, s.velocities, s.accelerations, poses, dex)


def _shade_reconfiguration(ax, trajectory) -> None:
    k = trajectory.reconfiguration_points
    if k > 1:
        ax.axvspan(0.0, trajectory.times[k - 1], color="0.92", zorder=0, label="reconfiguration")


def _draw_joints(axes, robot, trajectory, samples: MotionSamples, limits) -> None:
    """Positions (rails, revolute joints, each with its position limits), velocity and acceleration shares."""
    names = robot.config.joint_names
    lower, upper = robot.config.joint_limits()
    ax_lam, ax_theta = axes[0], axes[0].twinx()
    for j in range(6):
        ax, style = (ax_lam, "-") if j < 3 else (ax_theta, ":")
        ax.plot(samples.t, samples.positions[:, j], style, color=COLORS[j % 3], lw=1.2, label=names[j])
    for ax, js, unit in ((ax_lam, slice(0, 3), "m"), (ax_theta, slice(3, 6), "rad")):
        for bound in sorted({*lower[js], *upper[js]}):
            ax.axhline(bound, ls="--", lw=0.8, color="0.4" if unit == "m" else "0.7")
    ax_lam.set(ylabel="λ, rails [m] (solid)", title=f"{TITLES['positions']} (dashed: position limits)")
    ax_theta.set_ylabel("θ, revolute [rad] (dotted)")
    lines = ax_lam.get_lines()[:3] + ax_theta.get_lines()[:3]
    ax_lam.legend(lines, names, fontsize=7, ncol=2, loc="upper right")
    shares = {"velocities": samples.velocities / limits.max_velocity,
              "accelerations": samples.accelerations / limits.max_acceleration}
    ratios = limit_ratios(trajectory, limits)
    for ax, (key, share), kind, peak in zip(axes[1:], shares.items(), ("v", "a"), ratios[:2]):
        for j in range(6):
            ax.plot(samples.t, np.nan_to_num(share[:, j]), "-" if j < 3 else ":", color=COLORS[j % 3], lw=1.0)
        for bound in (-1.0, 1.0):
            ax.axhline(bound, ls="--", lw=0.8, color="k")
        top = (limits.max_velocity, limits.max_acceleration)[kind == "a"]
        unit = ("m/s", "rad/s") if kind == "v" else ("m/s²", "rad/s²")
        ax.set(ylabel=f"{kind} / {kind}_max  (λ: {top[0]:g} {unit[0]}, θ: {top[3]:g} {unit[1]})",
               title=f"{TITLES[key]}, peak {peak.max():.0%}", ylim=(-1.15, 1.15))
    for ax in axes:
        _shade_reconfiguration(ax, trajectory)
        ax.set_xlabel("time [s]")


def _draw_dexterity(ax, trajectory, samples: MotionSamples, min_dexterity: float) -> None:
    ax.plot(samples.t, samples.dexterity, color="tab:purple", lw=1.2, label="dexterity 1/κ(J_h)")
    ax.axhline(min_dexterity, ls="--", lw=0.8, color="tab:red", label=f"min_dexterity = {min_dexterity:g}")
    i = int(np.nanargmin(samples.dexterity))
    ax.plot(samples.t[i], samples.dexterity[i], "v", color="tab:red", label=f"lowest {samples.dexterity[i]:.3f}")
    _shade_reconfiguration(ax, trajectory)
    ax.set(xlabel="time [s]", ylabel="dexterity [-]", title=TITLES["dexterity"], ylim=(0.0, 1.0))
    ax.legend(fontsize=7, loc="lower right")


def _draw_path(ax, plan, trajectory, path: np.ndarray) -> None:
    from matplotlib.collections import EllipseCollection
    opt, rho = plan.optimization_points, plan.optimization_radii
    discs = EllipseCollection(2 * rho, 2 * rho, np.zeros_like(rho), units="xy", offsets=opt[:, :2],
                              offset_transform=ax.transData, facecolors="none", edgecolors="tab:green",
                              linewidths=0.6, alpha=0.7)
    ax.add_collection(discs)
    k = max(trajectory.reconfiguration_points, 1)
    reconf = trajectory.poses[:k]
    ax.plot(reconf[:, 0], reconf[:, 1], "--", color="0.5", lw=1.0, label="reconfiguration")
    ax.plot(path[:, 0], path[:, 1], "-", color="0.8", lw=3.0, label="given path")
    tp = plan.trajectory_points
    ax.plot(tp[:, 0], tp[:, 1], ".", ms=2.0, color="tab:blue", label=f"{len(tp)} trajectory points")
    ax.plot(opt[:, 0], opt[:, 1], "x", ms=5.0, color="tab:green",
            label=f"{len(opt)} optimization points (disc ρ)")
    ax.plot(*trajectory.poses[0, :2], "o", color="k", ms=4, label="start (home)")
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title=TITLES["path"])
    ax.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.12))


def draw_motion(planner, motion, path, *, rate: float = 200.0, title: str = ""):
    """The figure of a successful ``motion`` (from ``planner.plan_motion(path, ...)``), not saved.

    Parameters
    ----------
    planner : the :class:`~prrr_planner.core.planner.RedundancyPlanner` that planned it (robot, min_dexterity).
    motion : its :class:`~prrr_planner.core.motion.Motion` (success).
    path : (N, 3) the poses that were planned (x, y [m], φ [rad]).
    rate : samples per second of the continuous motion.

    Returns
    -------
    matplotlib.figure.Figure, axes titled as in :data:`TITLES` (positions, velocities, accelerations,
    dexterity, path).
    """
    from matplotlib.figure import Figure
    if not motion.success:
        raise ValueError(f"no motion to draw: {motion.message}")
    robot, traj, plan = planner.robot, motion.trajectory, motion.plan
    limits = robot.config.motion_limits
    samples = sample_motion(robot, traj, rate)
    fig = Figure(figsize=(12.0, 9.0), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(1.6, 1.0))
    time_axes = [fig.add_subplot(grid[i, 0]) for i in range(3)]
    for ax in time_axes[1:]:
        ax.sharex(time_axes[0])
    _draw_joints(time_axes, robot, traj, samples, limits)
    _draw_dexterity(fig.add_subplot(grid[0, 1]), traj, samples, planner.settings.min_dexterity)
    _draw_path(fig.add_subplot(grid[1:, 1]), plan, traj, np.asarray(path, float))
    fig.suptitle(title or f"{motion.message}; q_r = {np.round(plan.q_r, 4).tolist()} m (r = {robot.redundancy})",
                 fontsize=9)
    return fig


def main(argv=None) -> int:
    paths = demo_paths()
    p = argparse.ArgumentParser(prog="plot_motion", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--path", choices=sorted(paths), default="circle", help="which demo path (circle)")
    p.add_argument("--out", default="docs/motion.png", help="PNG to write (docs/motion.png)")
    p.add_argument("--redundancy", type=int, default=3, choices=(1, 2, 3), help="r: the shipped map to plan with (3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the optimizer and the reconfiguration search (0)")
    p.add_argument("--speed", type=float, default=SPEED_MPS, help=f"largest platform speed, m/s ({SPEED_MPS})")
    p.add_argument("--reconfiguration-speed", type=float, default=RECONFIGURATION_SPEED_MPS,
                   help=f"largest rail speed while reconfiguring, m/s ({RECONFIGURATION_SPEED_MPS})")
    p.add_argument("--rate", type=float, default=200.0, help="samples per second of the drawn motion (200)")
    p.add_argument("--dpi", type=int, default=80, help="resolution of the PNG (80)")
    args = p.parse_args(argv)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("plot_motion needs matplotlib: pip install matplotlib", file=sys.stderr)
        return 2
    name, path = paths[args.path]
    # No time budget: the same seed gives the same plan however loaded the machine is.
    planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(args.redundancy), seed=args.seed,
                                           time_budget=None)
    settings = MotionSettings(cartesian_speed=args.speed, reconfiguration_speed=args.reconfiguration_speed,
                              seed=args.seed)
    motion = planner.plan_motion(path, RobotState.at_rest(planner.robot), settings)
    if not motion.success:
        print(f"plot_motion: no motion for the {args.path}: {motion.message}", file=sys.stderr)
        return 1
    fig = draw_motion(planner, motion, path, rate=args.rate, title=f"{name}: {motion.message}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=args.dpi)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
