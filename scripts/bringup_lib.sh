#!/usr/bin/env bash
# Shared body of the bring-up scripts (sourced by bringup_fake.sh and bringup_robot.sh).
#
# Starts the nodes one after another, each with the params file, waits until each one's
# topics have a publisher, writes each node's output to <log dir>/<node>.log, and then
# watches them: Ctrl-C / SIGTERM stops everything (exit 0); a node that dies stops the
# rest and the script exits 1 naming it. A second copy on the same ROS_DOMAIN_ID is
# refused (a lock file in ${TMPDIR:-/tmp} held with flock, so the kernel drops it when
# the holder dies). Every node runs in a process group of its own (its PID is the group
# id) and is stopped by group; each also gets SIGTERM from the kernel when this script
# dies, even by SIGKILL (navkf_ros.tools.bringup_helper spawn). Before the nodes start,
# a serial port that another process holds is named with that process's PID and
# command line, and the script exits 1.

navkf_pids=()   # each node's PID, which is also its process group id
navkf_spawned=()   # every process started (nodes and topic waiters), same convention
navkf_spawned_names=()   # ... and its name (a node's, or 'wait_topics')
navkf_names=()
navkf_stopping=0

navkf_log() { printf 'navkf bring-up: %s\n' "$*"; }
navkf_die() { printf 'navkf bring-up: ERROR: %s\n' "$*" >&2; navkf_stop_all; exit 1; }

# Set NAVKF_CMD to the command of a node: the installed executable found through
# AMENT_PREFIX_PATH (so the node itself is our child), else `ros2 run` where the CLI
# exists (its group is stopped as a whole).
navkf_command() {
    local exe="$1" prefix
    local -a prefixes
    IFS=':' read -r -a prefixes <<<"${AMENT_PREFIX_PATH:-}"
    for prefix in "${prefixes[@]}"; do
        if [ -x "$prefix/lib/navkf_ros/$exe" ]; then
            NAVKF_CMD=("$prefix/lib/navkf_ros/$exe")
            return 0
        fi
    done
    if command -v ros2 >/dev/null 2>&1; then
        NAVKF_CMD=(ros2 run navkf_ros "$exe")
        return 0
    fi
    return 1
}

# Sleep in a way a trapped signal interrupts at once: the `wait` builtin returns when a
# trapped signal arrives and the trap runs. (A signal that arrives while bash waits for a
# FOREGROUND child, e.g. `sleep`, that does not die of it, is taken as meant for the
# child, and an INT trap may then not run at all.)
navkf_sleep() {
    sleep "$1" &
    wait "$!" 2>/dev/null
}

# navkf_spawn new|append LOG NAME CMD...: run CMD in the background, its output to LOG, in a
# process group of its own, tied to this script's life; its PID (= its group id) is put
# in NAVKF_SPAWNED and in navkf_spawned (everything started, stopped with the nodes). The
# child makes its group itself (setsid, once python has started), so wait until it has:
# a stop signalled to the group before then would reach nobody. (The redirection is on
# the child only: a trap that runs meanwhile prints to the terminal, not to LOG.)
navkf_spawn() {
    local mode="$1" log="$2" name="$3"
    shift 3
    if [ "$mode" = append ]; then
        python3 -m navkf_ros.tools.bringup_helper spawn "$$" -- "$@" >>"$log" 2>&1 9>&- </dev/null &
    else
        python3 -m navkf_ros.tools.bringup_helper spawn "$$" -- "$@" >"$log" 2>&1 9>&- </dev/null &
    fi
    NAVKF_SPAWNED=$!
    navkf_spawned+=("$NAVKF_SPAWNED")
    navkf_spawned_names+=("$name")
    local tries=0
    while navkf_pgid "$NAVKF_SPAWNED" && [ "$NAVKF_PGID" != "$NAVKF_SPAWNED" ] \
            && [ "$tries" -lt 1500 ]; do
        navkf_sleep 0.02
        tries=$((tries + 1))
    done
}

# Drop PID from navkf_spawned.
navkf_forget() {
    local -a keep=() keep_names=()
    local i
    for i in "${!navkf_spawned[@]}"; do
        if [ "${navkf_spawned[$i]}" != "$1" ]; then
            keep+=("${navkf_spawned[$i]}")
            keep_names+=("${navkf_spawned_names[$i]}")
        fi
    done
    navkf_spawned=("${keep[@]}")
    navkf_spawned_names=("${keep_names[@]}")
}

# Set NAVKF_PGID to the process group id of PID; false when PID is gone. Builtins only.
navkf_pgid() {
    local stat
    NAVKF_PGID=''
    { read -r stat <"/proc/$1/stat"; } 2>/dev/null || return 1
    # shellcheck disable=SC2086
    set -- ${stat##*) }   # after the command name: state ppid pgrp ...
    NAVKF_PGID="$3"
    [ "$1" != Z ]
}

# Tell whether any process of the group PGID is left (or PGID itself, should it not lead
# its group yet).
navkf_group_alive() { kill -0 -- "-$1" 2>/dev/null || kill -0 "$1" 2>/dev/null; }

# navkf_signal_group SIGNAL PGID
navkf_signal_group() { kill "-$1" -- "-$2" 2>/dev/null || kill "-$1" "$2" 2>/dev/null || true; }

# Print a script's leading comment block (its --help).
navkf_usage() {
    awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$1"
}

# Take the lock of this ROS_DOMAIN_ID or exit 1 naming its holder. Atomic: flock on a
# file that stays open (fd 9) for the life of the script; the kernel releases it when
# the script dies however it dies. The file holds the holder's PID; a file whose PID is
# not running is the lock of a bring-up that was killed: it is taken over, with a
# message. After flock succeeds, the path must still be the file locked (a holder that
# exits removes it; a lock on the removed file would not count).
navkf_lock() {
    local lock="${TMPDIR:-/tmp}/navkf_bringup_domain${ROS_DOMAIN_ID:-0}.lock"
    local attempt other
    for attempt in 1 2 3 4 5; do
        exec 9<>"$lock" || { printf 'navkf bring-up: ERROR: cannot open the lock file %s\n' "$lock" >&2; exit 1; }
        if ! flock -n 9; then
            exec 9>&-
            # The holder writes its PID right after taking the lock: give it a moment.
            local tries=0
            other="$(head -n 1 "$lock" 2>/dev/null || true)"
            while { [ -z "$other" ] || ! kill -0 "$other" 2>/dev/null; } && [ "$tries" -lt 20 ]; do
                sleep 0.05
                tries=$((tries + 1))
                other="$(head -n 1 "$lock" 2>/dev/null || true)"
            done
            printf 'navkf bring-up: ERROR: another bring-up (pid %s: %s) runs on ROS_DOMAIN_ID=%s; stop it first (lock %s)\n' \
                "${other:-?}" "$(tr '\0' ' ' <"/proc/${other:-0}/cmdline" 2>/dev/null || echo 'starting')" \
                "${ROS_DOMAIN_ID:-0}" "$lock" >&2
            exit 1
        fi
        if [ "$lock" -ef "/proc/$$/fd/9" ]; then
            other="$(head -n 1 "$lock" 2>/dev/null || true)"
            if [ -n "$other" ] && [ "$other" != "$$" ]; then
                navkf_log "taking over the stale lock $lock of bring-up pid $other (not running; it was killed)"
            fi
            printf '%s\n' "$$" >"$lock"
            NAVKF_LOCK="$lock"
            return 0
        fi
        exec 9>&-   # locked a file that was removed meanwhile: try again
    done
    printf 'navkf bring-up: ERROR: could not take the lock %s\n' "$lock" >&2
    exit 1
}

navkf_unlock() {
    if [ -n "${NAVKF_LOCK:-}" ] && [ "$NAVKF_LOCK" -ef "/proc/$$/fd/9" ]; then
        rm -f "$NAVKF_LOCK"
        exec 9>&-
    fi
    NAVKF_LOCK=''
}

# navkf_check_ports PARAMS_FILE NODE.PARAM...: exit 1 naming every process that holds one
# of these ports open (a node left behind would make the new one fail to open it).
navkf_check_ports() {
    python3 -m navkf_ros.tools.bringup_helper ports "$@" || navkf_die "a port is in use (see above)"
}

# navkf_start NAME EXECUTABLE PARAMS_FILE [extra ros args...]
navkf_start() {
    local name="$1" exe="$2" params="$3"
    shift 3
    navkf_command "$exe" || navkf_die "executable '$exe' not found (source the workspace's install/setup.bash)"
    local log="$NAVKF_LOG_DIR/$name.log"
    navkf_spawn new "$log" "$name" "${NAVKF_CMD[@]}" --ros-args --params-file "$params" "$@"
    navkf_pids+=("$NAVKF_SPAWNED")
    navkf_names+=("$name")
    navkf_log "started $name (pid $NAVKF_SPAWNED, process group $NAVKF_SPAWNED), log: $log"
}

# navkf_wait_up NAME TIMEOUT TOPIC...: wait for the node's topics, fail if it died.
navkf_wait_up() {
    local name="$1" timeout="$2"
    shift 2
    local idx=$((${#navkf_pids[@]} - 1))
    local pid="${navkf_pids[$idx]}"
    navkf_spawn append "$NAVKF_LOG_DIR/bringup_wait.log" wait_topics \
        python3 -m navkf_ros.tools.wait_topics --timeout "$timeout" "$@"
    local waiter=$NAVKF_SPAWNED
    while kill -0 "$waiter" 2>/dev/null; do
        if ! kill -0 "$pid" 2>/dev/null; then
            navkf_signal_group TERM "$waiter"
            wait "$pid" 2>/dev/null
            local code=$?
            navkf_tail "$name"
            navkf_die "node $name died at start (exit code $code); see $NAVKF_LOG_DIR/$name.log"
        fi
        navkf_sleep 0.2
    done
    local code=0
    wait "$waiter" || code=$?
    navkf_forget "$waiter"   # ended: its PID may be reused, never signal it again
    if [ "$code" -ne 0 ]; then
        navkf_tail "$name"
        navkf_die "node $name did not come up within ${timeout}s (no publisher on $*)"
    fi
    navkf_log "$name is up ($*)"
}

# navkf_calibration SCRIPT FILE EXPLICIT: set NAVKF_CALIBRATION to the calibration overlay
# the robot nodes get after the params file (navkf_setup's calibration.yaml), as an
# absolute path, or to '' for none. FILE '' is --no-calibration. A missing file is fine
# when it is the default (EXPLICIT 0: a robot not calibrated yet), an error (exit 2)
# when it was given; so is a file that is not a ROS 2 params file.
navkf_calibration() {
    local script="$1" file="$2" explicit="$3"
    NAVKF_CALIBRATION=''
    [ -n "$file" ] || return 0
    if [ ! -e "$file" ]; then
        if [ "$explicit" -eq 1 ]; then
            echo "$script: calibration overlay '$file' not found" >&2
            exit 2
        fi
        return 0
    fi
    python3 -c 'import sys
from navkf_ros.core.calibration.overlay import load_params_file, OverlayError
try:
    load_params_file(sys.argv[1])
except OverlayError as exc:
    sys.exit(f"{sys.argv[2]}: bad calibration overlay: {exc}")' "$file" "$script" || exit 2
    NAVKF_CALIBRATION="$(cd "$(dirname "$file")" && pwd)/$(basename "$file")"
}

# navkf_start_robot_nodes PARAMS TIMEOUT WITH_CONTROLLER: the drivers, the estimator and
# (when WITH_CONTROLLER is 1) the controller, each waited for before the next; each
# gets the calibration overlay (NAVKF_CALIBRATION) after PARAMS when there is one.
navkf_start_robot_nodes() {
    local params="$1" timeout="$2" controller="$3"
    local -a overlay=()
    if [ -n "${NAVKF_CALIBRATION:-}" ]; then
        overlay=(--params-file "$NAVKF_CALIBRATION")
        navkf_log "calibration overlay: $NAVKF_CALIBRATION (after $params)"
    else
        navkf_log "no calibration overlay"
    fi
    navkf_start gyro_driver gyro_driver "$params" "${overlay[@]}"
    navkf_wait_up gyro_driver "$timeout" imu/data
    navkf_start motor_bridge motor_bridge "$params" "${overlay[@]}"
    navkf_wait_up motor_bridge "$timeout" joint_states
    navkf_start ekf_node ekf_node "$params" "${overlay[@]}"
    navkf_wait_up ekf_node "$timeout" odom
    if [ "$controller" -eq 1 ]; then
        navkf_start quadratic_controller quadratic_controller "$params" "${overlay[@]}"
        navkf_wait_up quadratic_controller "$timeout" wheel_commands
    fi
}

navkf_tail() {
    local log="$NAVKF_LOG_DIR/$1.log"
    [ -f "$log" ] && tail -n 5 "$log" | sed "s/^/  [$1] /" >&2
    return 0
}

# Stop everything started, by process group, in reverse order (the controller first, the
# hardware last): SIGINT (what Ctrl-C sends), after 2 s SIGTERM, after 6 s SIGKILL. A
# topic waiter still running (the stop came during the start) gets SIGTERM at once.
navkf_stop_all() {
    [ "$navkf_stopping" -eq 1 ] && return 0
    navkf_stopping=1
    local i pid
    for ((i = ${#navkf_spawned[@]} - 1; i >= 0; i--)); do
        if [ "${navkf_spawned_names[$i]}" = wait_topics ]; then
            navkf_signal_group TERM "${navkf_spawned[$i]}"
        else
            navkf_signal_group INT "${navkf_spawned[$i]}"
        fi
    done
    local waited=0
    while [ "$waited" -lt 60 ]; do
        local alive=0
        for pid in "${navkf_spawned[@]}"; do
            navkf_group_alive "$pid" && alive=1
        done
        [ "$alive" -eq 0 ] && break
        if [ "$waited" -eq 20 ]; then
            for pid in "${navkf_spawned[@]}"; do
                navkf_signal_group TERM "$pid"
            done
        fi
        sleep 0.1
        waited=$((waited + 1))
    done
    for i in "${!navkf_spawned[@]}"; do
        pid="${navkf_spawned[$i]}"
        if navkf_group_alive "$pid"; then
            navkf_log "${navkf_spawned_names[$i]} did not stop in 6 s: killing its process group $pid"
            navkf_signal_group KILL "$pid"
        fi
    done
    wait 2>/dev/null || true
    navkf_unlock
}

navkf_on_signal() {
    navkf_log "stopping all nodes"
    navkf_stop_all
    exit 0
}

# Watch the running nodes until one dies (exit 1 naming it) or a signal stops us.
navkf_watch() {
    navkf_log "all nodes up; Ctrl-C stops them (logs in $NAVKF_LOG_DIR)"
    while true; do
        local i
        for i in "${!navkf_pids[@]}"; do
            if ! kill -0 "${navkf_pids[$i]}" 2>/dev/null; then
                wait "${navkf_pids[$i]}" 2>/dev/null
                local code=$?
                navkf_tail "${navkf_names[$i]}"
                navkf_die "node ${navkf_names[$i]} died (exit code $code); stopping the others"
            fi
        done
        navkf_sleep 0.5
    done
}

navkf_setup() {
    NAVKF_LOG_DIR="${NAVKF_LOG_DIR:-${TMPDIR:-/tmp}/navkf_logs/$(date +%Y%m%d-%H%M%S)-$$}"
    mkdir -p "$NAVKF_LOG_DIR"
    navkf_lock
    trap navkf_on_signal INT TERM
    trap navkf_unlock EXIT
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
}
