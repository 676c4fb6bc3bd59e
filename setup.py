"""ament_python package prrr_planner (also a plain pip-installable package)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "prrr_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", sorted(glob("config/*.yaml") + glob("config/*.rviz"))),
        (f"share/{package_name}/config/maps", glob("config/maps/*.npz")),
        (f"share/{package_name}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "PyYAML", "tqdm", "psutil"],
    extras_require={
        "test": ["pytest", "hypothesis", "ruff"],
        "figures": ["matplotlib"],
        "bench": ["pyswarms", "matplotlib"],
    },
    zip_safe=True,
    maintainer="prrr_planner developers",
    maintainer_email="prrr-planner@example.com",
    description="Online planning of the redundant actuators of the 3(P)RRR parallel robot.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            # One name per tool. setup.cfg installs them into lib/prrr_planner, where `ros2 run prrr_planner
            # <name>` finds them; a pip install puts the same names into the environment's bin/.
            "planner_node = prrr_planner.nodes.start:planner_node",
            "controller_node = prrr_planner.nodes.start:controller_node",
            "demo = prrr_planner.tools.demo:main",
            "build_map = prrr_planner.tools.build_map:main",
            "plot_map = prrr_planner.tools.plot_map:main",
            "bench = prrr_planner.tools.bench:main",
            "bench_latency = prrr_planner.tools.bench_latency:main",
            "bench_motion_moving = prrr_planner.tools.bench_motion_moving:main",
            "bench_criterion = prrr_planner.tools.bench_criterion:main",
            "bench_messages = prrr_planner.tools.bench_messages:main",
            "bench_plan = prrr_planner.tools.bench_plan:main",
            "bench_reach = prrr_planner.tools.bench_reach:main",
            "soak = prrr_planner.tools.soak.cli:main",
        ],
    },
)
