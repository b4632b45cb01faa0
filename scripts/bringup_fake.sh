#!/usr/bin/env bash
# Bring up the whole system on the fake hardware: the simulated robot on two
# pseudo-terminals, both drivers, the estimator and the controller, as separate
# processes talking over DDS. No launch files, no ros2 CLI needed.
#
#   bash scripts/bringup_fake.sh [--params FILE] [--calibration FILE | --no-calibration]
#                                [--log-dir DIR] [--timeout S] [--no-controller]
#                                [--single-process] [--namespace NAME] [--network local|lan]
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
#   --single-process the robot's nodes in one process (navkf_robot): less CPU
#                    and memory, but one crash stops them all
#                    (the board's command timeout then stops the motors); default:
#                    separate processes, each node isolated (doc/tools.md)
#   --namespace NAME every node in /NAME, frames NAME/odom, NAME/base_link, NAME/imu_link,
#                    TF on /tf, port links /tmp/navkf/NAME/*; one bring-up per NAME and
#                    ROS_DOMAIN_ID (doc/multi_robot.md)
#   --network local|lan  DDS discovery on this computer only (LOCALHOST) or the LAN (SUBNET)
#                    (default: ROS_AUTOMATIC_DISCOVERY_RANGE if set, else local)
#
# Needs the package built and sourced (source .ws/activate.sh, or install/setup.bash).
# Then send a goal from another shell: send_goal 2.0 1.0 45 --wait
# The work is navkf_ros.tools.bringup's (doc/tools.md#bring-up-scripts).
set -u
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
esac
exec python3 -m navkf_ros.tools.bringup fake --prog bringup_fake.sh \
    --default-params "$here/../params/fake_hardware.yaml" "$@"
