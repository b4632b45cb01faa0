"""
The "laptop" of test_two_hosts: a plain rclpy client with ROS 2's defaults.

    python3 two_host_client.py rate SECONDS          # odom rate only
    python3 two_host_client.py drive SECONDS X Y     # rate, TF, diagnostics, then a goal

No package code on the wire side: rclpy, nav_msgs, tf2_msgs, diagnostic_msgs, nav2_msgs'
NavigateToPose; the environment is whatever the caller gives (the test: the defaults,
shared memory on, its own /dev/shm). Prints one JSON line with what it saw and exits 0
when every check passed (1 otherwise).
"""

import json
import math
import sys
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.qos import qos_profile_sensor_data


def main(argv):
    """Run the client (see the module docstring)."""
    mode, seconds = argv[1], float(argv[2])
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from tf2_msgs.msg import TFMessage
    rclpy.init()
    node = rclpy.create_node('laptop_client')
    odom_times, truth, frames, diag_names = [], [], set(), set()
    node.create_subscription(Odometry, 'odom', lambda m: odom_times.append(time.monotonic()),
                             qos_profile_sensor_data)
    node.create_subscription(Odometry, 'ground_truth/odom', truth.append, 10)
    node.create_subscription(
        TFMessage, '/tf', lambda m: frames.update(
            (t.header.frame_id, t.child_frame_id) for t in m.transforms), 100)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diag_names.update(
        s.name for s in m.status), 10)
    out = {'mode': mode}

    def spin_for(duration, until=lambda: False):
        end = time.monotonic() + duration
        while time.monotonic() < end and not until():
            rclpy.spin_once(node, timeout_sec=0.05)
        return until()

    ok = spin_for(60.0, lambda: len(odom_times) >= 20)
    out['discovered'] = ok
    if ok:
        odom_times.clear()
        spin_for(seconds)
        span = odom_times[-1] - odom_times[0] if len(odom_times) > 1 else 0.0
        out['odom_rate_hz'] = (len(odom_times) - 1) / span if span > 0 else 0.0
    if mode == 'drive' and ok:
        from nav2_msgs.action import NavigateToPose
        x, y = float(argv[3]), float(argv[4])
        out['tf'] = sorted(f'{a}->{b}' for a, b in frames)
        out['diagnostics'] = sorted(diag_names)
        client = ActionClient(node, NavigateToPose, 'navigate_to_pose')
        ok = client.wait_for_server(timeout_sec=20.0)
        out['server'] = ok
        if ok:
            goal = NavigateToPose.Goal()
            goal.pose.header.frame_id = 'odom'
            goal.pose.pose.position.x, goal.pose.pose.position.y = x, y
            goal.pose.pose.orientation.w = 1.0
            sent = client.send_goal_async(goal)
            spin_for(10.0, sent.done)
            handle = sent.result() if sent.done() else None
            ok = handle is not None and handle.accepted
            if ok:
                result = handle.get_result_async()
                spin_for(90.0, result.done)
                out['status'] = result.result().status if result.done() else None
                ok = out['status'] == 4   # GoalStatus.STATUS_SUCCEEDED
                spin_for(0.5)
                if truth:
                    p = truth[-1].pose.pose.position
                    out['arrival_error_m'] = math.hypot(p.x - x, p.y - y)
        ok = ok and ('odom', 'base_link') in frames and bool(diag_names)
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv))
