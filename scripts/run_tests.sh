#!/usr/bin/env bash
# The test command: set up everything from nothing, build, and run the whole test suite.
#
#   bash scripts/run_tests.sh [pytest arguments...]
#
# Runs scripts/dev_env.sh (venv + colcon build), then pytest over test/ against the
# installed package, each ROS test isolated on its own ROS_DOMAIN_ID with discovery
# limited to localhost. Exits non-zero when any test fails or when no test ran.
set -euo pipefail

case "${1:-}" in
    -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
esac

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$repo/scripts/dev_env.sh"
# shellcheck disable=SC1091
set +u; source "$repo/.ws/activate.sh"; set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONDONTWRITEBYTECODE=1
cd "$repo"
set +e
python -m pytest -p no:cacheprovider "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "run_tests: pytest collected no tests: that is a failure" >&2
    exit 1
fi
exit "$rc"
