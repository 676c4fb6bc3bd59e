"""The core knows no ROS: it imports only numpy, scipy, PyYAML, numba (optional) and the standard library."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parent.parent / "prrr_planner" / "core"
ALLOWED = {"numpy", "scipy", "yaml", "numba"}
# numba is optional: only core/jit.py imports it, guarded, so the core imports without it.
NUMBA_IMPORTERS = {"jit.py"}


def test_importing_the_core_does_not_import_rclpy():
    modules = sorted(f"prrr_planner.core.{p.stem}" for p in CORE.glob("*.py") if p.stem != "__init__")
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
              "('rclpy', 'rcl_interfaces', 'ament_index_python', 'matplotlib'))\n"
            + "sys.exit('imported: ' + ', '.join(bad) if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    # The kinematics, the map, the optimizer, the planner and the motion are all among them.
    assert {"prrr_planner.core.robot", "prrr_planner.core.radius_map", "prrr_planner.core.spso",
            "prrr_planner.core.planner", "prrr_planner.core.motion"} <= set(modules)


def test_the_core_imports_and_plans_without_numba(tmp_path):
    """A machine without numba: an import hook hides it; the planner falls back to numpy with a warning."""
    code = ("import sys, warnings\n"
            "class Hide:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('numba', 'llvmlite'): raise ImportError('hidden: ' + name)\n"
            "sys.meta_path.insert(0, Hide())\n"
            "from prrr_planner.core.planner import RedundancyPlanner\n"
            "from prrr_planner.core.paths import circle\n"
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
    for path in CORE.glob("*.py"):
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
