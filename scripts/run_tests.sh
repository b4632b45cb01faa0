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
# everything in this one process).
set -euo pipefail

case "${1:-}" in
    -h|--help) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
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
exit "$rc"
