"""The planner's outcome of one path: the received path, and the values its one status reports."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prrr_planner.core.execution.handover import HandOver
from prrr_planner.core.execution.limit_check import limit_ratios
from prrr_planner.core.kinematics.limits import JointLimits
from prrr_planner.core.motion import Motion
from prrr_planner.core.planner import Plan, RedundancyPlanner
from prrr_planner.nodes import protocol
from prrr_planner.nodes.common import stamp_key_of
from prrr_planner.nodes.path_turns import PathJob


@dataclass(frozen=True)
class PublishedPath:
    """A path whose trajectory is out, waiting for its confirmation: what its outcome needs.

    ``marks``: perf_counter times (s) of its steps so far (:func:`ok_figures` reads them).
    """

    job: PathJob
    planner: RedundancyPlanner
    settings: object              # the PlannerNodeSettings it was planned with
    plan: Plan
    motion: Motion
    handover: HandOver
    marks: list


def job_values(job: PathJob, outcome: protocol.Outcome, reason: str) -> dict:
    """The values that name the outcome of ``job``."""
    return protocol.outcome_values(job.seq, stamp_key_of(job.data), outcome, reason)


def plan_figures(plan: Plan) -> dict:
    """The figures of a plan (an ok or refused outcome with a plan reports them)."""
    return {"planning_time_ms": f"{plan.elapsed_s * 1e3:.3f}", "evaluations": plan.evaluations,
            "iterations": plan.iterations, "optimization_points": len(plan.optimization_points),
            "trajectory_points": len(plan.trajectory_points), "reduced_objective": f"{plan.reduced_objective:.6f}",
            "objective": f"{plan.objective:.6f}", "q_r": " ".join(f"{v:.6f}" for v in plan.q_r),
            "variant": plan.variant}


def peak_shares(trajectory, limits: JointLimits, compiled: bool) -> np.ndarray:
    """Peak |v| / v_max and |a| / a_max over all joints of the continuous motion, (2,); 1 = at a limit.

    :func:`~prrr_planner.core.execution.limit_check.limit_ratios`; ``compiled`` takes its peaks from the
    numba twin (the numpy reference costs milliseconds on every ok answer).
    """
    return limit_ratios(trajectory, limits, compiled)[:2].max(axis=1)


def ok_figures(job: PathJob, marks: list[float], motion: Motion, handover: HandOver, shares) -> dict:
    """The figures of an ok outcome; ``marks``: handling began, state, plan, motion, published, confirmed.

    ``handover``: what was sent (its stamp names the trajectory message; the motion begins at its
    take-over). ``shares``: the motion's :func:`peak_shares` (velocity, acceleration) of the limits it was
    timed under.
    """
    traj = motion.trajectory
    return {"handling_time_ms": f"{(marks[-1] - marks[0]) * 1e3:.3f}",
            "queued_ms": f"{(marks[0] - job.received) * 1e3:.3f}",
            # where the time went: message in -> robot state -> plan -> motion -> published -> confirmed executed
            "time_split_ms": " ".join(f"{(b - a) * 1e3:.2f}" for a, b in zip(marks, marks[1:])),
            "trajectory_points_sent": len(handover.trajectory.times),
            "continuation_points": handover.continuation_points, "trajectory_duration_s": f"{traj.duration:.3f}",
            protocol.TRAJECTORY_STAMP: protocol.ns_key(handover.stamp_ns),
            protocol.TAKES_OVER_AT: protocol.ns_key(handover.takeover_ns),
            "motion_min_dexterity": f"{motion.check.min_dexterity:.4f}",
            "peak_velocity_share": f"{shares[0]:.4f}", "peak_acceleration_share": f"{shares[1]:.4f}"}


def shutdown_text(seq: int, exc: BaseException) -> str:
    """The one line of path ``seq`` in hand when the node shut down (``exc``: what the step ran into)."""
    if isinstance(exc, protocol.ShutDown) and exc.args and exc.args[0] != protocol.ShutDown.GENERIC:
        return f"path {seq}: {exc.args[0]}; not published: the node is shutting down"
    cause = "" if isinstance(exc, protocol.ShutDown) else f" ({type(exc).__name__} once shut down)"
    return f"path {seq}: no outcome{cause}: the node shut down before it was answered"
