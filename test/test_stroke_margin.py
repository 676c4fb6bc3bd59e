"""q_r keeps ``stroke_margin`` inside both ends of every free actuator's stroke (issue 15, observation 9; no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT
from test_motion import at_home

from prrr_planner.core.execution import reconfiguration
from prrr_planner.core.optimize import spso_compiled
from prrr_planner.core.optimize.fitness import PathObjective
from prrr_planner.core.optimize.spso import spso
from prrr_planner.core.planner import PlannerSettings, RedundancyPlanner
from prrr_planner.tools.paths import circle

MAPS = {r: ROOT / "config" / "maps" / f"radius_map_r{r}.npz" for r in (1, 2, 3)}
MARGIN = PlannerSettings().stroke_margin


def paths(n: int, seed: int):
    """Circles and lines around the workspace, many of which want an actuator at a stroke end."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        c = (rng.uniform(0.4, 0.8), rng.uniform(0.3, 0.6))
        if i % 2:
            yield circle(c, rng.uniform(0.03, 0.15), int(rng.integers(10, 40)), phi=rng.uniform(-0.4, 0.4))
        else:
            a, b = np.array(c), np.array(c) + rng.uniform(-0.2, 0.2, 2)
            yield np.column_stack([a + np.linspace(0, 1, 12)[:, None] * (b - a), np.full(12, rng.uniform(-0.3, 0.3))])


@pytest.mark.parametrize("r", [1, 2, 3])
def test_no_plan_puts_q_r_within_the_margin_of_a_stroke_end(r):
    planner = RedundancyPlanner.from_files(ROBOT_YAML, MAPS[r], time_budget=None, max_evaluations=4000, seed=1)
    wide = planner.with_settings(stroke_margin=0.0)
    box = planner.robot.stroke_bounds()
    gaps, at_end = [], 0
    for path in paths(30, seed=r):
        plan, old = planner.plan(path), wide.plan(path)
        if np.isnan(plan.q_r).any():
            continue
        gaps.append(np.minimum(plan.q_r - box[:, 0], box[:, 1] - plan.q_r).min())
        at_end += bool(np.minimum(old.q_r - box[:, 0], box[:, 1] - old.q_r).min() < MARGIN)
    assert len(gaps) >= 20
    assert min(gaps) >= MARGIN - 1e-12, min(gaps)
    if r > 1:                              # without the margin some of these plans sat on (or near) a stroke end
        assert at_end > 0


def test_margin_zero_plans_on_the_whole_strokes_as_before():
    """stroke_margin = 0: the optimizer searches robot.stroke_bounds() itself (compiled and numpy), bitwise."""
    planner = RedundancyPlanner.from_files(ROBOT_YAML, MAPS[3], time_budget=None, max_evaluations=3000, seed=4,
                                           stroke_margin=0.0, variant="u/s")
    robot = planner.robot
    stops = {"swarm_size": 40, "max_evaluations": 3000, "stagnation": 8, "stagnation_tol": 1e-2}
    moved = 0
    for path in paths(4, seed=9):
        points = planner.resample(path)
        for compiled in (True, False):
            wide = planner.with_settings(compiled=compiled)
            if compiled:
                ref = spso_compiled.optimize_path(robot, points, early=False, rng=np.random.default_rng(4), **stops)
            else:
                objective = PathObjective(robot, points, early=False, block_growth=wide.settings.block_growth)
                ref = spso(objective, robot.stroke_bounds(), bounded=objective.bounded,
                           rng=np.random.default_rng(4), **stops)
            np.testing.assert_array_equal(wide.plan(path).q_r, ref.x)
            moved += not np.array_equal(wide.with_settings(stroke_margin=MARGIN).plan(path).q_r, ref.x)
    assert moved > 0                       # the margin changes the search (the box scales every draw)


def test_the_margin_shrinks_the_reconfiguration_search_box():
    planner = RedundancyPlanner.from_files(ROBOT_YAML, MAPS[2], time_budget=None)
    robot, cfg = planner.robot, planner.robot.config
    a, b = np.r_[cfg.home_pose, 0.0, 0.0, 0.0], np.r_[cfg.home_pose, 0.1, 0.2, 0.0]
    lo, hi = reconfiguration._box(robot, a, b, 0.005)
    free = list(robot.free_actuators)
    np.testing.assert_array_equal(lo[3:][free], cfg.stroke_min[free] + 0.005)
    np.testing.assert_array_equal(hi[3:][free], cfg.stroke_max[free] - 0.005)
    np.testing.assert_array_equal(lo[5:], [0.0])                   # the locked actuator: between the ends
    lo0, hi0 = reconfiguration._box(robot, a, b, 0.0)
    np.testing.assert_array_equal(lo0[3:][free], cfg.stroke_min[free])


def test_bad_margins_are_refused_naming_the_parameter():
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="stroke_margin must be a finite length >= 0 m"):
            PlannerSettings(stroke_margin=bad)
    from prrr_planner.nodes.planner_settings import PARAMETERS, check_values
    values = {name: p.default for name, p in PARAMETERS.items()}
    assert values["stroke_margin_m"] == MARGIN and check_values(values) == ""
    assert check_values({**values, "stroke_margin_m": -0.01}).startswith("stroke_margin_m must be a finite length")
    # Wider than half a stroke (prismatic_1: [-0.5, 0.5] m): no q_r is left; the plan says so, it does not raise.
    planner = RedundancyPlanner.from_files(ROBOT_YAML, MAPS[3], time_budget=None, stroke_margin=0.6)
    plan = planner.plan(circle((0.6, 0.45), 0.05, 20), at_home(planner.robot))
    assert not plan.success
    assert plan.message.startswith("stroke_margin = 0.6 m leaves no room in the stroke of prismatic_1 [-0.5, 0.5] m")
