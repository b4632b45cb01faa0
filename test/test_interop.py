"""
The nodes among the ROS 2 software a robot already runs (issue 12), over real DDS.

QoS (REP 2003): best-effort and reliable publishers reach the sensor-data subscriptions,
best-effort subscribers receive the drivers' and the filter's outputs. TF on ``/tf`` with
Jazzy's tf2_msgs (type hash checked), stamped cmd_vel, the stop on SIGINT/SIGTERM, and
every node under ``use_sim_time`` against a ``/clock`` publisher.
"""

import json
import math
import os
import signal
import threading
import time

from ament_index_python.packages import get_package_share_directory
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from harness import NodeProcess, ros_args, wait_until
from nav2_msgs.action import FollowPath, NavigateToPose
from nav_msgs.msg import Odometry, Path
from navkf_ros.core.params_file import write_with_overrides
from navkf_ros.installation import params_file
from navkf_ros.nodes.messages import planar_odometry
import pytest
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from test_quadratic_controller_node import KinematicRobot
from tf2_msgs.msg import TFMessage

pytestmark = [pytest.mark.slow(seconds=31), pytest.mark.process]

TF_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
NAV_HASH = 'RIHS01_a56dba8a3234a1215e610180dc703ae25bbf406dded8b54887891c9732857eab'
#: FollowPath as test/interfaces/nav2_msgs builds it: its fields (names, types, order) are
#: those of nav2_msgs 1.3 (Jazzy) as Nav2's own Jazzy interface pages list them; the hash
#: (RIHS01 hashes fields, not constants) is Jazzy's rosidl's of those fields. Pinned so
#: that an edit of the definition cannot pass unnoticed.
FOLLOW_HASH = 'RIHS01_9d95513552fb578cfb933d7e0160273911269cbdf4b348f1acb87d8a903b13cf'
EKF = {'wheel_radius': 0.05, 'wheel_separation': 0.3, 'left_wheel_joint': 'wl',
       'right_wheel_joint': 'wr', 'odom_frame': 'odom_t', 'base_frame': 'base_t',
       'diagnostics_period': 0.2}
CONTROLLER = {'wheel_radius': 0.05, 'wheel_separation': 0.3, 'control_rate': 20.0,
              'odom_timeout': 0.5, 'xy_goal_tolerance': 0.01}
T0 = 100.0


def qos(reliability, depth=50):
    """Return a volatile keep-last profile of the given reliability."""
    return QoSProfile(reliability=reliability, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


BEST_EFFORT = qos(ReliabilityPolicy.BEST_EFFORT)
RELIABLE = qos(ReliabilityPolicy.RELIABLE)


def stamp(t):
    """Turn seconds into a builtin_interfaces/Time."""
    sec = int(math.floor(t))
    return TimeMsg(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def seconds(t):
    """Turn a builtin_interfaces/Time into seconds."""
    return t.sec + 1e-9 * t.nanosec


def type_hash(package, relative):
    """Return the first type hash in an installed interface's JSON type description."""
    path = os.path.join(get_package_share_directory(package), relative)
    with open(path) as fh:
        return json.load(fh)['type_hashes'][0]['hash_string']


def test_interface_definitions_are_jazzys():
    """tf2_msgs and nav2_msgs, built or installed, have the Jazzy packages' type hashes."""
    assert type_hash('tf2_msgs', 'msg/TFMessage.json') == TF_HASH
    assert type_hash('nav2_msgs', 'action/NavigateToPose.json') == NAV_HASH
    assert type_hash('nav2_msgs', 'action/FollowPath.json') == FOLLOW_HASH


@pytest.mark.timeout(90)
@pytest.mark.parametrize('reliability', ['best_effort', 'reliable'])
def test_ekf_node_hears_either_publisher_and_broadcasts_tf(ros, domain_id, reliability):
    """Joint states from either kind of publisher give odom (best effort) and /tf at its stamps."""
    pub_qos = BEST_EFFORT if reliability == 'best_effort' else RELIABLE
    joints = ros.publisher(JointState, 'joint_states', pub_qos)
    odom = ros.subscribe(Odometry, 'odom', BEST_EFFORT)
    tf = ros.subscribe(TFMessage, '/tf', qos(ReliabilityPolicy.RELIABLE, 200))
    node = NodeProcess('ekf_node', ros_args(dict(EKF, mode='encoder', publish_tf=True)),
                       domain_id)
    try:
        assert ros.wait_for_subscribers(joints, 1, 20.0), node.output()
        assert wait_until(lambda: ros.node.count_publishers('/tf') > 0, 10.0)
        info = ros.node.get_publishers_info_by_topic('/tf')[0]
        assert str(info.topic_type_hash) == TF_HASH
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        for k in range(60):
            msg = JointState()
            msg.header.stamp = stamp(T0 + 0.02 * k)
            msg.name = ['wl', 'wr']
            msg.position = [0.1 * k, 0.12 * k]
            joints.publish(msg)
            time.sleep(0.01)
        assert odom.wait_for(lambda m: seconds(m.header.stamp) > T0 + 0.9, 10.0), \
            node.output()
        assert tf.wait_for(lambda m: seconds(m.transforms[0].header.stamp) > T0 + 0.9, 5.0)
        by_stamp = {seconds(m.transforms[0].header.stamp): m.transforms[0]
                    for m in tf.messages}
        matched = 0
        for o in odom.messages:
            t = by_stamp.get(seconds(o.header.stamp))
            if t is None:
                continue
            matched += 1
            assert t.header.frame_id == 'odom_t' and t.child_frame_id == 'base_t'
            assert t.transform.translation.x == pytest.approx(o.pose.pose.position.x)
            assert t.transform.translation.y == pytest.approx(o.pose.pose.position.y)
            assert t.transform.rotation.z == pytest.approx(o.pose.pose.orientation.z)
            assert t.transform.rotation.w == pytest.approx(o.pose.pose.orientation.w)
        assert matched >= 0.8 * len(odom.messages) and matched >= 20
        assert odom.last().pose.pose.position.x > 0.1
    finally:
        node.stop()


class OdomFeed:
    """Publish a fixed odometry at 50 Hz with the given QoS, from a thread."""

    def __init__(self, ros, profile):
        self._pub = ros.publisher(Odometry, 'odom', profile)
        self._clock = ros.node.get_clock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(0.02):
            self._pub.publish(planar_odometry(self._clock.now().to_msg(), 'odom',
                                              'base_link', 0.0, 0.0, 0.0, 0.0, 0.0))

    def close(self):
        """Stop publishing."""
        self._stop.set()
        self._thread.join(2.0)


def odom_goal(x, y):
    """Build a goal in odom."""
    msg = PoseStamped()
    msg.header.frame_id = 'odom'
    msg.pose.position.x = x
    msg.pose.position.y = y
    msg.pose.orientation.w = 1.0
    return msg


def moving(msg):
    """Tell whether a wheel command is clearly non-zero."""
    return abs(msg.data[0]) + abs(msg.data[1]) > 1.0


@pytest.mark.timeout(60)
@pytest.mark.parametrize('reliability', ['best_effort', 'reliable'])
def test_controller_hears_odom_from_either_publisher(ros, domain_id, reliability):
    """Odometry from a best-effort or a reliable publisher drives the controller."""
    feed = OdomFeed(ros, BEST_EFFORT if reliability == 'best_effort' else RELIABLE)
    wheels = ros.subscribe(Float64MultiArray, 'wheel_commands')
    goals = ros.publisher(PoseStamped, 'goal_pose')
    node = NodeProcess('quadratic_controller', ros_args(CONTROLLER), domain_id)
    try:
        assert ros.wait_for_subscribers(goals, 1, 20.0), node.output()
        goals.publish(odom_goal(1.0, 0.0))
        assert wheels.wait_for(moving, 10.0) is not None, node.output()
    finally:
        node.stop()
        feed.close()


@pytest.mark.timeout(60)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_controller_stamped_cmd_vel_and_stop_on_signal(ros, domain_id, sig):
    """Publish TwistStamped on cmd_vel; on SIGINT/SIGTERM a zero reaches both topics, exit 0."""
    feed = OdomFeed(ros, RELIABLE)
    wheels = ros.subscribe(Float64MultiArray, 'wheel_commands')
    cmd_vel = ros.subscribe(TwistStamped, 'cmd_vel')
    goals = ros.publisher(PoseStamped, 'goal_pose')
    node = NodeProcess('quadratic_controller', ros_args(dict(
        CONTROLLER, publish_cmd_vel=True, cmd_vel_stamped=True, base_frame='base_t')),
        domain_id)
    try:
        assert ros.wait_for_subscribers(goals, 1, 20.0), node.output()
        goals.publish(odom_goal(5.0, 0.0))
        assert wheels.wait_for(moving, 10.0) is not None, node.output()
        stamped = cmd_vel.wait_for(lambda m: m.twist.linear.x > 0.01, 5.0)
        assert stamped is not None and stamped.header.frame_id == 'base_t'
        assert seconds(stamped.header.stamp) > 0.0

        n_wheels, n_cmd = len(wheels), len(cmd_vel)
        node.send_signal(sig)
        assert node.wait(10.0) == 0, node.output()
        assert wait_until(lambda: len(wheels) > n_wheels, 2.0)
        assert list(wheels.last().data) == [0.0, 0.0]
        assert len(cmd_vel) > n_cmd and cmd_vel.last().twist.linear.x == 0.0
        assert cmd_vel.last().twist.angular.z == 0.0
    finally:
        node.stop()
        feed.close()


def diag_stamps(diag, prefix):
    """Return the stamps [s] of the /diagnostics arrays whose statuses start with ``prefix``."""
    return [seconds(a.header.stamp) for a in diag.messages
            if a.status and a.status[0].name.startswith(prefix)]


class ClockFeed:
    """Publish /clock from ``start_s`` on, advancing with the wall clock."""

    def __init__(self, ros, start_s):
        self._pub = ros.publisher(Clock, '/clock', 10)
        self._start = start_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        t0 = time.monotonic()
        while not self._stop.wait(0.01):
            self._pub.publish(Clock(clock=stamp(self._start + time.monotonic() - t0)))

    def close(self):
        """Stop publishing."""
        self._stop.set()
        self._thread.join(2.0)


@pytest.mark.timeout(120)
def test_every_node_under_sim_time(ros, domain_id, scratch):
    """
    use_sim_time: the drivers' I/O runs without /clock; all stamp with the ROS clock.

    The drivers on fake_hardware's ptys publish joint_states and imu/data (received by
    best-effort subscribers) before any /clock (stamped 0: the ROS clock has not
    started); with /clock at 1000 s every node stamps sim time. A namespaced ekf_node's
    diagnostics carry its full name and hardware_id 'none'.
    """
    gyro, motor = os.path.join(scratch, 'gyro'), os.path.join(scratch, 'motor')
    params = write_with_overrides(params_file(), os.path.join(scratch, 'params.yaml'), {
        'fake_hardware': {'gyro_port': gyro, 'motor_port': motor},
        'gyro_driver': {'port': gyro}, 'motor_bridge': {'port': motor}})
    joints = ros.subscribe(JointState, 'joint_states', BEST_EFFORT)
    imu = ros.subscribe(Imu, 'imu/data', BEST_EFFORT)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    sim = {'use_sim_time': True}
    procs = [NodeProcess('fake_hardware', ros_args(params_file=params), domain_id)]
    try:
        assert wait_until(lambda: os.path.exists(gyro) and os.path.exists(motor), 20.0), \
            procs[0].output()
        for name in ('gyro_driver', 'motor_bridge', 'quadratic_controller'):
            procs.append(NodeProcess(name, ros_args(sim, params_file=params), domain_id))
        procs.append(NodeProcess('ekf_node', ros_args(sim, params_file=params) +
                                 ['-r', '__ns:=/robot1'], domain_id))
        assert joints.wait_for_count(5, 30.0), procs[2].output()
        assert imu.wait_for_count(5, 30.0), procs[1].output()
        assert seconds(joints.last().header.stamp) < 1.0
        assert seconds(imu.last().header.stamp) < 1.0
        clock = ClockFeed(ros, 1000.0)
        try:
            assert joints.wait_for(lambda m: seconds(m.header.stamp) >= 1000.0, 10.0)
            assert imu.wait_for(lambda m: seconds(m.header.stamp) >= 1000.0, 10.0)
            names = ('gyro_driver:', 'motor_bridge:', 'quadratic_controller:',
                     'robot1/ekf_node:')
            assert wait_until(lambda: all(diag_stamps(diag, n) for n in names), 20.0), \
                [a.status[0].name for a in diag.messages if a.status]
            for n in names:
                assert all(1000.0 <= s < 1100.0 for s in diag_stamps(diag, n)), n
            ekf = [s for a in diag.messages for s in a.status
                   if s.name.startswith('robot1/ekf_node:')]
            ctl = [s for a in diag.messages for s in a.status
                   if s.name.startswith('quadratic_controller:')]
            assert {s.hardware_id for s in ekf + ctl} == {'none'}
        finally:
            clock.close()
    finally:
        for proc in reversed(procs):
            proc.stop()


class Navigator:
    """An rclpy ActionClient for NavigateToPose, used as nav2_simple_commander uses it."""

    def __init__(self, ros, name='navigate_to_pose'):
        self.ros = ros
        self.client = ActionClient(ros.node, NavigateToPose, name)
        self.feedback = []

    def send(self, x, y, frame='odom', timeout=10.0):
        """Send a goal; return its accepted goal handle (fail if not accepted in time)."""
        goal = NavigateToPose.Goal()
        goal.pose = odom_goal(x, y)
        goal.pose.header.frame_id = frame
        future = self.client.send_goal_async(goal, feedback_callback=self.feedback.append)
        assert wait_until(future.done, timeout), 'no answer to the goal request'
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle, timeout):
        """Wait for a goal's result; return (status, result)."""
        future = handle.get_result_async()
        assert wait_until(future.done, timeout), 'no result'
        return future.result().status, future.result().result


@pytest.mark.timeout(120)
def test_navigate_to_pose_action(ros, domain_id):
    """Succeed with feedback; cancel; pre-emption by a newer goal; a frame it cannot use."""
    from action_msgs.msg import GoalStatus
    robot = KinematicRobot(ros)
    nav = Navigator(ros)
    node = NodeProcess('quadratic_controller', ros_args(CONTROLLER), domain_id)
    try:
        assert nav.client.wait_for_server(timeout_sec=20.0), node.output()
        handle = nav.send(0.4, 0.1)
        status, result = nav.result(handle, 40.0)
        assert status == GoalStatus.STATUS_SUCCEEDED, (result, node.output())
        assert result.error_code == 0
        assert math.hypot(robot.pose.x - 0.4, robot.pose.y - 0.1) < 0.05
        mine = [f.feedback for f in nav.feedback if f.goal_id == handle.goal_id]
        assert len(mine) >= 3
        assert mine[0].distance_remaining > mine[-1].distance_remaining
        assert seconds(mine[-1].navigation_time) > seconds(mine[0].navigation_time)
        assert mine[-1].current_pose.header.frame_id == 'odom'
        assert mine[-1].current_pose.pose.position.x > 0.1
        assert seconds(mine[0].estimated_time_remaining) > 0.0

        first = nav.send(5.0, 0.0)
        assert wait_until(lambda: any(f.goal_id == first.goal_id for f in nav.feedback), 10.0)
        second = nav.send(-5.0, 0.0)
        status, result = nav.result(first, 10.0)
        assert status == GoalStatus.STATUS_ABORTED and 'preempted' in result.error_msg
        assert result.error_code != 0
        cancel = second.cancel_goal_async()
        assert wait_until(cancel.done, 10.0)
        status, result = nav.result(second, 10.0)
        assert status == GoalStatus.STATUS_CANCELED, (result, node.output())

        status, result = nav.result(nav.send(1.0, 0.0, frame='map'), 10.0)
        assert status == GoalStatus.STATUS_ABORTED
        assert result.error_code == 9002 and "'map'" in result.error_msg
    finally:
        node.stop()


def odom_path(points, frame='odom'):
    """Build a nav_msgs/Path through ``points`` [(x, y)] (the last pose facing +x)."""
    path = Path()
    path.header.frame_id = frame
    for x, y in points:
        pose = odom_goal(x, y)
        pose.header.frame_id = frame
        path.poses.append(pose)
    return path


class PathFollower(Navigator):
    """An rclpy ActionClient for FollowPath, as bt_navigator's FollowPath node uses it."""

    def __init__(self, ros, name='follow_path'):
        self.ros = ros
        self.client = ActionClient(ros.node, FollowPath, name)
        self.feedback = []

    def send_path(self, points, frame='odom', timeout=10.0, accepted=True):
        """Send a path; return its goal handle (asserting whether it was accepted)."""
        goal = FollowPath.Goal(path=odom_path(points, frame), controller_id='FollowPath',
                               goal_checker_id='general_goal_checker')
        future = self.client.send_goal_async(goal, feedback_callback=self.feedback.append)
        assert wait_until(future.done, timeout), 'no answer to the goal request'
        handle = future.result()
        assert handle.accepted == accepted
        return handle


@pytest.mark.timeout(120)
def test_follow_path_action(ros, domain_id):
    """FollowPath: succeed with feedback; pre-emption; cancel; rejected and bad-frame paths."""
    from action_msgs.msg import GoalStatus
    robot = KinematicRobot(ros)
    follower = PathFollower(ros)
    node = NodeProcess('quadratic_controller', ros_args(CONTROLLER), domain_id)
    try:
        assert follower.client.wait_for_server(timeout_sec=20.0), node.output()
        handle = follower.send_path([(0.2, 0.0), (0.4, 0.1), (0.5, 0.1)])
        status, result = follower.result(handle, 40.0)
        assert status == GoalStatus.STATUS_SUCCEEDED, (result, node.output())
        assert result.error_code == 0
        assert math.hypot(robot.pose.x - 0.5, robot.pose.y - 0.1) < 0.05
        mine = [f.feedback for f in follower.feedback if f.goal_id == handle.goal_id]
        assert len(mine) >= 3
        assert mine[0].distance_to_goal > mine[-1].distance_to_goal
        assert max(f.speed for f in mine) > 0.05

        first = follower.send_path([(5.0, 0.0)])
        assert wait_until(
            lambda: any(f.goal_id == first.goal_id for f in follower.feedback), 10.0)
        second = follower.send_path([(-5.0, 0.0)])
        status, result = follower.result(first, 10.0)
        assert status == GoalStatus.STATUS_ABORTED and 'preempted' in result.error_msg
        assert result.error_code == 100
        cancel = second.cancel_goal_async()
        assert wait_until(cancel.done, 10.0)
        status, result = follower.result(second, 10.0)
        assert status == GoalStatus.STATUS_CANCELED, (result, node.output())

        follower.send_path([], accepted=False)
        status, result = follower.result(follower.send_path([(1.0, 0.0)], frame='map'), 10.0)
        assert status == GoalStatus.STATUS_ABORTED
        assert result.error_code == 103 and "'map'" in result.error_msg
    finally:
        node.stop()


@pytest.mark.timeout(60)
def test_qos_overridden_from_the_params_file(ros, domain_id, scratch):
    """qos_overrides change a subscription's and a publisher's QoS; mismatched peers are named."""
    import yaml
    path = os.path.join(scratch, 'qos.yaml')
    with open(path, 'w') as fh:
        yaml.safe_dump({'ekf_node': {'ros__parameters': {'qos_overrides': {
            '/joint_states': {'subscription': {'reliability': 'reliable', 'depth': 7}},
            '/odom': {'publisher': {'reliability': 'best_effort'}}}}}}, fh)
    node = NodeProcess('ekf_node', ros_args(EKF, params_file=path), domain_id)
    try:
        # Endpoints are discovered one by one: wait for all three that are read below.
        assert wait_until(lambda: ros.node.get_subscriptions_info_by_topic('/joint_states')
                          and ros.node.get_publishers_info_by_topic('/odom')
                          and ros.node.get_subscriptions_info_by_topic('/imu/data'), 20.0), \
            node.output()
        sub = ros.node.get_subscriptions_info_by_topic('/joint_states')[0].qos_profile
        assert sub.reliability == ReliabilityPolicy.RELIABLE   # (depth is not discovered)
        pub = ros.node.get_publishers_info_by_topic('/odom')[0].qos_profile
        assert pub.reliability == ReliabilityPolicy.BEST_EFFORT
        imu = ros.node.get_subscriptions_info_by_topic('/imu/data')[0].qos_profile
        assert imu.reliability == ReliabilityPolicy.BEST_EFFORT   # not overridden

        # Peers the overridden endpoints cannot talk to are named in the node's log (its
        # QosWatch, not rclpy's event handlers: see navkf_ros/nodes/qos_watch.py).
        ros.publisher(JointState, 'joint_states', BEST_EFFORT)
        ros.subscribe(Odometry, 'odom', RELIABLE)
        assert wait_until(lambda: 'cannot be received' in node.output()
                          and 'cannot receive' in node.output(), 15.0), node.output()
        log = node.output()
        assert ("publisher of /navkf_test_probe on topic '/joint_states' cannot be received "
                'by this subscription (Best effort publisher and reliable subscription)') \
            in log, log
        assert ("subscription of /navkf_test_probe on topic '/odom' cannot receive from this "
                'publisher (Best effort publisher and reliable subscription)') in log, log
        assert 'New publisher discovered' not in log   # rclpy's handlers are not there
    finally:
        node.stop()
