"""
The demo's client: send one goal to the running system, wait, and report the errors.

    python3 -m navkf_ros.tools.demo [--goal X Y YAW_DEG] [--plot FILE.png] [--timeout S]

Expects the fake-hardware system to be up (``scripts/demo.sh`` starts it). It records
``ground_truth/odom``, ``odom`` and every estimator's comparison topic ``odom/<mode>``,
waits until the gyro driver publishes and lets the robot stand ``--stand`` seconds (the
ekf learns the gyro bias while the wheels stand), publishes the goal on ``goal_pose``,
waits for the controller's SUCCEEDED, then prints a markdown table: the controller's
final error (ground truth against the goal) and each estimator's final error (its
estimate against ground truth). Exit code 0 only when the robot arrived: SUCCEEDED and,
by ground truth, within ``--arrival-tolerance`` of the goal (default 2 % of the distance
to it, at least 5 cm, as the paper's filter on its robot; the controller only knows the
estimated pose).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Dict, List, Optional, Tuple

from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from navkf_ros.core.kinematics import wrap_angle, yaw_from_quaternion
from navkf_ros.tools.ros_client import run_client
from navkf_ros.tools.send_goal import goal_message
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu

ESTIMATORS = ('encoder', 'gyro', 'gyrodometry', 'kf', 'ekf')

Sample = Tuple[float, float, float]  # x [m], y [m], yaw [rad]


def yaw_of(msg: Odometry) -> float:
    """Return the yaw of an Odometry message's orientation [rad]."""
    q = msg.pose.pose.orientation
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


def sample_of(msg: Odometry) -> Sample:
    """Return (x, y, yaw) of an Odometry message."""
    return msg.pose.pose.position.x, msg.pose.pose.position.y, yaw_of(msg)


def error_row(name: str, estimate: Sample, reference: Sample) -> str:
    """Format one table row: position error [cm] and heading error [deg]."""
    d_pos = math.hypot(estimate[0] - reference[0], estimate[1] - reference[1])
    d_yaw = wrap_angle(estimate[2] - reference[2])
    return f'| {name} | {100.0 * d_pos:.2f} | {math.degrees(abs(d_yaw)):.2f} |'


class DemoClient(Node):
    """Records the trajectories and the goal status."""

    def __init__(self, status_topic: str) -> None:
        super().__init__('navkf_demo')
        self.tracks: Dict[str, List[Sample]] = {'truth': []}
        self.create_subscription(Odometry, 'ground_truth/odom',
                                 lambda m: self.tracks['truth'].append(sample_of(m)), 50)
        self.create_subscription(Odometry, 'odom', self._recorder('odom'), 50)
        for mode in ESTIMATORS:
            self.create_subscription(Odometry, f'odom/{mode}', self._recorder(mode), 50)
        self.imu_messages = 0
        self.create_subscription(Imu, 'imu/data', self._count_imu, 50)
        self.statuses: List[GoalStatus] = []
        self.create_subscription(GoalStatus, status_topic, self.statuses.append, 10)
        self.goal_pub = self.create_publisher(type(goal_message(0, 0, 0, 'odom')),
                                              'goal_pose', 10)

    def _count_imu(self, _msg: Imu) -> None:
        self.imu_messages += 1

    def _recorder(self, name: str):
        track: List[Sample] = []
        self.tracks[name] = track
        return lambda m: track.append(sample_of(m))

    def terminal_status(self) -> Optional[int]:
        """Return SUCCEEDED/ABORTED/CANCELED once the controller reported it."""
        for status in self.statuses:
            if status.status in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED,
                                 GoalStatus.STATUS_CANCELED):
                return status.status
        return None


def plot(tracks: Dict[str, List[Sample]], goal: Sample, path: str) -> None:
    """Draw the true and estimated trajectories to a PNG file."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 7))
    for name, track in tracks.items():
        if not track:
            continue
        xs, ys = [s[0] for s in track], [s[1] for s in track]
        if name == 'truth':
            style = {'color': 'k', 'linewidth': 2.5, 'label': 'ground truth'}
        else:
            style = {'linewidth': 1.2, 'label': name}
        ax.plot(xs, ys, **style)
    ax.plot([goal[0]], [goal[1]], 'r*', markersize=14, label='goal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title('navkf_ros demo: true and estimated trajectories')
    ax.axis('equal')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the demo client."""
    parser = argparse.ArgumentParser(prog='navkf_demo', description=__doc__.strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--goal', nargs=3, type=float, default=[10.0, 10.0, 45.0],
                        metavar=('X', 'Y', 'YAW_DEG'),
                        help="goal pose (default: the paper's second goal 10 10 45)")
    parser.add_argument('--plot', default='', help='write the trajectories to this PNG')
    parser.add_argument('--timeout', type=float, default=300.0, help='seconds (default 300)')
    parser.add_argument('--status-topic', default='quadratic_controller/goal_status')
    parser.add_argument('--stand', type=float, default=5.0,
                        help='seconds the robot stands, gyro up, before the goal (default 5)')
    parser.add_argument('--arrival-tolerance', type=float, default=None,
                        help='ground-truth distance to the goal that counts as arrived '
                             '[m] (default 2 %% of the distance to the goal, at least '
                             "0.05 m: the paper's Kalman filter on its robot, 6.14 cm "
                             'after 3 m; encoders alone drift by about 12 %% here)')
    args = parser.parse_args(argv)
    goal = (args.goal[0], args.goal[1], math.radians(args.goal[2]))
    tolerance_m = args.arrival_tolerance
    if tolerance_m is None:
        tolerance_m = max(0.05, 0.02 * math.hypot(goal[0], goal[1]))

    def run(node: DemoClient) -> int:
        deadline = time.monotonic() + 30.0
        while (node.goal_pub.get_subscription_count() == 0 or not node.tracks['truth']
               or not node.tracks['odom'] or node.imu_messages == 0):
            if time.monotonic() > deadline:
                print('demo: the system is not up (no controller, ground truth, odom or '
                      'imu/data)', file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f'demo: the robot stands {args.stand:g} s (the ekf learns the gyro bias)',
              flush=True)
        stand_end = time.monotonic() + args.stand
        while time.monotonic() < stand_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        msg = goal_message(args.goal[0], args.goal[1], args.goal[2], 'odom')
        msg.header.stamp = node.get_clock().now().to_msg()
        node.goal_pub.publish(msg)
        print(f'demo: goal ({args.goal[0]:g} m, {args.goal[1]:g} m, {args.goal[2]:g} deg) '
              'sent; waiting for arrival', flush=True)
        started = time.monotonic()
        next_report = started + 10.0
        while node.terminal_status() is None:
            if time.monotonic() - started > args.timeout:
                print(f'demo: no arrival after {args.timeout:.0f} s', file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() > next_report and node.tracks['truth']:
                x, y, _ = node.tracks['truth'][-1]
                print(f'demo: t={time.monotonic() - started:5.1f} s  true position '
                      f'({x:6.2f}, {y:6.2f}) m', flush=True)
                next_report += 10.0
        # Let the last messages after the stop arrive.
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            rclpy.spin_once(node, timeout_sec=0.05)
        status = node.terminal_status()
        elapsed = time.monotonic() - started
        truth = node.tracks['truth'][-1]
        miss_m = math.hypot(truth[0] - goal[0], truth[1] - goal[1])
        arrived = status == GoalStatus.STATUS_SUCCEEDED and miss_m <= tolerance_m
        print()
        if status != GoalStatus.STATUS_SUCCEEDED:
            verdict = 'NOT reached'
        elif not arrived:
            verdict = (f'SUCCEEDED by the odometry, but NOT arrived: the ground truth is '
                       f'{100.0 * miss_m:.1f} cm from the goal (tolerance '
                       f'{100.0 * tolerance_m:.1f} cm)')
        else:
            verdict = (f'SUCCEEDED (ground truth {100.0 * miss_m:.1f} cm from the goal, '
                       f'tolerance {100.0 * tolerance_m:.1f} cm)')
        print(f'Goal ({args.goal[0]:g} m, {args.goal[1]:g} m, {args.goal[2]:g} deg), '
              f'{verdict} after {elapsed:.1f} s')
        print()
        print('| final error | position [cm] | heading [deg] |')
        print('|---|---|---|')
        print(error_row('controller (ground truth vs goal)', truth, goal))
        for name in ESTIMATORS + ('odom',):
            track = node.tracks.get(name) or []
            if track:
                label = 'odom (the ekf_node output)' if name == 'odom' else name
                print(error_row(f'estimator {label} vs ground truth', track[-1], truth))
        if args.plot:
            # 'odom' is the ekf_node's own output (its mode, ekf by default).
            tracks = {('odom (ekf_node)' if k == 'odom' else k): v
                      for k, v in node.tracks.items()}
            plot(tracks, goal, args.plot)
            print(f'\ndemo: trajectories written to {args.plot}')
        return 0 if arrived else 1

    return run_client(['navkf_demo'], lambda: DemoClient(args.status_topic), run)


if __name__ == '__main__':
    sys.exit(main())
