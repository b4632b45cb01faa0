#!/usr/bin/env bash
# The demo: from nothing, bring up the fake hardware and all nodes, send the paper's
# second goal (10 m, 10 m, 45 deg), wait for arrival, print the final errors of the
# controller and of every estimator, and write a PNG of the trajectories.
#
#   bash scripts/demo.sh [--goal X Y YAW_DEG] [--plot FILE.png] [--timeout S]
#
# Sets up the environment like the test command (scripts/dev_env.sh). Runs on its own
# ROS_DOMAIN_ID (default 42) with discovery limited to this machine. Exits 0 only when
# the robot arrived. Logs go to /tmp/navkf_logs/demo-<time>/.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
goal=(10 10 45)
plot="$repo/demo_trajectories.png"
timeout=300
while [ "$#" -gt 0 ]; do
    case "$1" in
        -h|--help)
            awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
            exit 0 ;;
        --goal) goal=("${2:?}" "${3:?}" "${4:?}"); shift 4 ;;
        --plot) plot="${2:?--plot needs a file}"; shift 2 ;;
        --timeout) timeout="${2:?--timeout needs seconds}"; shift 2 ;;
        *) echo "demo.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

bash "$repo/scripts/dev_env.sh"
# shellcheck disable=SC1091
set +u; source "$repo/.ws/activate.sh"; set -u
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
logs="${TMPDIR:-/tmp}/navkf_logs/demo-$(date +%Y%m%d-%H%M%S)-$$"
mkdir -p "$logs"

bringup_pid=''
cleanup() {
    if [ -n "$bringup_pid" ] && kill -0 "$bringup_pid" 2>/dev/null; then
        # SIGTERM: a background job of a script ignores SIGINT.
        kill -TERM "$bringup_pid" 2>/dev/null || true
        wait "$bringup_pid" 2>/dev/null || true
    fi
}
trap cleanup EXIT
trap 'exit 130' INT TERM

echo "demo: bringing up the fake hardware and all nodes (logs in $logs)"
bash "$repo/scripts/bringup_fake.sh" --log-dir "$logs" >"$logs/bringup.log" 2>&1 &
bringup_pid=$!
for _ in $(seq 1 600); do
    if grep -q 'all nodes up' "$logs/bringup.log" 2>/dev/null; then
        break
    fi
    if ! kill -0 "$bringup_pid" 2>/dev/null; then
        cat "$logs/bringup.log" >&2
        echo "demo: the bring-up failed" >&2
        exit 1
    fi
    sleep 0.1
done
grep -q 'all nodes up' "$logs/bringup.log" || { cat "$logs/bringup.log" >&2; exit 1; }
echo "demo: all nodes up"
set +e
python3 -m navkf_ros.tools.demo --goal "${goal[@]}" --plot "$plot" --timeout "$timeout"
rc=$?
set -e
if ! kill -0 "$bringup_pid" 2>/dev/null; then
    echo "demo: the bring-up stopped during the run:" >&2
    cat "$logs/bringup.log" >&2
    rc=1
fi
exit "$rc"
