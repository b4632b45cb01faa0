#!/usr/bin/env bash
# Bring up the real robot: motor_bridge and gyro_driver on the serial ports, the
# estimator and the controller, as separate processes. No launch files needed; uses
# the installed executables (found through AMENT_PREFIX_PATH).
#
#   bash scripts/bringup_robot.sh [--params FILE] [--calibration FILE | --no-calibration]
#                                 [--gyro-port DEV] [--motor-port DEV]
#                                 [--log-dir DIR] [--timeout S] [--no-controller]
#                                 [--single-process] [--namespace NAME] [--network local|lan]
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
#   --single-process   the robot's nodes in one process (navkf_robot): less CPU
#                      and memory, but one crash stops them all
#                      (the board's command timeout then stops the motors); default:
#                      separate processes, each node isolated (doc/tools.md)
#   --namespace NAME   every node in /NAME, frames NAME/odom, NAME/base_link, NAME/imu_link,
#                      TF on /tf; one bring-up per NAME and ROS_DOMAIN_ID (doc/multi_robot.md)
#   --network local|lan  DDS discovery on this computer only (LOCALHOST) or the LAN
#                      (SUBNET, so RViz on a laptop sees the robot; default: the
#                      ROS_AUTOMATIC_DISCOVERY_RANGE if set, else lan)
#
# Then click "2D Goal Pose" in RViz (fixed frame odom), or: send_goal 1.0 0.0 0 --wait
# The work is navkf_ros.tools.bringup's (doc/tools.md#bring-up-scripts).
set -u
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
case "${1:-}" in
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
esac
exec python3 -m navkf_ros.tools.bringup robot --prog bringup_robot.sh \
    --default-params "$here/../params/robot.yaml" "$@"
