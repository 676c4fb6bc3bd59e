"""Golden corpus: the planner's and the motion's results on fixed inputs, recorded once before a refactor.

``python test/golden/corpus.py record`` writes ``test/golden/corpus.npz`` (no pickles) from the code as
it is; ``test_golden.py`` recomputes every case with the code as it is now and requires bitwise equality.
Only the facades are used (``RedundancyPlanner.from_files``, ``plan``, ``plan_motion``), so the corpus
outlives any move of the modules behind them. Wall-clock budgets are off (``time_budget=None``, a large
reconfiguration budget): the results depend on the inputs and seeds only.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

TOP = Path(__file__).resolve().parents[2]
CORPUS = Path(__file__).with_name("corpus.npz")
ROBOT = TOP / "config" / "robot.yaml"
MAPS = {1: "radius_map_r1.npz", 2: "radius_map_r2.npz", 3: "radius_map_r3.npz", "o3": "orientation_map_r3.npz"}
VARIANTS = ("u/s", "c/s", "u/m", "c/m")
PATHS_PER_CELL = 100
NUMPY_PATHS_PER_CELL = 6          # the numpy reference is slower: a prefix of the same paths
MOTIONS = 24
DEMANDING = 0.65      # min_dexterity that part of the corpus misses


def corpus_paths(n: int, seed: int) -> list[np.ndarray]:
    """``n`` paths (k, 3): circles, lines and arcs around the workspace centre, some turning the platform."""
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        c = np.array([0.6, 0.45]) + rng.uniform(-0.08, 0.08, 2)
        kind = i % 3
        k = int(rng.integers(15, 60))
        if kind == 0:                       # circle
            r = rng.uniform(0.03, 0.14)
            t = np.linspace(0.0, 2 * np.pi, k)
        elif kind == 1:                     # arc
            r = rng.uniform(0.05, 0.15)
            t = rng.uniform(0, 2 * np.pi) + np.linspace(0.0, rng.uniform(0.5, 3.0), k)
        else:                               # straight line
            a, b = c + rng.uniform(-0.12, 0.12, 2), c + rng.uniform(-0.12, 0.12, 2)
            s = np.linspace(0.0, 1.0, k)[:, None]
            xy = a + s * (b - a)
        if kind != 2:
            xy = np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])
        yaw = rng.uniform(-0.3, 0.3) * np.sin(np.linspace(0, 2 * np.pi, k)) if i % 4 == 3 else np.zeros(k)
        paths.append(np.column_stack([xy, yaw]))
    return paths


def _planner(map_key, variant: str, compiled: bool, min_dexterity: float = 0.0):
    from prrr_planner.core.planner import RedundancyPlanner
    return RedundancyPlanner.from_files(ROBOT, TOP / "config" / "maps" / MAPS[map_key], variant=variant,
                                        time_budget=None, seed=0, compiled=compiled, min_dexterity=min_dexterity)


def _plan_record(plan) -> dict:
    return {"q_r": plan.q_r, "lambdas": plan.lambdas, "objective": np.float64(plan.objective),
            "reduced_objective": np.float64(plan.reduced_objective), "evaluations": np.int64(plan.evaluations),
            "iterations": np.int64(plan.iterations), "optimization_points": plan.optimization_points,
            "trajectory_points": plan.trajectory_points, "theta": plan.theta, "success": np.bool_(plan.success),
            "message": np.str_(plan.message)}


def at_home(robot):
    from prrr_planner.core.motion import RobotState
    pose = np.asarray(robot.config.home_pose, float)
    return RobotState(pose, np.r_[np.zeros(3), robot.inverse_kinematics(pose[None], np.zeros(3)).theta[0]])


def _start_record(start) -> dict:
    return {"start_pose": start.pose, "start_joints": start.joints, "start_velocities": start.velocities}


def _recorded_start(recorded: dict, key: str):
    """The start state stored with case ``key`` (exact floats: replay does not depend on today's FK)."""
    from prrr_planner.core.motion import RobotState
    return RobotState(*(recorded[f"{key}/start_{n}"] for n in ("pose", "joints", "velocities")))


def _motion_record(m) -> dict:
    out = {"success": np.bool_(m.success), "message": np.str_(m.message), "q_r": m.plan.q_r}
    if m.trajectory is not None:
        tr = m.trajectory
        out.update(times=tr.times, positions=tr.positions, velocities=tr.velocities, poses=tr.poses,
                   reconfiguration_points=np.int64(tr.reconfiguration_points))
    if m.check is not None:
        out.update(check_ok=np.bool_(m.check.ok), check_min_dexterity=np.float64(m.check.min_dexterity),
                   check_end_pose=np.asarray(m.check.end_pose))
    return out


def plan_cases(compiled: bool):
    """Yield (key, record) of every planning case."""
    per_cell = PATHS_PER_CELL if compiled else NUMPY_PATHS_PER_CELL
    paths = corpus_paths(PATHS_PER_CELL, seed=2026)[:per_cell]
    tag = "jit" if compiled else "ref"
    for map_key in (1, 2, 3, "o3"):
        for variant in (VARIANTS if map_key != "o3" else ("c/m", "u/m")):
            planner = _planner(map_key, variant, compiled)
            for i, path in enumerate(paths):
                yield f"plan/{tag}/{map_key}/{variant.replace('/', '')}/{i}", _plan_record(planner.plan(path))
    # Refusals too: a dexterity bound that some paths miss.
    planner = _planner(3, "c/m", compiled, min_dexterity=DEMANDING)
    for i, path in enumerate(paths):
        yield f"plan/{tag}/demanding/{i}", _plan_record(planner.plan(path))


def motion_cases(compiled: bool, recorded: dict | None = None):
    """Yield (key, record): motions from home, then hand-overs to the robot moving on the previous one.

    With ``recorded`` (a loaded corpus) the moving starts are the recorded ones, not computed anew.
    """
    from prrr_planner.core.motion import MotionSettings, RobotState
    planner = _planner(3, "c/m", compiled, min_dexterity=0.6)
    settings = MotionSettings(reconfiguration_budget=30.0, seed=0)
    paths = corpus_paths(MOTIONS, seed=7)
    tag = "jit" if compiled else "ref"
    home = at_home(planner.robot)
    previous = None
    for i, path in enumerate(paths):
        m = planner.plan_motion(path, home, settings)
        yield f"motion/{tag}/home/{i}", _motion_record(m)
        if previous is not None and previous.success:
            tr = previous.trajectory
            t = tr.times[len(tr.times) * 2 // 3] + 0.3 * (tr.times[1] - tr.times[0])
            key = f"motion/{tag}/moving/{i}"
            if recorded is None:
                js = tr.sample(t)
                seed = js.segment[0]
                fk = planner.robot.forward_kinematics(js.positions[0, 3:], js.positions[0, :3], tr.poses[seed])
                start = RobotState(fk.pose, js.positions[0], js.velocities[0])
            else:
                start = _recorded_start(recorded, key)
            yield key, {**_start_record(start), **_motion_record(planner.plan_motion(path, start, settings))}
        previous = m if m.success else previous
        if i < 4:                 # a start velocity the interpolation cannot take: refused by the motion check
            wild = RobotState(home.pose, home.joints, np.array([0.0, 0.0, 0.0, 40.0, -40.0, 40.0]) * (i + 1) / 4)
            yield f"motion/{tag}/wild/{i}", _motion_record(planner.plan_motion(path, wild, settings))


def all_cases(compiled: bool):
    yield from plan_cases(compiled)
    yield from motion_cases(compiled)


DIGEST_ABOVE = 16       # arrays with more elements are stored as a SHA-256 of their bytes (exact, and small)


def digest(value) -> np.ndarray:
    """``value`` itself if small, else the SHA-256 of its dtype, shape and bytes (bitwise identity)."""
    a = np.asarray(value)
    if a.size <= DIGEST_ABOVE or a.dtype.kind == "U":
        return a
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).tobytes())
    return np.str_("sha256:" + h.hexdigest())


def flatten(cases) -> dict[str, np.ndarray]:
    flat = {}
    for key, record in cases:
        for name, value in record.items():
            flat[f"{key}/{name}"] = digest(value)
    return flat


def record() -> None:
    flat = {**flatten(all_cases(True)), **flatten(all_cases(False))}
    np.savez_compressed(CORPUS, **flat)
    print(f"wrote {CORPUS} ({len(flat)} arrays)")


if __name__ == "__main__":
    if sys.argv[1:] != ["record"]:
        sys.exit("usage: corpus.py record")
    record()
