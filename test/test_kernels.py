"""The compiled kernels against the numpy reference (no ROS): same q_r, FEs and iterations, bitwise.

The reference is the numpy planner with ``block_growth=1`` (one point at a time, as the paper and the
compiled fitness walk them). Runs stop by FE budget, iterations (callback-free: small budgets),
stagnation or target; never by wall-clock time, which is not reproducible.
"""

from __future__ import annotations

import math
import os
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from greedy_reference import greedy_cover_plain

from prrr_planner.core import jit
from prrr_planner.core.execution.state import RobotState
from prrr_planner.core.kinematics import compiled as kinematics_compiled
from prrr_planner.core.maps import cover
from prrr_planner.core.maps.cover import greedy_cover
from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.optimize import fitness_compiled, spso, spso_compiled
from prrr_planner.core.optimize.fitness import PathObjective
from prrr_planner.core.optimize.variants import VARIANTS
from prrr_planner.core.planner import PlannerSettings, RedundancyPlanner
from prrr_planner.resources import default_map
from prrr_planner.tools.paths import circle

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


@pytest.fixture(scope="module", autouse=True)
def _warm():
    RedundancyPlanner.warm_up()


@pytest.fixture(scope="module")
def planners(robot):
    out = {}
    for r in (1, 2, 3):
        rb = robot.with_redundancy(r)
        out[r] = RedundancyPlanner(rb, load_map(default_map(r), rb), PlannerSettings(time_budget=None))
    return out


def random_circle(robot, rng, n=None):
    """A closed circle of random centre and radius inside the workspace, (n + 1, 3)."""
    (x0, x1), (y0, y1) = robot.config.workspace
    radius = rng.uniform(0.05, 0.2)
    centre = (rng.uniform(x0 + radius, x1 - radius), rng.uniform(y0 + radius, y1 - radius))
    return circle(centre, radius, int(n or rng.integers(20, 220)))


def assert_same_plan(a, b):
    np.testing.assert_array_equal(a.q_r, b.q_r)
    assert (a.evaluations, a.iterations) == (b.evaluations, b.iterations)
    # F itself may differ by an ulp where numpy's vectorised arccos differs from libm's (AVX-512).
    assert a.reduced_objective == pytest.approx(b.reduced_objective, rel=1e-14, abs=1e-15)
    assert a.message.split(":")[-1] == b.message.split(":")[-1]


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("r", [1, 2, 3])
def test_compiled_planner_equals_numpy_reference(planners, robot, variant, r):
    planner = planners[r]
    rng = np.random.default_rng(1000 * r + list(VARIANTS).index(variant))
    stops = [{"max_evaluations": 50_000, "stagnation": 8},                    # the online stop rule
             {"max_evaluations": int(rng.integers(100, 5_000)), "stagnation": None},   # FE budget mid-iteration
             {"max_evaluations": 50_000, "stagnation": 3, "stagnation_tol": 0.0}]
    for case, stop in enumerate(stops):
        path = random_circle(robot, rng)
        seed = int(rng.integers(0, 2**31))
        ref = planner.with_settings(variant=variant, seed=seed, compiled=False, block_growth=1, **stop).plan(path)
        fast = planner.with_settings(variant=variant, seed=seed, compiled=True, **stop).plan(path)
        assert ref.evaluations > 0, (case, ref.message)
        assert_same_plan(fast, ref)
        np.testing.assert_array_equal(fast.theta, ref.theta)


@pytest.mark.parametrize("early", [False, True])
def test_optimizer_equals_spso_for_every_stop_rule(robot, early):
    """optimize_path vs spso(PathObjective(block_growth=1)) directly: target, budget, stagnation, tiny swarms."""
    rng = np.random.default_rng(7 + early)
    n = 0
    for r in (1, 2, 3):
        rb = robot.with_redundancy(r)
        for _ in range(3):
            points = random_circle(rb, rng, 40)
            seed = int(rng.integers(0, 2**31))
            for stop in ({"max_evaluations": 8_000, "target": -0.25}, {"max_evaluations": 30},
                         {"max_evaluations": 777, "swarm_size": 5}, {"stagnation": 4, "max_evaluations": None},
                         {"max_evaluations": 8_000, "target": 0.5}):        # target above 0: reached at once
                ref = spso.spso(PathObjective(rb, points, early=early, block_growth=1), rb.stroke_bounds(),
                                bounded=early, rng=np.random.default_rng(seed), **stop)
                fast = spso_compiled.optimize_path(rb, points, early=early, rng=np.random.default_rng(seed), **stop)
                np.testing.assert_array_equal(fast.x, ref.x)
                assert (fast.evaluations, fast.iterations, fast.success, fast.message) == \
                       (ref.evaluations, ref.iterations, ref.success, ref.message), stop
                assert fast.value == pytest.approx(ref.value, rel=1e-14, abs=1e-15)
                n += 1
    assert n == 45


def test_compiled_fitness_counts_and_scores_as_the_reference(robot, rng):
    """CompiledObjective vs PathObjective(block_growth=1) over a sequence of bounded calls."""
    rb = robot.with_redundancy(3)
    points = random_circle(rb, rng, 60)
    box = rb.stroke_bounds()
    ref = PathObjective(rb, points, early=True, block_growth=1)
    fast = fitness_compiled.CompiledObjective(rb, points, True)
    Q = rng.uniform(box[:, 0], box[:, 1], (40, 3))
    a, b = ref(Q), fast(Q)
    np.testing.assert_allclose(b.values, a.values, rtol=1e-14, atol=0)
    bound = a.values.copy()
    for _ in range(10):
        Q = np.clip(Q + rng.normal(0.0, 0.01, Q.shape), box[:, 0], box[:, 1])
        a, b = ref(Q, bound), fast(Q, bound)
        np.testing.assert_array_equal(b.evaluations, a.evaluations)
        np.testing.assert_allclose(b.values, a.values, rtol=1e-14, atol=0)
        np.testing.assert_allclose(fast._score, ref._score, rtol=1e-14, atol=0)
        bound = np.minimum(bound, a.values)
    assert fast.evaluations == ref.evaluations
    assert 0 < ref.evaluations < 11 * 40 * 60          # the early termination saved something


def _criterion_inputs(robot, r, rng, phi):
    """Robot with redundancy r, 200 points around the workspace (|φ| ≤ phi) and 30 settings around the strokes."""
    rb = robot.with_redundancy(r)
    (x0, x1), (y0, y1) = rb.config.workspace
    points = np.column_stack([rng.uniform(x0 - 0.1, x1 + 0.1, 200), rng.uniform(y0 - 0.1, y1 + 0.1, 200),
                              rng.uniform(-phi, phi, 200)])
    box = rb.stroke_bounds()
    return rb, points, rng.uniform(box[:, 0] - 0.05, box[:, 1] + 0.05, (30, r))


def test_criterion_matches_the_reference_within_ulps(robot, rng):
    """Inside and outside the strokes and the reach (penalty branch), r = 1..3."""
    for r in (1, 2, 3):
        rb, points, Q = _criterion_inputs(robot, r, rng, phi=0.6)
        a = PathObjective(rb, points).criterion(Q)
        b = fitness_compiled.CompiledObjective(rb, points).criterion(Q)
        assert (a < 0).any() and (a > 0).any()
        np.testing.assert_array_equal(np.sign(b), np.sign(a))
        assert np.max(np.abs(b - a) / np.spacing(np.abs(a))) <= 8


def test_signed_criterion_matches_the_reference(robot, rng):
    """With side = ±1: both sides, the singularities between, infeasible settings; sign and value agree."""
    for r in (1, 2, 3):
        rb, points, Q = _criterion_inputs(robot, r, rng, phi=1.2)
        free = PathObjective(rb, points).criterion(Q)
        for side in (1.0, -1.0):
            a = PathObjective(rb, points, side=side).criterion(Q)
            b = fitness_compiled.CompiledObjective(rb, points, side=side).criterion(Q)
            np.testing.assert_array_equal(np.sign(b), np.sign(a))
            assert np.max(np.abs(b - a) / np.spacing(np.abs(a))) <= 8
            # The accepted side keeps f; the other side scores -(f + 1e-12); infeasible as before.
            det_sign = np.sign(rb.dexterity_and_det_from_state(rb.state(
                np.repeat(points[None], len(Q), 0).reshape(-1, 3),
                np.repeat(rb.lambdas_from_q(Q), len(points), 0)))[1]).reshape(a.shape)
            right, wrong = (free >= 0) & (det_sign == side), (free >= 0) & (det_sign != side)
            assert right.any() and wrong.any()
            np.testing.assert_array_equal(a[right], free[right])
            np.testing.assert_array_equal(a[wrong], -(free[wrong] + 1e-12))
            np.testing.assert_array_equal(a[free < 0], free[free < 0])
    with pytest.raises(ValueError, match="side must be"):
        fitness_compiled.CompiledObjective(robot, points, side=0.5)


@pytest.mark.parametrize("early", [False, True])
def test_signed_optimizer_equals_spso(robot, early):
    """optimize_path(side=±1) vs spso(PathObjective(side=±1, block_growth=1)): same q_r, FEs, iterations."""
    rng = np.random.default_rng(70 + early)
    for r in (1, 2, 3):
        rb = robot.with_redundancy(r)
        for side in (1.0, -1.0):
            points = circle((rng.uniform(0.4, 0.8), rng.uniform(0.3, 0.6)), 0.08, 30, phi=rng.uniform(-1.2, 1.2))
            seed = int(rng.integers(0, 2**31))
            for stop in ({"stagnation": 8, "max_evaluations": 50_000}, {"max_evaluations": 777, "swarm_size": 5}):
                ref = spso.spso(PathObjective(rb, points, early=early, block_growth=1, side=side), rb.stroke_bounds(),
                                bounded=early, rng=np.random.default_rng(seed), **stop)
                fast = spso_compiled.optimize_path(rb, points, early=early, side=side, rng=np.random.default_rng(seed),
                                             **stop)
                np.testing.assert_array_equal(fast.x, ref.x)
                assert (fast.evaluations, fast.iterations, fast.message) == \
                       (ref.evaluations, ref.iterations, ref.message), stop
                assert fast.value == pytest.approx(ref.value, rel=1e-14, abs=1e-15)


BITWISE = textwrap.dedent("""
    import math, numpy as np
    from prrr_planner.core import jit
    from prrr_planner.core.optimize import fitness_compiled
    from prrr_planner.core.optimize import spso_compiled
    from prrr_planner.core.optimize.fitness import PathObjective
    from prrr_planner.tools.paths import circle
    from prrr_planner.core.kinematics.robot import Robot
    x = np.linspace(-1, 1, 100_001)
    assert (np.arccos(x) == np.array([math.acos(v) for v in x])).all(), "numpy still uses its own arccos"
    rng = np.random.default_rng(3)
    robot = Robot.from_yaml({yaml!r})
    for r in (1, 2, 3):
        rb = robot.with_redundancy(r)
        points = np.column_stack([rng.uniform(0.0, 1.2, 300), rng.uniform(0.0, 0.9, 300), rng.uniform(-.6, .6, 300)])
        box = rb.stroke_bounds()
        Q = rng.uniform(box[:, 0] - 0.05, box[:, 1] + 0.05, (40, r))
        for side in (0.0, 1.0, -1.0):
            a = PathObjective(rb, points, side=side).criterion(Q)
            b = fitness_compiled.CompiledObjective(rb, points, side=side).criterion(Q)
            assert np.array_equal(a.view(np.int64), b.view(np.int64)), (r, side)
        from prrr_planner.core.optimize.spso import spso
        pts = circle((0.55, 0.45), 0.15, 60)
        for early in (False, True):
            for side in (0.0, 1.0, -1.0):
                ref = spso(PathObjective(rb, pts, early=early, block_growth=1, side=side), box, bounded=early,
                           stagnation=8, max_evaluations=50_000, rng=np.random.default_rng(r))
                fast = spso_compiled.optimize_path(rb, pts, early=early, stagnation=8, max_evaluations=50_000,
                                             rng=np.random.default_rng(r), side=side)
                assert ref.value == fast.value and np.array_equal(ref.x, fast.x)
    print("bitwise")
""")


def test_criterion_is_bitwise_the_reference_when_numpy_uses_libm_arccos(robot):
    """With numpy's AVX-512 loops switched off, numpy's arccos is libm's and every value is bitwise equal."""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_SKX AVX512_ICL AVX512_SPR")
    out = subprocess.run([sys.executable, "-c", BITWISE.format(yaml=str(ROOT / "config" / "robot.yaml"))],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert out.returncode == 0 and "bitwise" in out.stdout, out.stdout + out.stderr


def test_kernel_steps_draw_numpys_stream():
    """Topology and move draw exactly what numpy's Generator draws, in the same order (state equal after)."""
    S, D = 9, 3
    rng_np, rng_nb = np.random.default_rng(11), np.random.default_rng(11)
    links = np.zeros((S, S), dtype=bool)
    spso_compiled._informant_links(rng_nb, links, S, 0.3)
    np.testing.assert_array_equal(links, spso.informant_links(rng_np, S, 0.3))
    g = np.empty(S, dtype=np.int64)
    pf = rng_np.normal(size=S)
    rng_nb.normal(size=S)
    spso_compiled._best_informants(links, pf, S, g)
    np.testing.assert_array_equal(g, spso.best_informants(links, pf))
    x, v, p = (rng_np.uniform(-1, 1, (S, D)) for _ in range(3))
    for _ in range(3):
        rng_nb.uniform(-1, 1, (S, D))
    xn, vn = spso.move(x, v, p, g, rng_np)
    xk, vk = x.copy(), v.copy()
    spso_compiled._move(rng_nb, xk, vk, p, g, S, np.array([spso.W, spso.C]), np.empty((S, D)), np.empty(S), np.empty(D))
    np.testing.assert_array_equal(xk, xn)
    np.testing.assert_array_equal(vk, vn)
    lo, hi = np.full(D, -0.5), np.full(D, 0.5)
    xc, vc = spso.confine(xn, vn, lo, hi)
    spso_compiled._confine(xk, vk, lo, hi, S)
    np.testing.assert_array_equal(xk, xc)
    np.testing.assert_array_equal(vk, vc)
    assert rng_np.bit_generator.state == rng_nb.bit_generator.state
    assert rng_np.random() == rng_nb.random()


def test_stable_order_of_the_early_fitness_handles_ties():
    rng = np.random.default_rng(5)
    order = np.arange(50)
    for _ in range(20):
        score = rng.integers(0, 6, 50).astype(float)          # many ties
        fitness_compiled._sort_order(order, score)
        np.testing.assert_array_equal(order, np.argsort(score, kind="stable"))


def test_compiled_greedy_cover_equals_numpy_and_plain(rng):
    for case in range(200):
        n_sets, n_elements = int(rng.integers(0, 40)), int(rng.integers(1, 60))
        inc = rng.random((n_sets, n_elements)) < rng.uniform(0.02, 0.5)
        priority = rng.integers(0, 5, n_sets) if case % 2 else None
        a = greedy_cover(inc, priority=priority, compiled=False)
        b = greedy_cover(inc, priority=priority, compiled=True)
        c = greedy_cover(np.asfortranarray(inc), priority=priority, compiled=True)
        plain = greedy_cover_plain(inc, priority=priority)
        for other in (b, c, plain):
            np.testing.assert_array_equal(other.chosen, a.chosen)
            np.testing.assert_array_equal(other.covered_by, a.covered_by)
    with pytest.raises(ValueError, match="non-negative"):
        greedy_cover(np.eye(3, dtype=bool), priority=np.array([0, -1, 0]), compiled=True)


def test_warm_up_compiles_the_signatures_real_plans_use(planners):
    RedundancyPlanner.warm_up()
    kernels = {"_spso_kernel": spso_compiled._spso_kernel, "greedy_kernel": cover.greedy_kernel,
               "criterion_matrix": fitness_compiled.criterion_matrix,
               "inverse_kinematics_rows": kinematics_compiled.inverse_kinematics_rows,
               "singularity_side": kinematics_compiled.singularity_side}
    before = {k: len(f.signatures) for k, f in kernels.items()}
    assert all(n >= 1 for n in before.values())
    start = RobotState.at_rest(planners[3].robot)
    for variant in VARIANTS:
        for state in (None, start):              # with a start, the plan also takes the robot's side
            assert planners[3].with_settings(variant=variant).plan(circle((0.6, 0.45), 0.1, 60), state).success
    after = {k: len(f.signatures) for k, f in kernels.items()}
    assert after == before                    # nothing compiled again after warm_up


def test_cache_directory_preference(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "ros"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert jit.cache_candidates() == [tmp_path / "ros" / "numba_cache", tmp_path / "xdg" / "prrr_planner" / "numba",
                                      tmp_path / "home" / ".cache" / "prrr_planner" / "numba"]
    monkeypatch.delenv("ROS_HOME")
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert jit.cache_candidates() == [tmp_path / "home" / ".cache" / "prrr_planner" / "numba"]


def test_cache_key_follows_the_contents_of_every_core_source(tmp_path):
    """A change in a file that kernels of other files call into must move the whole cache (numba checks its own)."""
    core = ROOT / "prrr_planner" / "core"
    copy = tmp_path / "core"
    shutil.copytree(core, copy, ignore=shutil.ignore_patterns("__pycache__"))
    key = jit.sources_key(copy)
    assert key == jit.sources_key(core) and jit.KERNEL_CACHE_DIR.endswith(f"core-{key}")
    callee = copy / "execution" / "timing_compiled.py"
    os.utime(callee, (1, 1))                              # a new time stamp alone (a reinstall) keeps the key
    assert jit.sources_key(copy) == key
    callee.write_text(callee.read_text().replace("need * slow", "need * slow * 1.0"))
    assert jit.sources_key(copy) != key


# -- installed read-only, fallback without numba (subprocesses: a fresh interpreter each) -------------
PLAN = textwrap.dedent("""
    import sys, warnings
    warnings.simplefilter("always")
    with warnings.catch_warnings(record=True) as caught:
        from prrr_planner.core import jit
        from prrr_planner.core.optimize import spso_compiled
        from prrr_planner.tools.paths import circle
        from prrr_planner.core.planner import RedundancyPlanner
        from prrr_planner.resources import default_map, default_robot_yaml
        seconds = RedundancyPlanner.warm_up()
        planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(3), time_budget=None)
        plans = [planner.with_settings(variant=v).plan(circle((0.6, 0.45), 0.15, 100)) for v in ("c/m", "u/s")]
    assert all(p.success for p in plans), [p.message for p in plans]
    print("file", spso_compiled.__file__)
    print("cache_dir", jit.CACHE_DIR, "caching", jit.caching(), "available", jit.available())
    print("hits", sum(spso_compiled._spso_kernel.stats.cache_hits.values()) if jit.available() else 0)
    print("warnings", len([w for w in caught if issubclass(w.category, jit.KernelWarning)]))
    print("q_r", plans[0].q_r.tolist(), plans[0].evaluations)
""")


def _run(code: str, env: dict, cwd: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=cwd,
                         timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    return {line.split(" ", 1)[0]: line.split(" ", 1)[1] for line in out.stdout.splitlines() if " " in line}


def _read_only_install(tmp_path: Path) -> tuple[Path, dict]:
    """A copy of the package made read-only, and an environment that imports it with no cache set.

    Permissions do not stop root (CI containers), so every package directory also gets a regular
    file named ``__pycache__``: numba's in-tree cache cannot be created there by anyone.
    """
    site = tmp_path / "site"
    shutil.copytree(ROOT / "prrr_planner", site / "prrr_planner",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
    shutil.copytree(ROOT / "config", site / "config")         # resources.py finds it next to the package
    for package in [site / "prrr_planner", *(p.parent for p in (site / "prrr_planner").rglob("__init__.py"))]:
        (package / "__pycache__").write_text("not a directory\n")
    for path in [site, *site.rglob("*")]:
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "ROS_HOME", "XDG_CACHE_HOME", "PYTHONPATH")}
    env["PYTHONPATH"] = str(site)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return site, env


def _make_writable(root: Path) -> None:
    for path in [root, *root.rglob("*")]:
        path.chmod(path.stat().st_mode | stat.S_IWUSR)


@pytest.mark.slow
def test_read_only_install_with_unwritable_home_plans_without_cache(tmp_path):
    """Nothing writable anywhere (HOME lies under a regular file, so not even root can create it)."""
    site, env = _read_only_install(tmp_path)
    (tmp_path / "blocker").write_text("")
    env["HOME"] = str(tmp_path / "blocker" / "home")
    try:
        got = _run(PLAN, env, tmp_path)
    finally:
        _make_writable(tmp_path)
    assert got["file"].startswith(str(site))
    assert got["cache_dir"] == "None caching False available True"
    assert got["warnings"] == "1"                        # one KernelWarning: no cache
    assert not any(tmp_path.rglob("*.nbi"))


@pytest.mark.slow
def test_read_only_install_compiles_once_per_user(tmp_path):
    """Read-only package, writable HOME: the kernels go to the per-user cache; a second process loads them."""
    site, env = _read_only_install(tmp_path)
    env["HOME"] = str(tmp_path / "home")
    try:
        first = _run(PLAN, env, tmp_path)
        second = _run(PLAN, env, tmp_path)
    finally:
        _make_writable(tmp_path)
    expected = tmp_path / "home" / ".cache" / "prrr_planner" / "numba"
    assert first["cache_dir"] == f"{expected} caching True available True"
    assert any((expected / f"core-{jit.sources_key()}").rglob("spso_compiled._spso_kernel-*.nbi"))
    assert not any(site.rglob("*.nbi"))                  # nothing written into the installed package
    assert first["hits"] == "0" and int(second["hits"]) >= 1
    assert first["warnings"] == second["warnings"] == "0"
    assert first["q_r"] == second["q_r"]


FALLBACK = textwrap.dedent("""
    import sys, warnings
    sys.modules["numba"] = None                          # import numba now raises ImportError
    import numpy as np
    from prrr_planner.core import jit
    from prrr_planner.core.jit import KernelWarning
    from prrr_planner.tools.paths import circle
    from prrr_planner.core.planner import RedundancyPlanner
    from prrr_planner.resources import default_map, default_robot_yaml
    assert not jit.available() and RedundancyPlanner.warm_up() == 0.0
    planner = RedundancyPlanner.from_files(default_robot_yaml(), default_map(2), time_budget=None)
    path = circle((0.6, 0.45), 0.15, 100)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plans = [planner.with_settings(seed=s).plan(path) for s in (1, 2)]
    ref = planner.with_settings(seed=1, compiled=False).plan(path)
    assert all(p.success for p in plans)
    assert np.array_equal(plans[0].q_r, ref.q_r) and plans[0].evaluations == ref.evaluations
    ours = [w for w in caught if issubclass(w.category, KernelWarning)]
    assert len(ours) == 1 and "numba is not available" in str(ours[0].message), [str(w.message) for w in caught]
    print("fallback ok")
""")


def test_without_numba_the_planner_falls_back_to_numpy_with_one_warning():
    out = subprocess.run([sys.executable, "-c", FALLBACK], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0 and "fallback ok" in out.stdout, out.stdout + out.stderr


def test_no_budget_means_the_default_budget(robot):
    rb = robot.with_redundancy(1)
    res = spso_compiled.optimize_path(rb, circle((0.6, 0.45), 0.1, 10), early=True, rng=0)
    assert res.evaluations == 10_000 and res.message == "FE budget of 10000 reached"
    assert math.isfinite(res.value)
