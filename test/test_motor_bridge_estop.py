"""
motor_bridge's emergency stop and command mux as a process: real DDS, a real pty.

The board emulator speaks the ROSArduinoBridge firmware's command set on the pty; the
probe publishes on every command input and on ``estop``, and calls the services.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from harness import (
    NodeProcess, ros_args, RosTestContext, run_to_exit, unique_domain_id, wait_until)
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger
from test_motor_bridge_node import BoardOnPty, bridge_params, close_rig

pytestmark = [pytest.mark.slow(seconds=30), pytest.mark.process]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class EStopRig:
    """The board on a pty, the probe with every input, and (started later) the bridge."""

    def __init__(self, tmp_dir):
        self.domain = unique_domain_id()
        self.port = f'{tmp_dir}/motor'
        self.dev = BoardOnPty(self.port)
        self.node = None
        self.ros = None
        try:
            self.ros = RosTestContext(self.domain)
            self.states = self.ros.subscribe(JointState, 'joint_states')
            self.diags = self.ros.subscribe(DiagnosticArray, '/diagnostics')
            self.estop_state = self.ros.subscribe(Bool, 'motor_bridge/estop_state', LATCHED)
            self.source = self.ros.subscribe(String, 'motor_bridge/active_source', LATCHED)
            self.estop = self.ros.publisher(Bool, 'estop', LATCHED)
            self.inputs = {'wheel_commands': self.ros.publisher(Float64MultiArray,
                                                                'wheel_commands'),
                           'cmd_vel': self.ros.publisher(Twist, 'cmd_vel'),
                           'teleop': self.ros.publisher(Twist, 'teleop/cmd_vel')}
        except BaseException:
            self.close()
            raise

    def start(self, **params):
        """Start the bridge; wait for its joint states and its subscriptions."""
        self.node = NodeProcess('motor_bridge', ros_args(bridge_params(self.port, **params)),
                                domain_id=self.domain)
        assert self.states.wait_for_count(3, 20.0), self.log()
        for pub in self.inputs.values():
            assert self.ros.wait_for_subscribers(pub, 1, 10.0), self.log()

    def send(self, source, duration_s, period_s=0.05):
        """Publish a driving command on one input for a while."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            if source == 'wheel_commands':
                self.inputs[source].publish(Float64MultiArray(data=[8.0, 8.0]))
            else:
                msg = Twist()
                msg.linear.x = 0.3
                self.inputs[source].publish(msg)
            time.sleep(period_s)

    def moving_m_after(self, t_s):
        """Return the non-zero m commands the board got after monotonic time t_s."""
        return [c for c in self.dev.motor_commands() if c[0] > t_s and c[1:] != (0, 0)]

    def call(self, srv, name, **fields):
        """Call one of the bridge's services."""
        return self.ros.call(srv, f'motor_bridge/{name}', srv.Request(**fields))

    def bridge_status(self):
        """Return the bridge's latest diagnostic status (None before any)."""
        for msg in reversed(self.diags.messages):
            for status in msg.status:
                if status.name.startswith('motor_bridge'):
                    return status
        return None

    def value(self, status, key):
        """Return one value of a diagnostic status."""
        return {kv.key: kv.value for kv in status.values}.get(key)

    def log(self):
        """Return the bridge's output, for assertion messages."""
        return self.node.output() if self.node else ''

    def close(self):
        """Stop everything, whatever state it is in."""
        close_rig(self)


@pytest.fixture
def estop_rig(tmp_path):
    """Give a rig; the test starts the bridge."""
    r = EStopRig(str(tmp_path))
    try:
        yield r
    finally:
        r.close()


def wheels_at_rest(rig, timeout_s=3.0):
    """Wait until the emulated wheels rest."""
    return wait_until(lambda: max(abs(w) for w in rig.dev.plant.wheel_speeds_rad_s) < 1e-6,
                      timeout_s)


@pytest.mark.timeout(90)
def test_a_stop_published_before_start_holds_and_no_source_moves_the_robot(estop_rig):
    """A stop published before the bridge starts: latched, each input refused, release rules."""
    rig = estop_rig
    rig.estop.publish(Bool(data=True))
    rig.start()
    assert rig.estop_state.wait_for(lambda m: m.data, 10.0), rig.log()
    t0 = time.monotonic()
    for source in ('wheel_commands', 'cmd_vel', 'teleop'):
        rig.send(source, 0.6)
    assert rig.moving_m_after(0.0) == [], rig.log()
    assert max(abs(w) for w in rig.dev.plant.wheel_speeds_rad_s) == 0.0

    def refused_on_every_input(msg):
        return any(s.name.startswith('motor_bridge') and all(
            int(rig.value(s, f'input_{source}_refused_while_stopped')) > 0
            for source in ('wheel_commands', 'cmd_vel', 'teleop')) for s in msg.status)
    # (diagnostics at 1 Hz: the one after the last refused command)
    assert rig.diags.wait_for(refused_on_every_input, 5.0), rig.log()
    status = rig.bridge_status()
    assert status.level == DiagnosticStatus.ERROR
    assert status.message.startswith('EMERGENCY STOP: topic by /navkf_test_probe')
    assert rig.value(status, 'estop_since').endswith('Z')
    # the topic still says stop: the release is refused, and says why
    response = rig.call(Trigger, 'release')
    assert not response.success and 'topic estop is still true' in response.message
    rig.estop.publish(Bool(data=False))
    time.sleep(0.3)
    assert rig.estop_state.last().data            # false on the topic does not release
    response = rig.call(Trigger, 'release')
    assert response.success, response.message
    # (the caller is named when the graph knows its client by then: not always so soon)
    assert 'released by ' in response.message and '(/motor_bridge/release)' in \
        response.message
    assert rig.estop_state.wait_for(lambda m: not m.data, 5.0)
    # released, no new command: still (the refused commands are not replayed)
    t_release = time.monotonic()
    time.sleep(1.0)
    assert rig.moving_m_after(t_release) == []
    rig.send('cmd_vel', 0.5)
    assert rig.moving_m_after(t_release), rig.log()
    assert rig.source.wait_for(lambda m: m.data == 'cmd_vel', 5.0)
    assert time.monotonic() - t0 < 60


@pytest.mark.timeout(90)
def test_service_stop_while_driving_then_release_by_setbool_false(estop_rig):
    """~/estop true while driving: m 0 0, the wheels rest, nothing moves them; false releases."""
    rig = estop_rig
    rig.start()
    rig.send('teleop', 0.6)
    assert rig.source.wait_for(lambda m: m.data == 'teleop', 5.0), rig.log()
    assert max(rig.dev.plant.wheel_speeds_rad_s) > 5.0
    # a caller that keeps its client, as a UI node does (one that destroys it at once,
    # as `ros2 service call`, may be gone from the graph before it is named)
    client = rig.ros.node.create_client(SetBool, 'motor_bridge/estop')
    assert client.wait_for_service(timeout_sec=10.0)
    t_stop = time.monotonic()
    future = client.call_async(SetBool.Request(data=True))
    assert wait_until(future.done, 10.0), rig.log()
    response = future.result()
    assert response.success and 'service by ' in response.message
    # the caller's node named in the diagnostics (looked up again until the graph knows)
    assert rig.diags.wait_for(lambda m: any(
        'service by client /navkf_test_probe (/motor_bridge/estop)' in s.message
        for s in m.status), 5.0), rig.log()
    assert wheels_at_rest(rig), rig.log()
    # (an m sent while the request was on its way may come first)
    first_stop = next(c[0] for c in rig.dev.motor_commands()
                      if c[0] > t_stop and c[1:] == (0, 0))
    assert first_stop - t_stop < 0.5          # generous: DDS and a busy machine
    rig.send('teleop', 0.6)
    assert rig.moving_m_after(first_stop) == []
    assert rig.source.wait_for(lambda m: m.data == 'none', 5.0)
    response = rig.call(SetBool, 'estop', data=False)
    assert response.success, response.message
    assert rig.estop_state.wait_for(lambda m: not m.data, 5.0)


@pytest.mark.timeout(90)
def test_dead_man_switch_stops_within_its_timeout(estop_rig):
    """estop_heartbeat_timeout 0.5 s: a heartbeat at 10 Hz drives; its end stops the robot."""
    rig = estop_rig
    rig.start(estop_heartbeat_timeout=0.5)
    for _ in range(5):
        rig.estop.publish(Bool(data=False))
        time.sleep(0.1)
    assert rig.call(Trigger, 'release').success
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        rig.estop.publish(Bool(data=False))
        rig.inputs['wheel_commands'].publish(Float64MultiArray(data=[8.0, 8.0]))
        time.sleep(0.1)
    assert not rig.estop_state.last().data and rig.moving_m_after(end - 1.0), rig.log()
    t_last = time.monotonic()
    rig.estop.publish(Bool(data=False))
    rig.send('wheel_commands', 2.0)              # the commands go on, the heartbeat not
    assert rig.estop_state.last().data, rig.log()
    stopped_at = [c[0] for c in rig.dev.motor_commands() if c[0] > t_last and c[1:] == (0, 0)]
    assert stopped_at, rig.log()
    print(f'dead-man: heartbeat timeout 0.5 s, first m 0 0 {stopped_at[0] - t_last:.3f} s '
          'after the last heartbeat')
    # generous: the timeout plus a control period plus scheduling on a busy machine
    assert stopped_at[0] - t_last < 0.5 + 0.5
    assert rig.moving_m_after(stopped_at[0]) == []
    status = rig.bridge_status()
    assert 'heartbeat' in status.message


@pytest.mark.timeout(60)
@pytest.mark.parametrize('params,text', [
    ({'topics.teleop.priority': 10}, 'same priority'),
    ({'max_wheel_speed': 0.01}, 'max_wheel_speed'),
    ({'command_inputs': ['teleop', 'teleop']}, 'command_inputs'),
    ({'topics.cmd_vel.type': 'joy'}, 'topics.cmd_vel.type'),
])
def test_bad_mux_and_limit_parameters_exit_2(params, text):
    """Ambiguous inputs and a useless speed limit: exit code 2 naming the problem."""
    proc = run_to_exit('motor_bridge', ros_args(dict({'port': '/nonexistent'}, **params)),
                       domain_id=unique_domain_id(), timeout=20.0)
    assert proc.returncode == 2
    assert text in proc.stdout + proc.stderr


@pytest.mark.timeout(60)
def test_a_volatile_estop_publisher_stops_it_too(estop_rig):
    """A button node with the default QoS (volatile) is heard; no QoS warning about it."""
    rig = estop_rig
    rig.start()
    button = rig.ros.publisher(Bool, 'estop', 10)
    assert rig.ros.wait_for_subscribers(button, 1, 10.0)
    rig.send('cmd_vel', 0.4)
    button.publish(Bool(data=True))
    assert rig.estop_state.wait_for(lambda m: m.data, 5.0), rig.log()
    time.sleep(2.5)                       # the QoS watch looks every 2 s
    assert 'cannot be received' not in rig.log()
