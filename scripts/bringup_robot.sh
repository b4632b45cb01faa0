#!/usr/bin/env bash
# Bring up the real robot: motor_bridge and gyro_driver on the serial ports, the
# estimator and the controller, as separate processes. No launch files needed; uses
# `ros2 run` where the ros2 CLI exists, else the installed executables.
#
#   bash scripts/bringup_robot.sh [--params FILE] [--calibration FILE | --no-calibration]
#                                 [--gyro-port DEV] [--motor-port DEV]
#                                 [--log-dir DIR] [--timeout S] [--no-controller]
#
#   --params FILE      params file for every node (default: params/robot.yaml)
#   --calibration FILE navkf_setup's overlay, given to every node after the params file
#                      (default: calibration.yaml in the current folder, where navkf_setup
#                      writes it, if it exists; a FILE given that does not exist: exit 2)
#   --no-calibration   no overlay, even if ./calibration.yaml exists
#   --gyro-port DEV    overrides gyro_driver's `port` from the params file
#   --motor-port DEV   overrides motor_bridge's `port` from the params file
#   --log-dir DIR      where each node's log goes (default: /tmp/navkf_logs/<time>-<pid>)
#   --timeout S        how long each node may take to come up (default 30)
#   --no-controller    do not start quadratic_controller
#
# Then click "2D Goal Pose" in RViz (fixed frame odom), or: send_goal 1.0 0.0 0 --wait
set -u

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=scripts/bringup_lib.sh
. "$here/bringup_lib.sh"

params="$here/../params/robot.yaml"
timeout=30
controller=1
calibration=calibration.yaml
calibration_given=0
gyro_port=''
motor_port=''
while [ "$#" -gt 0 ]; do
    case "$1" in
        -h|--help) navkf_usage "$0"; exit 0 ;;
        --params) params="${2:?--params needs a file}"; shift 2 ;;
        --calibration) calibration="${2:?--calibration needs a file}"; calibration_given=1; shift 2 ;;
        --no-calibration) calibration=''; calibration_given=0; shift ;;
        --gyro-port) gyro_port="${2:?--gyro-port needs a device}"; shift 2 ;;
        --motor-port) motor_port="${2:?--motor-port needs a device}"; shift 2 ;;
        --log-dir) NAVKF_LOG_DIR="${2:?--log-dir needs a folder}"; shift 2 ;;
        --timeout) timeout="${2:?--timeout needs seconds}"; shift 2 ;;
        --no-controller) controller=0; shift ;;
        *) echo "bringup_robot.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
[ -f "$params" ] || { echo "bringup_robot.sh: params file '$params' not found" >&2; exit 2; }
params="$(cd "$(dirname "$params")" && pwd)/$(basename "$params")"
navkf_calibration bringup_robot.sh "$calibration" "$calibration_given"

navkf_setup
if [ -n "$gyro_port" ] || [ -n "$motor_port" ]; then
    # A node's own section in the params file outranks a -p override, so the port
    # overrides go into a merged copy of the params file.
    merged="$NAVKF_LOG_DIR/params.yaml"
    NAVKF_GYRO_PORT="$gyro_port" NAVKF_MOTOR_PORT="$motor_port" python3 - "$params" "$merged" <<'PY' \
        || navkf_die "cannot write the merged params file $merged"
import os
import sys

from navkf_ros.tools.launcher import write_params

overrides = {}
if os.environ['NAVKF_GYRO_PORT']:
    overrides['gyro_driver'] = {'port': os.environ['NAVKF_GYRO_PORT']}
if os.environ['NAVKF_MOTOR_PORT']:
    overrides['motor_bridge'] = {'port': os.environ['NAVKF_MOTOR_PORT']}
write_params(sys.argv[1], sys.argv[2], overrides)
PY
    params="$merged"
fi
navkf_log "params: $params"
navkf_check_ports "$params" gyro_driver.port motor_bridge.port
navkf_start_robot_nodes "$params" "$timeout" "$controller"
navkf_watch
