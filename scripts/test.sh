#!/usr/bin/env bash
# Whole test suite, each test once: set up (first run only), then the ROS-native colcon flow (build, test,
# test-result) runs the tests that need an installed package or DDS (markers ros, linter, package), and
# pytest runs all the others, spread over the cores (pytest-xdist). Extra arguments go to that second pass.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
top=$(cd "$here/.." && pwd)
t_start=$SECONDS
bash "$here/setup.sh"
source "$here/env.sh"
cd "$top"
t_setup=$SECONDS
echo "[test] setup $((t_setup - t_start)) s"
# A distinct DDS domain per run, so parallel runs on one machine never hear each other.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 90) + 5 ))}"
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"

# The DDS tests run one after the other: they time the nodes' streams, which must not share the cores.
in_colcon="ros or linter or package"
echo "[test] ROS-native flow: colcon build / colcon test -m \"$in_colcon\" / colcon test-result"
touch "${PRRR_VENV:-$top/.venv}/COLCON_IGNORE"
rm -rf build/prrr_planner install/prrr_planner
# Compile the kernels into numba's per-user cache once (beside the build), so that the first DDS test does
# not start several nodes that each compile them at the same time. The nodes under colcon test import the
# source tree, like this process; a cold compile itself is tested by test_kernels (read-only installs).
python -c "from prrr_planner.core.planner import RedundancyPlanner as P; print(f'[test] kernels ready in {P.warm_up():.1f} s')" &
warm=$!
colcon --log-base log build --base-paths . --packages-select prrr_planner --event-handlers console_cohesion-
wait "$warm"
(
  set +u  # the generated setup scripts read unset variables
  source install/setup.bash
  set -u
  colcon --log-base log test --base-paths . --packages-select prrr_planner --return-code-on-test-failure \
    --event-handlers console_direct+ --pytest-args -m "$in_colcon" --durations=10
)
colcon --log-base log test-result --test-result-base build/prrr_planner --verbose
t_colcon=$SECONDS

echo "[test] times so far: setup $((t_setup - t_start)) s, colcon $((t_colcon - t_setup)) s"

# The rest is CPU-bound core code and its subprocesses: one worker per core, idle workers take over
# queued tests (a few take far longer than the others).
workers="${PRRR_TEST_WORKERS:-auto}"
echo "[test] the other tests: pytest -m \"not ($in_colcon)\" -n $workers"
python -m pytest -q -n "$workers" --dist worksteal -m "not ($in_colcon)" "$@"
