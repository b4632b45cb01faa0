#!/usr/bin/env bash
# Find flaky tests: run the selected tests N times and print the failures per test.
#
#   bash scripts/flake_check.sh [N] [pytest arguments...]
#   bash scripts/flake_check.sh 10 test/test_system.py test/test_bench_system.py
#   FLAKE_LOAD=2 bash scripts/flake_check.sh 5 -k latency    # with 2 busy loops running
#
# N defaults to 5; the pytest arguments default to the whole suite (test/). The package
# is built once with scripts/run_tests.sh's environment (dev_env.sh, localhost discovery),
# then pytest runs N times, each with its own --junitxml. FLAKE_LOAD=K starts K CPU busy
# loops for the duration (killed at the end, on Ctrl-C and on any error).
# FLAKE_SKIP_BUILD=1 uses the environment already active in this shell (no build).
# FLAKE_KEEP=DIR keeps each run's output and XML in DIR. Prints a table (test id,
# failures/N, first failure line); exits 0 when every run passed, 1 otherwise.
set -euo pipefail

usage() {
    sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'
}
case "${1:-}" in
    -h|--help) usage; exit 0 ;;
esac

runs=5
if [[ "${1:-}" =~ ^[0-9]+$ ]]; then
    runs="$1"
    shift
fi
if [ "$runs" -lt 1 ]; then
    echo "flake_check: N must be at least 1" >&2
    exit 2
fi
load="${FLAKE_LOAD:-0}"
if ! [[ "$load" =~ ^[0-9]+$ ]]; then
    echo "flake_check: FLAKE_LOAD must be a whole number, got '$load'" >&2
    exit 2
fi

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${FLAKE_KEEP:-}"
if [ -z "$out" ]; then
    out="$(mktemp -d "${TMPDIR:-/tmp}/flake_check.XXXXXX")"
    remove_out=1
else
    mkdir -p "$out"
    remove_out=0
fi

busy_pids=()
cleanup() {
    local pid
    for pid in "${busy_pids[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${busy_pids[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    busy_pids=()
    if [ "$remove_out" -eq 1 ]; then
        rm -rf "$out"
    fi
}
trap cleanup EXIT
trap 'echo "flake_check: interrupted" >&2; exit 130' INT TERM

if [ -z "${FLAKE_SKIP_BUILD:-}" ]; then
    # Build (and check that the selection collects) exactly as the test command does.
    if ! bash "$repo/scripts/run_tests.sh" --collect-only -q "$@" > "$out/build.log" 2>&1; then
        tail -n 20 "$out/build.log" >&2
        echo "flake_check: building or collecting failed (see above)" >&2
        exit 1
    fi
    # shellcheck disable=SC1091
    set +u; source "$repo/.ws/activate.sh"; set -u
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONDONTWRITEBYTECODE=1
cd "$repo"

for ((k = 0; k < load; k++)); do
    bash -c 'while :; do :; done' &
    busy_pids+=("$!")
done
if [ "$load" -gt 0 ]; then
    echo "flake_check: $load busy loop(s) running: pids ${busy_pids[*]}"
fi

failed_runs=0
for ((i = 1; i <= runs; i++)); do
    start=$(date +%s)
    set +e
    python -m pytest -p no:cacheprovider -q -rfE --junitxml="$out/run_$i.xml" "$@" \
        > "$out/run_$i.log" 2>&1
    rc=$?
    set -e
    summary="$(tail -n 1 "$out/run_$i.log")"
    echo "flake_check: run $i/$runs: exit $rc in $(( $(date +%s) - start )) s: $summary"
    if [ "$rc" -ne 0 ]; then
        failed_runs=$((failed_runs + 1))
    fi
done

python3 - "$out" "$runs" <<'PY'
"""Read run_<i>.xml and run_<i>.log and print the failures per test as a table."""
import os
import sys
import xml.etree.ElementTree as ET

out, runs = sys.argv[1], int(sys.argv[2])
failures = {}   # test id -> [count, first failure line]
broken = []     # runs without a readable report
for i in range(1, runs + 1):
    path = os.path.join(out, f'run_{i}.xml')
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        with open(os.path.join(out, f'run_{i}.log'), errors='replace') as f:
            lines = [ln.strip() for ln in f if ln.strip()]
        broken.append((i, lines[-1] if lines else 'no output'))
        continue
    for case in root.iter('testcase'):
        bad = [e for e in case if e.tag in ('failure', 'error')]
        if not bad:
            continue
        module = case.get('classname', '')
        parts = module.split('.')
        # classname is the module path, then the class (if any), dotted.
        for cut in range(len(parts), 0, -1):
            if os.path.isfile(os.path.join(*parts[:cut]) + '.py'):
                module = '/'.join(parts[:cut]) + '.py' + ''.join(
                    '::' + p for p in parts[cut:])
                break
        test_id = f"{module}::{case.get('name')}"
        text = bad[0].get('message') or bad[0].text or bad[0].tag
        first = next((ln.strip() for ln in text.splitlines() if ln.strip()), bad[0].tag)
        if bad[0].tag == 'error' and not first.startswith('error'):
            first = 'error: ' + first
        entry = failures.setdefault(test_id, [0, first[:120].replace('|', '/')])
        entry[0] += 1

print()
if not failures and not broken:
    print(f'flake_check: no test failed in {runs} run(s)')
    sys.exit(0)
print(f'| test | failures/{runs} | first failure |')
print('|---|---|---|')
for test_id, (count, first) in sorted(failures.items(), key=lambda kv: (-kv[1][0], kv[0])):
    print(f'| {test_id} | {count}/{runs} | {first} |')
for i, last in broken:
    print(f'| (run {i}: no report) | - | {last[:120]} |')
PY

if [ "$failed_runs" -gt 0 ]; then
    echo "flake_check: $failed_runs of $runs run(s) failed"
    exit 1
fi
echo "flake_check: all $runs run(s) passed"
