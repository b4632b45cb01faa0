"""
motor_bridge: the encoder/motor driver bridge (serial, ROSArduinoBridge protocol).

Opens ``port`` at ``baud``, waits ``startup_delay`` (an Arduino resets when its port is
opened) and pings the board until it answers. Then, at every control step (``poll_rate``):
one ``m`` with the clamped and ramped wheel speeds, then one ``e`` encoder read, strictly
one request on the wire at a time, each with a ``reply_timeout``. Encoder replies become
``joint_states`` stamped at their arrival; a reply that implies a wheel faster than
``wheel_speed_limit`` (a digit damaged on the wire) is dropped, counted and read again.

The decisions (stop on command timeout, bad input and faults; what to do with each link
event and reading; when the board is silent or lost and the port is reopened with
backoff; the diagnostics) are :class:`~navkf_ros.devices.motor_bridge_logic.MotorBridgeLogic`,
plain code without ROS; the board link, the encoder tracker and the limits are in
:mod:`navkf_ros.devices`, the protocol codec in :mod:`navkf_ros.devices.motor_board`
(``doc/protocols/motor_board.md``). This node owns the serial port
(:class:`~navkf_ros.devices.serial_port.SerialPort`), the timers, the ROS messages and
the log lines, and stops the motors on shutdown.
"""

from __future__ import annotations

import sys
import time
from typing import Dict, Optional, Tuple

from geometry_msgs.msg import Twist, TwistStamped
from navkf_ros.devices.command_gate import CommandGate
from navkf_ros.devices.command_mux import CommandMux
from navkf_ros.devices.emergency_stop import EmergencyStop, StopSource
from navkf_ros.devices.motor_board import (
    check_pid_gains, FIRMWARE_PID_GAINS, pid_gains_problem, ROSArduinoBridgeProtocol)
from navkf_ros.devices.motor_bridge_logic import (
    BridgeSettings, Health, LogLevel, LogLine, MotorBridgeLogic, PortDrop)
from navkf_ros.devices.serial_port import PortFailed, PortUnavailable, SerialPort
from navkf_ros.devices.wheel_encoders import WheelState
from navkf_ros.nodes.command_inputs import (
    graph_clients, graph_publishers, input_specs, is_unknown, latched_qos, mux_inputs,
    safety_specs)
from navkf_ros.nodes.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from navkf_ros.nodes.parameters import declare_parameters, non_empty, ParameterError, ParamSpec
from navkf_ros.nodes.qos import default_qos, OVERRIDABLE
from navkf_ros.nodes.qos_watch import WatchedNode
from navkf_ros.nodes.runner import run_node, steady_clock
from navkf_ros.nodes.shared_parameters import (
    board_min_counts_spec, cmd_vel_stamped_spec, encoder_specs, frame_specs, geometry_specs,
    pid_rate_spec, wheel_radius_multiplier_specs)
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

#: period of the serial I/O timer: how often received bytes are looked at [s], while a
#: reply is awaited or the link is not up; between a control step's exchanges (most of
#: each step) the timer is cancelled: nothing is due until the next control step
IO_PERIOD_S = 0.005
#: how long the graph is asked again for a ~/estop caller it did not know at the call [s]
CALLER_LOOKUP_S = 2.0
#: longest a write to the board may block [s]. pyserial raises 'Write timeout' after a
#: complete write when the process was descheduled that long (a busy machine): the
#: timeout is for a port that takes nothing, so it is not tight.
WRITE_TIMEOUT_S = 0.5
_LEVELS = {Health.OK: OK, Health.WARN: WARN, Health.ERROR: ERROR}

BAUDS = (9600, 19200, 38400, 57600, 74880, 115200, 230400, 250000, 460800, 500000,
         921600, 1000000)


def parameter_specs():
    """Return the parameters of the motor bridge, with units and ranges."""
    joints = [s for s in frame_specs() if s.name in ('left_wheel_joint', 'right_wheel_joint')]
    return geometry_specs() + wheel_radius_multiplier_specs() + joints + encoder_specs() + [
        ParamSpec('port', '/dev/ttyACM0', 'Serial device of the motor board',
                  check=non_empty),
        ParamSpec('baud', 57600, "Serial baud rate (the firmware's BAUDRATE)", 'baud',
                  choices=BAUDS),
        pid_rate_spec(),
        ParamSpec('max_wheel_speed', 15.0, 'Largest wheel speed sent to the board', 'rad/s',
                  min_value=0.0, max_value=1000.0, exclusive_min=True),
        ParamSpec('max_wheel_accel', 30.0, 'Largest change of commanded wheel speed',
                  'rad/s^2', min_value=0.0, max_value=10000.0, exclusive_min=True),
        ParamSpec('command_timeout', 0.5,
                  'Stop the motors when no command arrived for this long', 's',
                  min_value=0.0, max_value=60.0, exclusive_min=True),
        ParamSpec('poll_rate', 30.0,
                  'Control step rate: one m and one e per step', 'Hz',
                  min_value=0.0, max_value=100.0, exclusive_min=True),
        ParamSpec('startup_delay', 2.0,
                  'Wait after opening the port before talking (the Arduino resets)', 's',
                  min_value=0.0, max_value=30.0),
        ParamSpec('reply_timeout', 0.1, 'Longest wait for one reply', 's',
                  min_value=0.0, max_value=5.0, exclusive_min=True),
        ParamSpec('silence_tolerance', 0.5,
                  'A board silent this long (no byte of reply, rounded up to whole '
                  'reply_timeouts) is stopped and pinged on the open port; shorter '
                  'silences are ridden out with the commands going on', 's',
                  min_value=0.0, max_value=10.0, exclusive_min=True),
        ParamSpec('silent_timeout', 1.0,
                  'A stopped silent board still not answering after this long is lost: '
                  'the port is closed and reopened', 's',
                  min_value=0.0, max_value=60.0, exclusive_min=True),
        ParamSpec('pid_gains', list(FIRMWARE_PID_GAINS),
                  "The board's PID gains [Kp, Kd, Ki, Ko] (integers), sent with u after every "
                  'connect and board reset; motors held stopped until the board answers OK',
                  check=pid_gains_problem),
        board_min_counts_spec(),
        ParamSpec('stall_window', 1.0,
                  'A wheel commanded to move that moved less than one frame of its command '
                  'over this long is reported (diagnostics WARN)', 's',
                  min_value=0.0, max_value=60.0, exclusive_min=True),
        cmd_vel_stamped_spec(),
    ] + safety_specs()


class MotorBridge(WatchedNode):
    """ROS node bridging wheel commands and joint states to a motor board on a serial port."""

    def __init__(self) -> None:
        super().__init__('motor_bridge')
        self._params = declare_parameters(self, parameter_specs())
        p = self._params
        try:
            self.protocol = ROSArduinoBridgeProtocol(p['ticks_per_rev'], p['pid_rate'],
                                                     min_counts=p['board_min_counts'])
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        if p['max_wheel_speed'] > self.protocol.max_wheel_speed_rad_s():
            raise ParameterError(
                f"parameter 'max_wheel_speed' {p['max_wheel_speed']} rad/s needs more than "
                f"the firmware's 32767 counts per frame with ticks_per_rev "
                f"{p['ticks_per_rev']} and pid_rate {p['pid_rate']}")
        if p['wheel_speed_limit'] <= p['max_wheel_speed']:
            raise ParameterError(
                f"parameter 'wheel_speed_limit' {p['wheel_speed_limit']} rad/s must exceed "
                f"max_wheel_speed {p['max_wheel_speed']} rad/s, or good encoder readings "
                'are dropped')
        ceiling = self.protocol.speed_ceiling_rad_s(p['max_wheel_speed'])
        if self.protocol.command_counts(ceiling, ceiling)[0] < max(1, p['board_min_counts']):
            raise ParameterError(
                f"parameter 'max_wheel_speed' {p['max_wheel_speed']} rad/s is below the "
                'smallest speed the board executes (board_min_counts '
                f"{p['board_min_counts']}): no command could move a wheel")
        p['pid_gains'] = check_pid_gains(p['pid_gains'])
        # the command inputs: names first, then each one's topic, type, priority, timeout
        self._inputs = declare_parameters(
            self, input_specs(p['command_inputs'], p['command_timeout']))
        try:
            mux = CommandMux(mux_inputs(p['command_inputs'], self._inputs))
            estop = EmergencyStop(p['estop_heartbeat_timeout'], p['start_latched'],
                                  time.monotonic())
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self.logic = MotorBridgeLogic(self.protocol, BridgeSettings.from_params(p),
                                      gate=CommandGate(mux, estop))
        self.joint_names = [p['left_wheel_joint'], p['right_wheel_joint']]
        self._port = SerialPort(p['port'], p['baud'], write_timeout_s=WRITE_TIMEOUT_S)
        #: throttle key -> when a line of it was last logged [s, monotonic]
        self._throttled: Dict[str, float] = {}

        qos = {'qos_profile': default_qos(), 'qos_overriding_options': OVERRIDABLE}
        self._js_pub = self.create_publisher(JointState, 'joint_states', **qos)
        for name in p['command_inputs']:
            self._subscribe_input(name, self._inputs[f'topics.{name}.topic'],
                                  self._inputs[f'topics.{name}.type'], qos)
        # the emergency stop: a stop published before this node started still holds
        latched = {'qos_profile': latched_qos(), 'qos_overriding_options': OVERRIDABLE}
        self.create_subscription(Bool, 'estop', self._on_estop_topic, **latched)
        # ... and from volatile publishers too (a transient-local subscription cannot hear
        # them): a button node with the default QoS must stop the robot as well
        self.create_subscription(Bool, 'estop', self._on_estop_topic, default_qos())
        self.create_service(SetBool, '~/estop', self._on_estop_service)
        self.create_service(Trigger, '~/release', self._on_release)
        self._estop_pub = self.create_publisher(Bool, '~/estop_state', **latched)
        self._source_pub = self.create_publisher(String, '~/active_source', **latched)
        self._published_state: Optional[Tuple[bool, str]] = None
        self._estop_who = ''
        #: (service, until when) to name a ~/estop caller the graph did not know yet
        self._caller_lookup: Optional[Tuple[str, float]] = None
        self._diagnostics = DiagnosticsPublisher(self, hardware_id=p['port'])
        self._diagnostics.add('motor board', self._diagnose)
        self._publish_state()
        # Serial I/O on a steady clock: with use_sim_time and no /clock it must not stall.
        steady = steady_clock()
        self._io_timer = self.create_timer(IO_PERIOD_S, self._io_tick, clock=steady)
        self.create_timer(1.0 / p['poll_rate'], self._control_step, clock=steady)
        if estop.latched:
            self.get_logger().error(
                'EMERGENCY STOP latched at start (start_latched): call ~/release to drive')
        self.get_logger().info(
            'command inputs (priority, timeout): ' + ', '.join(
                f'{i.name} on {self._inputs[f"topics.{i.name}.topic"]} ({i.priority}, '
                f'{i.timeout_s:g} s)' for i in mux.inputs))
        self.get_logger().info(
            f"motor_bridge: {p['port']} at {p['baud']} baud, ticks_per_rev "
            f"{p['ticks_per_rev']}, pid_rate {p['pid_rate']} Hz, poll_rate "
            f"{p['poll_rate']} Hz (PID frame {self.protocol.frame_s * 1e3:.0f} ms), PID gains "
            f"{self.logic.gains.text}, board_min_counts {p['board_min_counts']}")
        kp, ko, least = p['pid_gains'][0], p['pid_gains'][3], p['board_min_counts']
        if kp > 0 and least < -(-ko // kp):
            self.get_logger().warning(
                f'board_min_counts {least} is below what gains {self.logic.gains.text} '
                f'start a wheel with from rest ({-(-ko // kp)} counts/frame: Kp * error '
                'must reach Ko): smaller targets never move')

    def _log(self, line: Optional[LogLine]) -> None:
        """Log a line of the logic (throttled here: rclpy throttles per call site)."""
        if line is None:
            return
        if line.throttle_s is not None:
            now = time.monotonic()
            last = self._throttled.get(line.throttle_key)
            if last is not None and now - last < line.throttle_s:
                return
            self._throttled[line.throttle_key] = now
        logger = self.get_logger()
        if line.level == LogLevel.ERROR:
            logger.error(line.text)
        elif line.level == LogLevel.WARNING:
            logger.warning(line.text)
        else:
            logger.info(line.text)

    # -- commands and the control step ---------------------------------------------

    def _subscribe_input(self, name: str, topic: str, kind: str, qos: dict) -> None:
        logic = self.logic
        if kind == 'wheels':
            self.create_subscription(Float64MultiArray, topic, lambda m: self._log(
                logic.wheel_command(m.data, time.monotonic(), name)), **qos)
            return

        def on_twist(msg: Twist) -> None:
            self._log(logic.twist_command(msg.linear.x, msg.angular.z, time.monotonic(),
                                          name))
        if self._params['cmd_vel_stamped']:
            self.create_subscription(TwistStamped, topic, lambda m: on_twist(m.twist), **qos)
        else:
            self.create_subscription(Twist, topic, on_twist, **qos)

    def _control_step(self) -> None:
        if is_unknown(self._estop_who) and self.logic.gate.estop.topic_value is not None:
            # a latched estop can arrive before its publisher's node is discovered
            self._estop_who = graph_publishers(self, self.resolve_topic_name('estop'))
            self.logic.gate.estop.name_topic_publisher(self._estop_who)
        if self._caller_lookup is not None:
            self._name_caller(*self._caller_lookup)
        self._log(self.logic.control_step(time.monotonic()))
        self._publish_state()
        if self.logic.link.ready:
            self._io_step()
        self._poll_while_needed()

    # -- the emergency stop --------------------------------------------------------

    def _stopped(self, line: Optional[LogLine]) -> None:
        """Log a stop, write its m 0 0 now, publish the state."""
        self._log(line)
        self._publish_state()
        if self.logic.link.ready:
            self._io_step()
        self._poll_while_needed()

    def _on_estop_topic(self, msg: Bool) -> None:
        # rclpy names no publisher per message: the graph does (looked up on a change)
        if msg.data or not self._estop_who:
            self._estop_who = graph_publishers(self, self.resolve_topic_name('estop'))
        self._stopped(self.logic.emergency_stop(time.monotonic(), self._estop_who,
                                                stop=msg.data, from_topic=True))

    def _on_estop_service(self, request: SetBool.Request, response: SetBool.Response
                          ) -> SetBool.Response:
        name = self.resolve_service_name('~/estop')
        clients = graph_clients(self, name)
        who = f'{clients} ({name})'
        if request.data:
            if self.logic.gate.estop.cause is None and clients.startswith('no '):
                # a client created just before its call may not be in the graph yet
                self._caller_lookup = (name, time.monotonic() + CALLER_LOOKUP_S)
            self._stopped(self.logic.emergency_stop(time.monotonic(), who))
            response.success = True
            response.message = self.logic.gate.estop.cause.text(time.monotonic())
        else:
            response.success, response.message = self._release(who)
        return response

    def _name_caller(self, service: str, until_s: float) -> None:
        clients = graph_clients(self, service)
        if not clients.startswith('no '):
            self.logic.gate.estop.name_cause(StopSource.SERVICE, f'{clients} ({service})')
        if not clients.startswith('no ') or time.monotonic() > until_s:
            self._caller_lookup = None

    def _on_release(self, _request: Trigger.Request, response: Trigger.Response
                    ) -> Trigger.Response:
        name = self.resolve_service_name('~/release')
        response.success, response.message = self._release(
            f'{graph_clients(self, name)} ({name})')
        return response

    def _release(self, who: str) -> Tuple[bool, str]:
        released, text = self.logic.release(time.monotonic(), who)
        # one call site per severity (rclpy refuses a severity change at a call site)
        if released:
            self.get_logger().warning(text)
        else:
            self.get_logger().error(text)
        self._publish_state()
        return released, text

    def _publish_state(self) -> None:
        state = (self.logic.gate.latched, self.logic.gate.active)
        if state == self._published_state:
            return
        if self._published_state is None or state[0] != self._published_state[0]:
            self._estop_pub.publish(Bool(data=state[0]))
        if self._published_state is None or state[1] != self._published_state[1]:
            self._source_pub.publish(String(data=state[1]))
        self._published_state = state

    # -- serial I/O ----------------------------------------------------------------

    def _io_tick(self) -> None:
        self._io_step()
        self._poll_while_needed()

    def _poll_while_needed(self) -> None:
        """Run the I/O timer while a reply is awaited or the link is not up, else not."""
        link = self.logic.link
        wanted = not self._port.is_open or not link.ready or link.busy
        if wanted == self._io_timer.is_canceled():
            if wanted:
                self._io_timer.reset()
            else:
                self._io_timer.cancel()

    def _io_step(self) -> None:
        now = time.monotonic()
        if not self._port.is_open:
            if now >= self.logic.next_open_s:
                self._open_port(now)
            return
        try:
            data = self._port.read()
        except PortFailed as exc:
            self._drop(self.logic.port_failed(f'read failed: {exc}'))
            return
        stamp = self.get_clock().now()
        result = self.logic.step(now, data)
        for line in result.logs:
            self._log(line)
        for state in result.joint_states:
            self._publish(state, stamp)
        if result.drop is not None:
            self._drop(result.drop)
            return
        if result.write:
            try:
                self._port.write(result.write)
            except PortFailed as exc:
                self._drop(self.logic.port_failed(f'write failed: {exc}'))
                return
        drop = self.logic.check_handshake(now)
        if drop is not None:
            self._drop(drop)

    def _open_port(self, now: float) -> None:
        try:
            # exclusive: a second bridge on the same board fails here instead of
            # interleaving requests with this one
            self._port.connect()
        except PortUnavailable as exc:
            self._log(self.logic.schedule_reopen(now, str(exc)))
            return
        self._log(self.logic.on_port_opened(now))

    def _close_port(self, send_stop: bool) -> None:
        if self._port.is_open and send_stop:
            try:
                self._port.write(self.protocol.encode_stop())
                self._port.flush()
            except PortFailed:
                pass
        self._port.close()
        self.logic.on_port_closed()

    def _drop(self, drop: PortDrop) -> None:
        self._close_port(drop.send_stop)
        self._log(self.logic.schedule_reopen(time.monotonic(), drop.problem))

    def _publish(self, state: WheelState, stamp) -> None:
        msg = JointState()
        msg.header.stamp = stamp.to_msg()
        msg.name = list(self.joint_names)
        msg.position = [state.left_rad, state.right_rad]
        msg.velocity = [state.left_rad_s, state.right_rad_s]
        self._js_pub.publish(msg)

    # -- diagnostics and shutdown --------------------------------------------------

    def _diagnose(self) -> Tuple[bytes, str, dict]:
        now = time.monotonic()
        level, message, values = self.logic.diagnose(now)
        cause = self.logic.gate.estop.cause
        values['estop_since'] = '' if cause is None else time.strftime(
            '%Y-%m-%dT%H:%M:%SZ', time.gmtime(time.time() - (now - cause.since_s)))
        return _LEVELS[level], message, values

    def close(self) -> None:
        """Stop the motors (``m 0 0`` written and drained) and close the port."""
        if self._port.is_open:
            text = 'shutting down: stopping the motors'
            if self.context.ok():
                self.get_logger().info(text)
            else:
                # after a signal the context is gone and /rosout with it
                print(f'[INFO] [{self.get_name()}]: {text}', file=sys.stderr, flush=True)
        self._close_port(send_stop=True)


def main(args=None) -> int:
    """Run the motor bridge until shutdown; non-zero exit on bad parameters."""
    return run_node(MotorBridge, args)


if __name__ == '__main__':
    raise SystemExit(main())
