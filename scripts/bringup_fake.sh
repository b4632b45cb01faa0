#!/usr/bin/env bash
# Bring up the whole system on the fake hardware: the simulated robot on two
# pseudo-terminals, both drivers, the estimator and the controller, as separate
# processes talking over DDS. No launch files, no ros2 CLI needed.
#
#   bash scripts/bringup_fake.sh [--params FILE] [--calibration FILE | --no-calibration]
#                                [--log-dir DIR] [--timeout S] [--no-controller]
#
#   --params FILE    params file for every node (default: params/fake_hardware.yaml)
#   --calibration FILE  navkf_setup's overlay, given to the robot's nodes (not to
#                    fake_hardware: that is the world, whose truth the overlay must not
#                    move) after the params file (default: calibration.yaml in the
#                    current folder, if it exists; a FILE given that does not exist: exit 2)
#   --no-calibration no overlay, even if ./calibration.yaml exists
#   --log-dir DIR    where each node's log goes (default: /tmp/navkf_logs/<time>-<pid>)
#   --timeout S      how long each node may take to come up (default 30)
#   --no-controller  do not start quadratic_controller
#
# Needs the package built and sourced (source .ws/activate.sh, or install/setup.bash).
# Then send a goal from another shell: send_goal 2.0 1.0 45 --wait
set -u

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=scripts/bringup_lib.sh
. "$here/bringup_lib.sh"

params="$here/../params/fake_hardware.yaml"
timeout=30
controller=1
calibration=calibration.yaml
calibration_given=0
while [ "$#" -gt 0 ]; do
    case "$1" in
        -h|--help) navkf_usage "$0"; exit 0 ;;
        --params) params="${2:?--params needs a file}"; shift 2 ;;
        --calibration) calibration="${2:?--calibration needs a file}"; calibration_given=1; shift 2 ;;
        --no-calibration) calibration=''; calibration_given=0; shift ;;
        --log-dir) NAVKF_LOG_DIR="${2:?--log-dir needs a folder}"; shift 2 ;;
        --timeout) timeout="${2:?--timeout needs seconds}"; shift 2 ;;
        --no-controller) controller=0; shift ;;
        *) echo "bringup_fake.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
[ -f "$params" ] || { echo "bringup_fake.sh: params file '$params' not found" >&2; exit 2; }
params="$(cd "$(dirname "$params")" && pwd)/$(basename "$params")"
navkf_calibration bringup_fake.sh "$calibration" "$calibration_given"

navkf_setup
navkf_log "params: $params"
navkf_check_ports "$params" fake_hardware.gyro_port fake_hardware.motor_port \
    gyro_driver.port motor_bridge.port
navkf_start fake_hardware fake_hardware "$params"
navkf_wait_up fake_hardware "$timeout" ground_truth/odom
navkf_start_robot_nodes "$params" "$timeout" "$controller"
navkf_watch
