#!/usr/bin/env bash
# The test command: set up everything from nothing, build, and run the whole test suite.
#
#   bash scripts/run_tests.sh [pytest arguments...]
#
# Runs scripts/dev_env.sh (venv + colcon build), then pytest over test/ against the
# installed package, each ROS test isolated on its own ROS_DOMAIN_ID with discovery
# limited to localhost. Exits non-zero when any test fails or when no test ran.
# The test files are spread over NAVKF_TEST_WORKERS pytest-xdist workers (default 3;
# each file stays on one worker, the slowest files first: test/conftest.py; 0 runs
# everything in this one process). Then a second pass runs the node tests (marked
# process, not system) on rclpy's other executor (the nodes' default is the
# EventsExecutor, NAVKF_EXECUTOR in navkf_ros/nodes/runner.py; the other is the
# fallback where rclpy has none); NAVKF_TEST_OTHER_EXECUTOR=0 skips that pass.
set -euo pipefail

case "${1:-}" in
    -h|--help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
esac

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$repo/scripts/dev_env.sh"
# shellcheck disable=SC1091
set +u; source "$repo/.ws/activate.sh"; set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONDONTWRITEBYTECODE=1
cd "$repo"
workers="${NAVKF_TEST_WORKERS:-3}"
if ! [[ "$workers" =~ ^[0-9]+$ ]]; then
    echo "run_tests: NAVKF_TEST_WORKERS must be a whole number, got '$workers'" >&2
    exit 2
fi
parallel=()
if [ "$workers" -gt 0 ]; then
    parallel=(-n "$workers" --dist loadfile --no-loadscope-reorder)
fi
set +e
python -m pytest -p no:cacheprovider "${parallel[@]}" "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "run_tests: pytest collected no tests: that is a failure" >&2
    exit 1
fi
if [ "${NAVKF_TEST_OTHER_EXECUTOR:-1}" = "0" ]; then
    exit "$rc"
fi
# The executor the first pass ran on, and the other one where this rclpy has it.
other="$(python - <<'PY'
from navkf_ros.nodes.runner import EXECUTORS, executor_kind
first = executor_kind()
for kind in EXECUTORS:
    try:
        if kind != first and executor_kind({'NAVKF_EXECUTOR': kind}) == kind:
            print(kind)
    except ValueError:
        pass
PY
)"
if [ -z "$other" ]; then
    echo "run_tests: this rclpy has one executor only: no second pass" >&2
    exit "$rc"
fi
echo "run_tests: second pass: the node tests on NAVKF_EXECUTOR=$other" >&2
set +e
NAVKF_EXECUTOR="$other" python -m pytest -p no:cacheprovider "${parallel[@]}" \
    -m "process and not system" "$@"
rc2=$?
set -e
if [ "$rc2" -eq 5 ]; then   # the arguments selected no node test: nothing to repeat
    rc2=0
fi
if [ "$rc" -ne 0 ]; then
    exit "$rc"
fi
exit "$rc2"
