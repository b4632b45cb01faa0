"""
send_goal: publish one goal pose on ``goal_pose`` and optionally wait for the outcome.

    send_goal X Y YAW_DEG [--frame odom] [--wait] [--timeout S] [--namespace NAME]

Publishes a geometry_msgs/PoseStamped (as RViz's "2D Goal Pose" does). With ``--wait``
it follows the controller's ``goal_status`` (action_msgs/GoalStatus) and exits 0 on
SUCCEEDED, 3 on ABORTED, 4 on CANCELED, 5 on timeout. On a robot with the ros2 CLI,
``ros2 topic pub --once /goal_pose geometry_msgs/msg/PoseStamped ...`` does the same
without the waiting. ``--namespace NAME`` (or ``--ros-args -r __ns:=/NAME``) talks to
the robot brought up with ``--namespace NAME``: ``/NAME/goal_pose``, the default frame
``NAME/odom``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import List, Optional

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from navkf_ros.nodes.messages import yaw_quaternion
from navkf_ros.tools.ros_client import run_client, with_namespace
import rclpy
from rclpy.node import Node

EXIT_SUCCEEDED = 0
EXIT_ABORTED = 3
EXIT_CANCELED = 4
EXIT_TIMEOUT = 5
EXIT_USAGE = 2

_STATUS_NAMES = {
    GoalStatus.STATUS_UNKNOWN: 'UNKNOWN', GoalStatus.STATUS_ACCEPTED: 'ACCEPTED',
    GoalStatus.STATUS_EXECUTING: 'EXECUTING', GoalStatus.STATUS_CANCELING: 'CANCELING',
    GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_CANCELED: 'CANCELED',
    GoalStatus.STATUS_ABORTED: 'ABORTED',
}


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='send_goal', description='Publish one goal pose on goal_pose.')
    parser.add_argument('x', type=float, help='goal x [m]')
    parser.add_argument('y', type=float, help='goal y [m]')
    parser.add_argument('yaw_deg', type=float, help='goal heading [deg], CCW positive')
    parser.add_argument('--frame', default=None,
                        help='frame of the goal (default odom, NAME/odom with --namespace)')
    parser.add_argument('--namespace', default='',
                        help="the robot's namespace (its bring-up's --namespace)")
    parser.add_argument('--topic', default='goal_pose', help='goal topic (default goal_pose)')
    parser.add_argument('--status-topic', default='quadratic_controller/goal_status',
                        help='controller status topic (default quadratic_controller/'
                             'goal_status)')
    parser.add_argument('--wait', action='store_true',
                        help='wait for SUCCEEDED (exit 0), ABORTED or CANCELED')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='give up waiting after this many seconds (default 600)')
    parser.add_argument('--connect-timeout', type=float, default=10.0,
                        help='wait this long for the controller to subscribe (default 10)')
    return parser


def goal_message(x: float, y: float, yaw_deg: float, frame: str) -> PoseStamped:
    """Build the PoseStamped for a planar goal."""
    values = (x, y, yaw_deg)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'goal must be finite, got x={x}, y={y}, yaw_deg={yaw_deg}')
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x = x
    msg.pose.position.y = y
    msg.pose.orientation = yaw_quaternion(math.radians(yaw_deg))
    return msg


class _GoalSender(Node):
    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__('send_goal')
        self.args = args
        self.pub = self.create_publisher(PoseStamped, args.topic, 10)
        self.statuses: List[GoalStatus] = []
        self.status_sub = self.create_subscription(
            GoalStatus, args.status_topic, self.statuses.append, 10)


def _spin_until(node: Node, predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def goal_outcome(statuses: List[GoalStatus], sent_ns: int) -> Optional[int]:
    """
    Return the terminal status of the goal sent at ``sent_ns``, or None while it is open.

    The controller's first EXECUTING status stamped after the goal was sent names the
    goal's id; the outcome is the first terminal status with that id.
    """
    ours = None
    for status in list(statuses):
        stamp = status.goal_info.stamp
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if status.status == GoalStatus.STATUS_EXECUTING and stamp_ns >= sent_ns - 10**9:
            ours = bytes(status.goal_info.goal_id.uuid)
        elif ours is not None and bytes(status.goal_info.goal_id.uuid) == ours and \
                status.status in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED,
                                  GoalStatus.STATUS_CANCELED):
            return status.status
    return None


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``send_goal``."""
    argv = sys.argv[1:] if argv is None else argv
    if '--ros-args' in argv:
        ros_part = argv[argv.index('--ros-args'):]
        argv = argv[:argv.index('--ros-args')]
    else:
        ros_part = []
    args = build_parser().parse_args(argv)
    if args.frame is None:
        ns = args.namespace.strip('/')
        args.frame = f'{ns}/odom' if ns else 'odom'
    try:
        msg = goal_message(args.x, args.y, args.yaw_deg, args.frame)
    except ValueError as exc:
        print(f'send_goal: {exc}', file=sys.stderr)
        return EXIT_USAGE

    def send(node: _GoalSender) -> int:
        # With --wait also the status topic: a goal sent before it is matched can have
        # its EXECUTING status (naming the goal) published unseen (slow discovery).
        if not _spin_until(node, lambda: node.pub.get_subscription_count() > 0 and (
                not args.wait or node.status_sub.get_publisher_count() > 0),
                args.connect_timeout):
            print(f'send_goal: nobody subscribes to {args.topic} after '
                  f'{args.connect_timeout:.0f} s; publishing anyway', file=sys.stderr)
        sent_ns = node.get_clock().now().nanoseconds
        msg.header.stamp = node.get_clock().now().to_msg()
        node.pub.publish(msg)
        print(f'send_goal: goal ({args.x:.3f}, {args.y:.3f}, {args.yaw_deg:.1f} deg) in '
              f"'{args.frame}' sent on {node.pub.topic_name}", flush=True)
        if not args.wait:
            _spin_until(node, lambda: False, 0.3)  # let the message leave
            return EXIT_SUCCEEDED
        done = _spin_until(
            node, lambda: goal_outcome(node.statuses, sent_ns) is not None, args.timeout)
        if not done:
            print(f'send_goal: no outcome after {args.timeout:.0f} s', file=sys.stderr)
            return EXIT_TIMEOUT
        status = goal_outcome(node.statuses, sent_ns)
        print(f'send_goal: {_STATUS_NAMES.get(status, status)}', flush=True)
        return {GoalStatus.STATUS_SUCCEEDED: EXIT_SUCCEEDED,
                GoalStatus.STATUS_ABORTED: EXIT_ABORTED}.get(status, EXIT_CANCELED)

    return run_client(with_namespace(['send_goal'] + ros_part, args.namespace),
                      lambda: _GoalSender(args), send,
                      interrupted=EXIT_CANCELED)
