"""
The emergency stop on the simulated robot: fake_hardware and motor_bridge as processes.

The bridge drives the emulated ROSArduinoBridge firmware over a real pty; the ground
truth (``ground_truth/odom``) says what the robot really did. Prints the stopping
distance and time of a stop at full speed (for doc/safety.md).
"""

import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from harness import NodeProcess, ros_args, RosTestContext, unique_domain_id, wait_until
from nav_msgs.msg import Odometry
from navkf_ros.core.params_file import write_with_overrides
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool, Trigger
import yaml

pytestmark = [pytest.mark.slow(seconds=24), pytest.mark.process]

PARAMS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                      'params', 'fake_hardware.yaml')
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: longest the stop may take to reach the board and the motors on a busy machine [s]:
#: DDS delivery, the bridge's callback, a reply in flight (reply_timeout), one PID frame
LATENCY_BOUND_S = 0.5
#: ground-truth speed below which the robot stands [m/s]
AT_REST_M_S = 1e-3


def speed(msg):
    """Return the ground truth's forward speed [m/s]."""
    return msg.twist.twist.linear.x


def stamp_s(msg):
    """Return a message's header stamp [s]."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Robot:
    """fake_hardware + motor_bridge from the fake robot's params file, and a probe."""

    def __init__(self, tmp_dir):
        self.domain = unique_domain_id()
        motor = os.path.join(tmp_dir, 'motor')
        self.params = write_with_overrides(PARAMS, os.path.join(tmp_dir, 'params.yaml'), {
            'motor_bridge': {'port': motor},
            'fake_hardware': {'motor_port': motor,
                              'gyro_port': os.path.join(tmp_dir, 'gyro')}})
        with open(self.params) as fh:
            values = yaml.safe_load(fh)
        shared = values['/**']['ros__parameters']
        self.radius_m = shared['wheel_radius'] * \
            values['fake_hardware']['ros__parameters']['radius_scale']
        self.max_wheel_speed = values['motor_bridge']['ros__parameters']['max_wheel_speed']
        fake = values['fake_hardware']['ros__parameters']
        self.wheel_accel = fake['motor_max_accel']
        self.time_constant_s = fake['motor_time_constant']
        self.procs = []
        self.ros = None
        try:
            self.ros = RosTestContext(self.domain)
            self.truth = self.ros.subscribe(Odometry, 'ground_truth/odom')
            self.states = self.ros.subscribe(JointState, 'joint_states')
            self.diags = self.ros.subscribe(DiagnosticArray, '/diagnostics')
            self.estop = self.ros.publisher(Bool, 'estop', LATCHED)
            self.button = self.ros.publisher(Bool, 'fake_hardware/estop', LATCHED)
            self.push = self.ros.publisher(Twist, 'fake_hardware/push')
            self.inputs = {'wheel_commands': self.ros.publisher(Float64MultiArray,
                                                                'wheel_commands'),
                           'cmd_vel': self.ros.publisher(Twist, 'cmd_vel'),
                           'teleop': self.ros.publisher(Twist, 'teleop/cmd_vel')}
            self.procs.append(NodeProcess('fake_hardware', ros_args(params_file=self.params),
                                          domain_id=self.domain))
            assert wait_until(lambda: os.path.islink(motor), 20.0), self.log()
            self.procs.append(NodeProcess('motor_bridge', ros_args(params_file=self.params),
                                          domain_id=self.domain))
            assert self.states.wait_for_count(5, 30.0), self.log()
            for pub in self.inputs.values():
                assert self.ros.wait_for_subscribers(pub, 1, 10.0), self.log()
        except BaseException:
            self.close()
            raise

    def command(self, source, full=True):
        """Publish one full-speed forward command on an input."""
        if source == 'wheel_commands':
            w = self.max_wheel_speed if full else 3.0
            self.inputs[source].publish(Float64MultiArray(data=[w, w]))
        else:
            msg = Twist()
            msg.linear.x = self.max_wheel_speed * self.radius_m if full else 0.1
            self.inputs[source].publish(msg)

    def drive(self, source, duration_s, period_s=0.05):
        """Command full speed on one input for a while."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.command(source)
            time.sleep(period_s)

    def truth_since(self, t_wall):
        """Return the ground-truth messages stamped after wall time t_wall."""
        return [m for m in self.truth.messages if stamp_s(m) > t_wall]

    def at_rest_for(self, duration_s):
        """Return True when the last duration_s of ground truth stood still."""
        recent = self.truth_since(time.time() - duration_s)
        return bool(recent) and all(abs(speed(m)) < AT_REST_M_S for m in recent)

    def bridge_message(self):
        """Return the bridge's latest diagnostics message text."""
        for msg in reversed(self.diags.messages):
            for status in msg.status:
                if status.name.startswith('motor_bridge'):
                    return status.message
        return ''

    def log(self):
        """Return every process's output."""
        return '\n'.join(f'--- {p.name}\n{p.output()}' for p in self.procs)

    def close(self):
        """Stop everything, whatever state it is in."""
        try:
            for proc in reversed(self.procs):
                proc.stop()
        finally:
            if self.ros is not None:
                self.ros.close()


@pytest.fixture
def robot(tmp_path):
    """Give the simulated robot with its bridge."""
    r = Robot(str(tmp_path))
    try:
        yield r
    finally:
        r.close()


def stop_from_full_speed(robot):
    """Drive at full speed, stop on the estop topic; return (v0, time, distance, pose)."""
    robot.drive('wheel_commands', 2.0)
    v0 = speed(robot.truth.last())
    full = robot.max_wheel_speed * robot.radius_m
    assert v0 > 0.95 * full, (v0, full, robot.log())
    t_stop = time.time()
    robot.estop.publish(Bool(data=True))
    # the controller (or anyone) keeps commanding full speed: it must not matter
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        robot.command('wheel_commands')
        time.sleep(0.05)
    after = robot.truth_since(t_stop)
    before = [m for m in robot.truth.messages if stamp_s(m) <= t_stop][-1]
    rest = next((k for k, m in enumerate(after)
                 if all(abs(speed(n)) < AT_REST_M_S for n in after[k:])), None)
    assert rest is not None, [speed(m) for m in after]
    p0, p1 = before.pose.pose.position, after[rest].pose.pose.position
    return v0, stamp_s(after[rest]) - t_stop, math.hypot(p1.x - p0.x, p1.y - p0.y), p1


@pytest.mark.timeout(150)
def test_a_stop_at_full_speed_and_a_latched_robot_nobody_moves(robot):
    """Full speed, estop: at rest within the motors' deceleration; no input, no release."""
    v0, t_s, d_m, pose = stop_from_full_speed(robot)
    w0 = v0 / robot.radius_m
    brake_s = w0 / robot.wheel_accel                      # the motors' acceleration limit
    brake_m = 0.5 * v0 * brake_s
    print(f'\nemergency stop at full speed: {v0:.3f} m/s ({w0:.1f} rad/s per wheel): at '
          f'rest (ground truth < {AT_REST_M_S} m/s) {t_s * 1e3:.0f} ms and '
          f'{d_m * 1e3:.1f} mm after the stop was published (motors alone: '
          f'{brake_s * 1e3:.0f} ms, {brake_m * 1e3:.1f} mm)')
    # not faster than the motors can brake, and not later than the board's deceleration
    # after a generous delivery bound plus the speed loop's tail (a few time constants)
    tail_s = 6.0 * robot.time_constant_s
    assert 0.9 * brake_m < d_m < v0 * (LATENCY_BOUND_S + tail_s) + brake_m
    assert t_s < LATENCY_BOUND_S + brake_s + tail_s + 0.1
    assert 'EMERGENCY STOP' in robot.bridge_message() or robot.diags.wait_for(
        lambda m: any('EMERGENCY STOP' in s.message for s in m.status), 5.0)
    # every input, one after the other: the robot does not move
    for source in ('wheel_commands', 'cmd_vel', 'teleop'):
        robot.drive(source, 1.0)
        assert robot.at_rest_for(0.9), (source, robot.log())
    p = robot.truth.last().pose.pose.position
    assert math.hypot(p.x - pose.x, p.y - pose.y) < 1e-3
    # release refused while the topic holds; then released: still without a command
    response = robot.ros.call(Trigger, 'motor_bridge/release')
    assert not response.success and 'still true' in response.message
    robot.estop.publish(Bool(data=False))
    assert wait_until(lambda: robot.ros.call(Trigger, 'motor_bridge/release').success, 5.0)
    time.sleep(1.5)
    assert robot.at_rest_for(1.4)
    robot.drive('cmd_vel', 1.0)
    assert speed(robot.truth.last()) > 0.1, robot.log()


@pytest.mark.timeout(120)
def test_a_pushed_stopped_robot_is_reported_moving_and_the_button_cuts_power(robot):
    """Latched and pushed: ERROR 'wheels turning'; the button cuts power under a command."""
    assert robot.ros.call(SetBool, 'motor_bridge/estop', SetBool.Request(data=True)).success
    assert robot.diags.wait_for(lambda m: any('EMERGENCY STOP' in s.message
                                              for s in m.status), 5.0)
    push = Twist()
    push.linear.x = 0.1
    end = time.monotonic() + 2.0
    while time.monotonic() < end and 'turning while stopped' not in robot.bridge_message():
        robot.push.publish(push)
        time.sleep(0.2)
    assert 'wheels turning while stopped' in robot.bridge_message(), robot.log()
    assert speed(robot.truth.last()) > 0.05
    robot.push.publish(Twist())
    assert wait_until(lambda: robot.at_rest_for(0.3), 5.0)
    # the physical button: the bridge drives (released), the motors have no power
    assert robot.ros.call(SetBool, 'motor_bridge/estop', SetBool.Request(data=False)).success
    robot.drive('wheel_commands', 1.5)
    assert speed(robot.truth.last()) > 0.3
    robot.button.publish(Bool(data=True))
    robot.drive('wheel_commands', 1.5)
    assert robot.at_rest_for(0.5), robot.log()
    robot.button.publish(Bool(data=False))
    robot.drive('wheel_commands', 1.0)
    assert speed(robot.truth.last()) > 0.1
