"""quadratic_controller as a process over real DDS, closing the loop on a kinematic robot."""

import math
import os
import threading
import time

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist
from harness import NodeProcess, ros_args, run_to_exit, wait_until
from nav_msgs.msg import Odometry, Path
from navkf_ros.core.kinematics import forward_kinematics, integrate_midpoint, Pose2D
from navkf_ros.nodes.messages import planar_odometry
from navkf_ros.nodes.quadratic_controller import SPECS
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
import yaml

pytestmark = [pytest.mark.slow(seconds=44), pytest.mark.process]

# Deliberately not the defaults, so that a node ignoring its parameters is caught.
RADIUS = 0.05
SEPARATION = 0.3
PARAMS = {
    'wheel_radius': RADIUS, 'wheel_separation': SEPARATION, 'control_rate': 20.0,
    'odom_timeout': 0.3, 'max_linear_speed': 0.5, 'max_linear_accel': 1.0,
    'max_angular_speed': 2.0, 'max_angular_accel': 4.0, 'xy_goal_tolerance': 0.01,
    'yaw_goal_tolerance': 0.01,
}
STATUS_QOS = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SLACK_S = 0.3   # DDS delivery and scheduling on a loaded machine
PARAMS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'params')


class KinematicRobot:
    """A unicycle that drives by the wheel_commands it gets and publishes odom at 50 Hz."""

    def __init__(self, ros, start=Pose2D(0.0, 0.0, 0.0)):
        self._lock = threading.Lock()
        self.pose = start
        self._wheels = (0.0, 0.0)
        self.publishing = True
        self.last_odom_time = None
        self.commands = ros.subscribe(Float64MultiArray, 'wheel_commands')
        ros.node.create_subscription(Float64MultiArray, 'wheel_commands', self._on_cmd, 10)
        self._pub = ros.node.create_publisher(Odometry, 'odom', 10)
        self._clock = ros.node.get_clock()
        self._last = time.monotonic()
        ros.node.create_timer(0.02, self._tick)

    def _on_cmd(self, msg):
        with self._lock:
            self._wheels = (msg.data[0], msg.data[1])

    def _tick(self):
        now = time.monotonic()
        with self._lock:
            dt = now - self._last
            self._last = now
            v, w = forward_kinematics(*self._wheels, RADIUS, SEPARATION)
            self.pose = integrate_midpoint(self.pose, v * dt, w * dt)
            pose = self.pose
            publishing = self.publishing
        if not publishing:
            return
        msg = planar_odometry(self._clock.now().to_msg(), 'odom', 'base_link', pose.x,
                              pose.y, pose.yaw, v, w)
        self._pub.publish(msg)
        with self._lock:
            self.last_odom_time = time.monotonic()

    def stop_odometry(self):
        """Stop publishing odom; return the time the last message went out."""
        with self._lock:
            self.publishing = False
        time.sleep(0.05)
        with self._lock:
            return self.last_odom_time

    def resume_odometry(self):
        """Publish odom again."""
        with self._lock:
            self.publishing = True


def goal_msg(x, y, yaw, frame='odom', qz=None, qw=None):
    """Build a PoseStamped goal."""
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x = x
    msg.pose.position.y = y
    msg.pose.orientation.z = math.sin(0.5 * yaw) if qz is None else qz
    msg.pose.orientation.w = math.cos(0.5 * yaw) if qw is None else qw
    return msg


class Rig:
    """The controller process, the robot stand-in and the probes."""

    def __init__(self, ros, domain_id, params=None):
        self.ros = ros
        self.robot = KinematicRobot(ros)
        self.status = ros.subscribe(GoalStatus, 'quadratic_controller/goal_status', STATUS_QOS)
        self.paths = ros.subscribe(Path, 'quadratic_controller/reference_path', STATUS_QOS)
        self.goal_pub = ros.publisher(PoseStamped, 'goal_pose')
        self.plan_pub = ros.publisher(Path, 'plan')
        self.proc = NodeProcess('quadratic_controller',
                                ros_args(dict(PARAMS, **(params or {}))), domain_id)
        assert ros.wait_for_subscribers(self.goal_pub, 1, 20.0), self.proc.output()

    def send(self, msg):
        """Publish a goal."""
        self.goal_pub.publish(msg)

    def executing(self, timeout=5.0):
        """Wait for an EXECUTING status; return its goal id bytes (None on timeout)."""
        got = self.status.wait_for(lambda s: s.status == GoalStatus.STATUS_EXECUTING,
                                   timeout)
        return bytes(got.goal_info.goal_id.uuid) if got is not None else None

    def outcome(self, goal_id, code, timeout):
        """Wait for status ``code`` of goal ``goal_id``."""
        return self.status.wait_for(
            lambda s: bytes(s.goal_info.goal_id.uuid) == goal_id and s.status == code,
            timeout)

    def moving(self, timeout=5.0):
        """Wait until a clearly non-zero wheel command arrives."""
        return self.robot.commands.wait_for(
            lambda m: abs(m.data[0]) + abs(m.data[1]) > 1.0, timeout) is not None

    def close(self):
        """Stop the controller process."""
        return self.proc.stop()


@pytest.fixture
def rig(ros, domain_id):
    """Give a controller with a robot stand-in, stopped after the test."""
    r = Rig(ros, domain_id)
    try:
        yield r
    finally:
        r.close()


@pytest.fixture
def rig_cmd_vel(ros, domain_id):
    """Give a rig whose controller also publishes cmd_vel."""
    r = Rig(ros, domain_id, {'publish_cmd_vel': True})
    try:
        yield r
    finally:
        r.close()


@pytest.mark.timeout(60)
def test_goal_is_reached_and_succeeded(ros, rig_cmd_vel):
    """A goal on goal_pose is driven to; SUCCEEDED with the goal's id, then wheels at zero."""
    rig = rig_cmd_vel
    cmd_vel = ros.subscribe(Twist, 'cmd_vel')
    goal = Pose2D(0.6, 0.3, math.radians(30.0))
    rig.send(goal_msg(*goal))
    goal_id = rig.executing()
    assert goal_id is not None and len(goal_id) == 16, rig.proc.output()
    assert rig.outcome(goal_id, GoalStatus.STATUS_SUCCEEDED, 30.0) is not None, \
        rig.proc.output()
    pose = rig.robot.pose
    assert math.hypot(pose.x - goal.x, pose.y - goal.y) < 0.02
    assert abs(pose.yaw - goal.yaw) < 0.02
    assert wait_until(lambda: list(rig.robot.commands.last().data) == [0.0, 0.0], 2.0)
    path = rig.paths.wait_for(lambda p: len(p.poses) > 2, 2.0)
    assert path is not None and path.header.frame_id == 'odom'
    end = path.poses[-1].pose.position
    assert (end.x, end.y) == pytest.approx((goal.x, goal.y))
    assert any(abs(m.linear.x) > 0.1 for m in cmd_vel.messages)


@pytest.mark.timeout(60)
def test_waypoint_plan_replaces_the_goal(ros, rig):
    """A plan replaces a running goal (CANCELED), and is driven to its end."""
    rig.send(goal_msg(5.0, 0.0, 0.0))
    first = rig.executing()
    assert first is not None and rig.moving()
    plan = Path()
    plan.header.frame_id = 'odom'
    for x, y in ((0.0, 0.0), (0.4, 0.0), (0.4, 0.4)):
        stamped = PoseStamped()
        stamped.pose.position.x, stamped.pose.position.y = x, y
        plan.poses.append(stamped)
    plan.poses[-1].pose.orientation.z = math.sin(math.pi / 4)
    plan.poses[-1].pose.orientation.w = math.cos(math.pi / 4)
    rig.status.clear()
    rig.plan_pub.publish(plan)
    assert rig.outcome(first, GoalStatus.STATUS_CANCELED, 5.0) is not None
    second = rig.executing()
    assert second is not None and second != first
    assert rig.outcome(second, GoalStatus.STATUS_SUCCEEDED, 30.0) is not None, \
        rig.proc.output()
    pose = rig.robot.pose
    assert math.hypot(pose.x - 0.4, pose.y - 0.4) < 0.02
    assert abs(pose.yaw - math.pi / 2) < 0.02


@pytest.mark.timeout(60)
def test_cancel_stops_the_wheels(ros, rig):
    """~/cancel ends the goal with CANCELED and zero wheel commands; twice: nothing to do."""
    rig.send(goal_msg(5.0, 0.0, 0.0))
    goal_id = rig.executing()
    assert goal_id is not None and rig.moving()
    response = ros.call(Trigger, 'quadratic_controller/cancel')
    assert response.success and 'canceled' in response.message
    assert rig.outcome(goal_id, GoalStatus.STATUS_CANCELED, 5.0) is not None
    assert wait_until(lambda: list(rig.robot.commands.last().data) == [0.0, 0.0], 2.0)
    x_stop = rig.robot.pose.x
    time.sleep(0.5)
    assert abs(rig.robot.pose.x - x_stop) < 0.01
    again = ros.call(Trigger, 'quadratic_controller/cancel')
    assert not again.success


@pytest.mark.timeout(60)
def test_stale_odometry_stops_the_wheels_then_resumes(ros, rig):
    """No odom for odom_timeout: zeros within a control period (plus delivery); back: drive."""
    diagnostics = ros.subscribe(DiagnosticArray, '/diagnostics')
    rig.send(goal_msg(5.0, 0.0, 0.0))
    goal_id = rig.executing()
    assert goal_id is not None and rig.moving()
    t_last = rig.robot.stop_odometry()
    commands = rig.robot.commands

    def first_zero_after_last_odom():
        # Zeros sent before (at the start of the goal's ramp) do not count.
        return next((t for t, m in zip(commands.arrival_times, commands.messages)
                     if t > t_last and list(m.data) == [0.0, 0.0]), None)
    assert wait_until(lambda: first_zero_after_last_odom() is not None, 3.0), \
        rig.proc.output()
    t_zero = first_zero_after_last_odom()
    deadline = PARAMS['odom_timeout'] + 1.0 / PARAMS['control_rate'] + SLACK_S
    assert t_zero - t_last <= deadline
    # Not before the timeout: the odometry was fresh until then.
    assert t_zero - t_last >= PARAMS['odom_timeout'] - 0.1
    # Stays stopped while stale, the goal is still on, and diagnostics say why.
    diagnostics.clear()
    time.sleep(0.3)
    assert list(commands.last().data) == [0.0, 0.0]
    assert rig.status.last().status == GoalStatus.STATUS_EXECUTING
    warn = diagnostics.wait_for(lambda a: any(
        s.name == 'quadratic_controller: controller' and s.level == DiagnosticStatus.WARN
        and 'stale' in s.message for s in a.status), 3.0)
    assert warn is not None
    commands.clear()
    rig.robot.resume_odometry()
    assert rig.moving(), rig.proc.output()


@pytest.mark.timeout(60)
def test_goal_outlives_an_outage_longer_than_its_time_budget(ros, rig):
    """Odometry gone for longer than the goal's whole time budget: held, then reached."""
    goal = Pose2D(0.3, 0.0, 0.0)
    rig.send(goal_msg(*goal))
    goal_id = rig.executing()
    assert goal_id is not None and rig.moving()
    rig.robot.stop_odometry()
    # the budget: 3 x the minimum time (about 1.3 s here) + 10 s
    time.sleep(15.0)
    assert rig.status.last().status == GoalStatus.STATUS_EXECUTING, rig.proc.output()
    assert list(rig.robot.commands.last().data) == [0.0, 0.0]
    rig.robot.resume_odometry()
    assert rig.outcome(goal_id, GoalStatus.STATUS_SUCCEEDED, 20.0) is not None, \
        rig.proc.output()
    pose = rig.robot.pose
    assert math.hypot(pose.x - goal.x, pose.y - goal.y) < 0.02
    assert 'goal resumed' in rig.proc.output()


@pytest.mark.timeout(60)
def test_bad_goals_are_rejected_with_a_warning(ros, rig):
    """NaN, a zero quaternion and an unknown frame are refused; a good goal still works."""
    rig.send(goal_msg(math.nan, 0.0, 0.0))
    rig.send(goal_msg(1.0, 0.0, 0.0, qz=0.0, qw=0.0))
    rig.send(goal_msg(1.0, 0.0, 0.0, frame='map'))
    assert wait_until(lambda: rig.proc.output().count('goal_pose rejected') >= 3, 5.0), \
        rig.proc.output()
    out = rig.proc.output()
    assert 'position is not finite' in out
    assert 'cannot be normalised' in out
    assert "'map'" in out
    assert rig.executing(timeout=0.5) is None
    rig.send(goal_msg(0.2, 0.0, 0.0, frame=''))
    goal_id = rig.executing()
    assert goal_id is not None
    assert rig.outcome(goal_id, GoalStatus.STATUS_SUCCEEDED, 20.0) is not None


@pytest.mark.timeout(60)
@pytest.mark.parametrize('param, value', [('control_rate', 0.0), ('law', 'stanley')])
def test_bad_parameter_exits_non_zero(domain_id, param, value):
    """A bad parameter ends the node at start with exit code 2 and names the parameter."""
    proc = run_to_exit('quadratic_controller', ros_args({param: value}), domain_id,
                       timeout=30.0)
    assert proc.returncode == 2
    assert param in proc.stdout + proc.stderr


@pytest.mark.timeout(60)
@pytest.mark.parametrize('params', [
    {'min_linear_speed': 0.01},                        # m 2 2 with the defaults
    {'min_angular_speed': 0.05},                       # m -1 1
    {'board_min_counts': 5, 'min_linear_speed': 0.02},  # 0.0238 m/s needed
])
def test_speed_floor_the_board_cannot_execute_exits_2(domain_id, params):
    """A floor below board_min_counts per frame exits 2, naming what it was checked against."""
    proc = run_to_exit('quadratic_controller', ros_args(params), domain_id, timeout=30.0)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    for name in ('board_min_counts', 'pid_rate', 'ticks_per_rev', 'wheel_radius',
                 *params):
        assert name in out


@pytest.mark.parametrize('name', ['robot.yaml', 'fake_hardware.yaml'])
def test_params_files_match_the_declared_defaults(name):
    """The params files carry every controller parameter, with the node's defaults."""
    path = os.path.join(PARAMS_DIR, name)
    with open(path) as fh:
        data = yaml.safe_load(fh)
    shared = data['/**']['ros__parameters']
    own = data['quadratic_controller']['ros__parameters']
    for spec in SPECS:
        value = own[spec.name] if spec.name in own else shared[spec.name]
        assert value == spec.default, spec.name
