"""The core knows no ROS, and its floor plan holds.

The core imports only numpy, scipy, PyYAML, numba (optional, through ``core/jit.py``) and the standard
library. It is four wings and two facades: ``kinematics/`` at the bottom; ``maps/``, ``optimize/`` and
``execution/`` on top of it, none importing another; ``motion.py`` (plan to checked motion) and
``planner.py`` (which offers it as ``plan_motion``) on top of them all.
``jit.py`` (numba or not, the kernel cache) is the one base module every layer may use.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parent.parent / "prrr_planner" / "core"
ALLOWED = {"numpy", "scipy", "yaml", "numba"}
# numba is optional: only core/jit.py imports it, guarded, so the core imports without it.
NUMBA_IMPORTERS = {"jit.py"}
WINGS = ("kinematics", "maps", "optimize", "execution")
FACADES = ("planner", "motion")
# What each part of the core may import (besides itself and jit).
MAY_IMPORT = {"kinematics": set(), "maps": {"kinematics"}, "optimize": {"kinematics"},
              "execution": {"kinematics"}, "motion": set(WINGS), "planner": set(WINGS) | {"motion"}, "jit": set()}


def core_modules() -> list[Path]:
    return sorted(p for p in CORE.rglob("*.py") if p.name != "__init__.py")


def part_of(path: Path) -> str:
    """'kinematics', 'maps', 'optimize', 'execution', 'planner', 'motion' or 'jit'."""
    rel = path.relative_to(CORE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_parts(path: Path) -> set[str]:
    """The parts of the core that ``path`` imports (relative or absolute, at any depth of the module)."""
    package = path.relative_to(CORE).parent.parts           # () for core/x.py, ('maps',) for core/maps/x.py
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(package[: len(package) - (node.level - 1)]) if node.level - 1 <= len(package) else None
                if base is None:
                    continue
                module = base + (node.module.split(".") if node.module else [])
                targets = [module] if node.module else [module + [a.name] for a in node.names]
            elif node.module and node.module.startswith("prrr_planner.core"):
                module = node.module.split(".")[2:]
                targets = [module] if module else [[a.name] for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name.split(".")[2:] for a in node.names if a.name.startswith("prrr_planner.core.")]
        for t in targets:
            if t:
                out.add(t[0])
    return out


def test_the_core_is_four_wings_and_two_facades():
    parts = {part_of(p) for p in core_modules()}
    assert parts == set(WINGS) | set(FACADES) | {"jit"}, parts
    for wing in WINGS:
        assert (CORE / wing / "__init__.py").exists()


def test_no_wing_imports_a_sibling_and_no_arrow_runs_back_up():
    wrong = []
    for path in core_modules():
        me = part_of(path)
        for other in imported_parts(path) - {me, "jit"}:
            if other not in MAY_IMPORT[me]:
                wrong.append(f"{path.relative_to(CORE)} imports {other}")
    assert not wrong, wrong


def test_the_import_check_sees_relative_and_absolute_imports(tmp_path):
    """The checker above is not blind: it reads both forms of a sibling import."""
    fake = CORE / "maps" / "_probe_for_test.py"
    try:
        fake.write_text("from ..optimize import spso\nimport prrr_planner.core.execution.timeline\n")
        assert imported_parts(fake) == {"optimize", "execution"}
    finally:
        fake.unlink()


def test_importing_the_core_does_not_import_rclpy():
    modules = sorted("prrr_planner.core." + ".".join(p.relative_to(CORE).with_suffix("").parts)
                     for p in core_modules())
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
              "('rclpy', 'rcl_interfaces', 'ament_index_python', 'matplotlib'))\n"
            + "sys.exit('imported: ' + ', '.join(bad) if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    # The kinematics, the map, the optimizer, the planner and the motion are all among them.
    assert {"prrr_planner.core.kinematics.robot", "prrr_planner.core.maps.radius_map",
            "prrr_planner.core.optimize.spso", "prrr_planner.core.planner", "prrr_planner.core.motion"} <= set(modules)


def test_the_core_imports_and_plans_without_numba(tmp_path):
    """A machine without numba: an import hook hides it; the planner falls back to numpy with a warning."""
    code = ("import sys, warnings\n"
            "class Hide:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('numba', 'llvmlite'): raise ImportError('hidden: ' + name)\n"
            "sys.meta_path.insert(0, Hide())\n"
            "from prrr_planner.core.planner import RedundancyPlanner\n"
            "from prrr_planner.tools.paths import circle\n"
            "p = RedundancyPlanner.from_files('config/robot.yaml', 'config/maps/radius_map_r3.npz', time_budget=None)\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    plan = p.plan(circle((0.6, 0.45), 0.1, 40))\n"
            "print(plan.success, 'numba' in sys.modules, any('numpy' in str(x.message) for x in w))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=CORE.parent.parent)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "False", "True"], out.stdout


def test_core_sources_import_only_allowed_packages():
    stdlib = set(sys.stdlib_module_names)
    for path in core_modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                assert top in ALLOWED or top in stdlib or top == "__future__", f"{path.name} imports {name}"
                assert top != "numba" or path.name in NUMBA_IMPORTERS, f"{path.name} imports numba directly"
