"""
motor_bridge: the encoder/motor driver bridge (serial, ROSArduinoBridge protocol).

Opens ``port`` at ``baud``, waits ``startup_delay`` (an Arduino resets when its port is
opened) and pings the board until it answers. Then, at every control step (``poll_rate``):
one ``m`` with the clamped and ramped wheel speeds, then one ``e`` encoder read, strictly
one request on the wire at a time, each with a ``reply_timeout``. Encoder replies become
``joint_states`` stamped at their arrival; a reply that implies a wheel faster than
``wheel_speed_limit`` (a digit damaged on the wire) is dropped, counted and read again.

The board logic (transactions, timeouts, counter wrap, limits) is pure code in
:mod:`navkf_ros.devices.motor_link`; the protocol codec in
:mod:`navkf_ros.devices.motor_board`. This node owns the serial port, the timers, the
ROS messages and the decisions: stop on command timeout, bad input, faults and shutdown;
reconnect with backoff when the port fails or the board is lost. A damaged reply is not a
silent board: it is counted and the request retried. A board silent for up to
``silence_tolerance`` is a glitch: commands keep going out and nothing else happens. A
board silent for longer is stopped and pinged on the open port (diagnostics ERROR); when
it answers again it is used again at once (its counts went on); only after another
``silent_timeout`` without an answer is it lost: the port is closed and reopened with
backoff (which resets an Arduino and takes ``startup_delay``). After a reconnect the wheel
angles keep the motion of the break when the board's counts went on, and carry on from
the last values (the break's motion lost, and logged) when the board reset them.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Optional, Tuple

from geometry_msgs.msg import Twist, TwistStamped
from navkf_ros.core.kinematics import inverse_kinematics
from navkf_ros.devices.motor_board import (
    InvalidCommandReply, MotorBoardError, ROSArduinoBridgeProtocol)
from navkf_ros.devices.motor_link import (
    ImplausibleEncoderReading, LinkEvent, LOST_SILENT, MOTOR, MotorBoardLink,
    WheelEncoderTracker, WheelSpeedLimiter)
from navkf_ros.nodes.common import (
    declare_parameters, DiagnosticsPublisher, encoder_specs, ERROR, frame_specs, geometry_specs,
    non_empty, OK, ParameterError, ParamSpec, run_node, WARN)
from rclpy.node import Node
from sensor_msgs.msg import JointState
import serial
from std_msgs.msg import Float64MultiArray

#: period of the serial I/O timer: how often received bytes are looked at [s]
IO_PERIOD_S = 0.005
#: requests in a row without one good reply (only damaged ones) after which it is lost
MAX_BAD_REPLIES = 20
#: reconnect backoff: first wait, factor, longest wait [s]
BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 5.0
#: extra time after startup_delay for the board to answer the first ping [s]
HANDSHAKE_GRACE_S = 2.0

BAUDS = (9600, 19200, 38400, 57600, 74880, 115200, 230400, 250000, 460800, 500000,
         921600, 1000000)


def parameter_specs():
    """Return the parameters of the motor bridge, with units and ranges."""
    joints = [s for s in frame_specs() if s.name in ('left_wheel_joint', 'right_wheel_joint')]
    return geometry_specs() + joints + encoder_specs() + [
        ParamSpec('port', '/dev/ttyACM0', 'Serial device of the motor board',
                  check=non_empty),
        ParamSpec('baud', 57600, "Serial baud rate (the firmware's BAUDRATE)", 'baud',
                  choices=BAUDS),
        ParamSpec('pid_rate', 30.0,
                  "The firmware's PID_RATE: m arguments are counts per 1/pid_rate s", 'Hz',
                  min_value=0.0, max_value=1000.0, exclusive_min=True),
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
        ParamSpec('cmd_vel_stamped', False,
                  'cmd_vel is geometry_msgs/TwistStamped instead of Twist'),
    ]


def silent_requests(silence_tolerance_s: float, reply_timeout_s: float) -> int:
    """Return how many requests in a row without a byte of reply span the tolerance."""
    return max(1, math.ceil(silence_tolerance_s / reply_timeout_s - 1e-9))


class MotorBridge(Node):
    """ROS node bridging wheel commands and joint states to a motor board on a serial port."""

    def __init__(self) -> None:
        super().__init__('motor_bridge')
        p = declare_parameters(self, parameter_specs())
        self.params = p
        try:
            self.protocol = ROSArduinoBridgeProtocol(p['ticks_per_rev'], p['pid_rate'])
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
        self.max_silent = silent_requests(p['silence_tolerance'], p['reply_timeout'])
        self.link = MotorBoardLink(self.protocol, p['reply_timeout'], p['startup_delay'],
                                   max_silent=self.max_silent,
                                   max_bad_replies=MAX_BAD_REPLIES,
                                   silent_timeout_s=p['silent_timeout'])
        self.tracker = WheelEncoderTracker(self.protocol, p['wheel_speed_limit'])
        self.limiter = WheelSpeedLimiter(p['max_wheel_speed'], p['max_wheel_accel'])
        self.joint_names = [p['left_wheel_joint'], p['right_wheel_joint']]

        self._serial: Optional[serial.Serial] = None
        self._next_open_s = 0.0
        self._backoff_s = BACKOFF_FIRST_S
        self._opened_s = 0.0
        self._problem = 'port not opened yet'
        self._ever_ready = False
        self._silent_since: Optional[float] = None
        self._target = (0.0, 0.0)
        self._last_command_s: Optional[float] = None
        self._timed_out = True
        self._last_control_s: Optional[float] = None
        self._commanded = (0.0, 0.0)
        self._measured = (math.nan, math.nan)
        self.counters = {'reconnects': 0, 'silences_ridden_out': 0, 'port_failures': 0,
                         'silent_board': 0,
                         'garbled_board': 0, 'rejected_commands': 0, 'command_timeouts': 0,
                         'poll_overruns': 0, 'joint_states_published': 0}
        self._diag_last = (0, 0, 0)

        self._js_pub = self.create_publisher(JointState, 'joint_states', 10)
        self.create_subscription(Float64MultiArray, 'wheel_commands', self._on_wheel_command,
                                 10)
        if p['cmd_vel_stamped']:
            self.create_subscription(TwistStamped, 'cmd_vel',
                                     lambda m: self._on_twist(m.twist), 10)
        else:
            self.create_subscription(Twist, 'cmd_vel', self._on_twist, 10)
        self._diagnostics = DiagnosticsPublisher(self, hardware_id=p['port'])
        self._diagnostics.add('motor board', self._diagnose)
        self.create_timer(IO_PERIOD_S, self._io_step)
        self.create_timer(1.0 / p['poll_rate'], self._control_step)
        self.get_logger().info(
            f"motor_bridge: {p['port']} at {p['baud']} baud, ticks_per_rev "
            f"{p['ticks_per_rev']}, pid_rate {p['pid_rate']} Hz, poll_rate "
            f"{p['poll_rate']} Hz")

    # -- commands ------------------------------------------------------------------

    def _reject(self, why: str) -> None:
        self.counters['rejected_commands'] += 1
        self.get_logger().warning(f'rejected wheel command ({why}); stopping',
                                  throttle_duration_sec=2.0)
        self._stop_now()

    def _accept(self, left_rad_s: float, right_rad_s: float) -> None:
        self._target = (left_rad_s, right_rad_s)
        self._last_command_s = time.monotonic()
        self._timed_out = False

    def _on_wheel_command(self, msg: Float64MultiArray) -> None:
        data = list(msg.data)
        if len(data) != 2:
            self._reject(f'expected [left, right], got {len(data)} values')
            return
        if not all(math.isfinite(v) for v in data):
            self._reject(f'non-finite value in {data}')
            return
        self._accept(data[0], data[1])

    def _on_twist(self, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self._reject(f'non-finite cmd_vel linear.x={v} angular.z={w}')
            return
        self._accept(*inverse_kinematics(
            v, w, self.params['wheel_radius'], self.params['wheel_separation']))

    def _stop_now(self) -> None:
        """Zero the target and the ramp, and put ``m 0 0`` at the head of the queue."""
        self._target = (0.0, 0.0)
        self.limiter.reset()
        self._commanded = (0.0, 0.0)
        if self.link.ready:
            self.link.command_stop()

    # -- control step --------------------------------------------------------------

    def _control_step(self) -> None:
        now = time.monotonic()
        period = 1.0 / self.params['poll_rate']
        dt = period if self._last_control_s is None else now - self._last_control_s
        dt = min(max(dt, 0.0), 2.0 * period)
        self._last_control_s = now
        if not self.link.ready:
            self.limiter.reset()
            self._commanded = (0.0, 0.0)
            return
        stale = self._last_command_s is None or \
            now - self._last_command_s > self.params['command_timeout']
        if stale:
            if not self._timed_out:
                self._timed_out = True
                self.counters['command_timeouts'] += 1
                self.get_logger().info(
                    f"no wheel command for {self.params['command_timeout']} s: stopping")
            self._target = (0.0, 0.0)
            self.limiter.reset()
            self._commanded = (0.0, 0.0)
            # m 0 0 at every step keeps the board stopped and its auto-stop quiet
            self.link.command_stop()
        else:
            left, right = self.limiter.step(self._target[0], self._target[1], dt)
            self._commanded = self.protocol.quantize_wheel_speeds(left, right)
            self.link.command_speeds(left, right)
        if not self.link.request_encoders():
            self.counters['poll_overruns'] += 1
        self._io_step()

    # -- serial I/O ----------------------------------------------------------------

    def _io_step(self) -> None:
        now = time.monotonic()
        if self._serial is None:
            if now >= self._next_open_s:
                self._open_port(now)
            return
        try:
            waiting = self._serial.in_waiting
            data = self._serial.read(waiting) if waiting else b''
        except (serial.SerialException, OSError) as exc:
            self._port_failed(f'read failed: {exc}')
            return
        stamp = self.get_clock().now()
        out, events = self.link.step(now, data)
        for event in events:
            self._on_event(event, stamp)
        if self._serial is None:
            return
        if out:
            try:
                self._serial.write(out)
            except (serial.SerialException, OSError) as exc:
                self._port_failed(f'write failed: {exc}')
                return
        self._check_health(now)

    def _open_port(self, now: float) -> None:
        try:
            # exclusive: a second bridge on the same board fails here instead of
            # interleaving requests with this one. pyserial raises 'Write timeout' after
            # a complete write when the process was descheduled that long (a busy
            # machine): the timeout is for a port that takes nothing, so not tight.
            self._serial = serial.Serial(self.params['port'], self.params['baud'], timeout=0,
                                         write_timeout=0.5, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._serial = None
            self._schedule_reopen(now, f'cannot open {self.params["port"]}: {exc}')
            return
        self._opened_s = now
        self.link.on_port_opened(now)
        self.get_logger().info(
            f"opened {self.params['port']}; waiting {self.params['startup_delay']} s "
            'for the board')

    def _schedule_reopen(self, now: float, problem: str) -> None:
        if problem != self._problem:
            self.get_logger().error(f'{problem}; retrying in {self._backoff_s:.1f} s')
        else:
            self.get_logger().warning(f'{problem}; retrying in {self._backoff_s:.1f} s',
                                      throttle_duration_sec=10.0)
        self._problem = problem
        self._next_open_s = now + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, BACKOFF_MAX_S)

    def _close_port(self, send_stop: bool) -> None:
        port, self._serial = self._serial, None
        self._silent_since = None
        self.link.on_port_closed()
        self.limiter.reset()
        self._commanded = (0.0, 0.0)
        self._measured = (math.nan, math.nan)
        if port is None:
            return
        try:
            if send_stop:
                port.write(self.protocol.encode_stop())
                port.flush()
        except (serial.SerialException, OSError):
            pass
        finally:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    def _port_failed(self, problem: str) -> None:
        self.counters['port_failures'] += 1
        self._lost(problem, send_stop=False)

    def _lost(self, problem: str, send_stop: bool) -> None:
        self._close_port(send_stop)
        self._schedule_reopen(time.monotonic(), problem)

    def _check_health(self, now: float) -> None:
        # a board lost once ready is the link's 'lost' event; here only the handshake
        if self._serial is not None and not self.link.ready and not self.link.lost \
                and not self.link.silent \
                and now - self._opened_s > self.params['startup_delay'] + HANDSHAKE_GRACE_S:
            self.counters['silent_board'] += 1
            self._lost(f"no answer to the handshake on {self.params['port']}",
                       send_stop=True)

    def _on_lost(self, why: str) -> None:
        if why == LOST_SILENT:
            self.counters['silent_board'] += 1
            problem = ('board stopped answering (no byte of reply for '
                       f"{self.params['silence_tolerance'] + self.params['silent_timeout']:g}"
                       ' s, on the open port)')
        elif self._silent_since is not None:
            self.counters['garbled_board'] += 1
            problem = ('board stopped answering: no intelligible reply to a ping for '
                       f"{self.params['silent_timeout']:g} s (baud rate? line noise?)")
        else:
            self.counters['garbled_board'] += 1
            problem = (f'board answers, but not one of {MAX_BAD_REPLIES} replies in a row '
                       'parsed (baud rate? line noise?)')
        # try to stop the motors; the firmware's auto-stop is the backstop
        self._lost(problem, send_stop=True)

    def _on_event(self, event: LinkEvent, stamp) -> None:
        if event.kind == 'ready':
            if event.value != self.params['baud']:
                self.get_logger().warning(
                    f'board reports {event.value} baud, parameter baud is '
                    f"{self.params['baud']}")
            if self._silent_since is not None:
                self.counters['silences_ridden_out'] += 1
                self.get_logger().info(
                    f'motor board answers again after {event.t_s - self._silent_since:.2f} s '
                    'of silence (port kept open)')
            else:
                if self._ever_ready:
                    self.counters['reconnects'] += 1
                self.get_logger().info(f"motor board ready on {self.params['port']}")
            self._silent_since = None
            self._ever_ready = True
            self._backoff_s = BACKOFF_FIRST_S
            self._problem = ''
            # the next reading decides whether the board's counts went on
            self.tracker.reconnected(event.t_s)
            # whatever the board did before, it starts from a stop
            self._stop_now()
        elif event.kind == 'encoders':
            self._on_encoders(event, stamp)
        elif event.kind == 'silent':
            self._on_silent(event.t_s)
        elif event.kind == 'lost':
            self._on_lost(event.value)
        elif event.kind == 'timeout':
            self.get_logger().warning(f'no reply to {event.request} within '
                                      f"{self.params['reply_timeout']} s",
                                      throttle_duration_sec=2.0)
        elif event.kind == 'error':
            self._on_error(event)

    def _on_silent(self, t_s: float) -> None:
        # the link sends m 0 0 and pings; nothing is commanded until it answers
        self._silent_since = t_s
        self._problem = (f'board not answering ({self.max_silent} requests in a row without '
                         'a byte of reply): motors stopped, pinging it on the open port')
        self.get_logger().error(self._problem)
        self.limiter.reset()
        self._commanded = (0.0, 0.0)
        self._measured = (math.nan, math.nan)

    def _on_encoders(self, event: LinkEvent, stamp) -> None:
        left_raw, right_raw = event.value
        sent_s = event.t_s - event.rtt_s if event.rtt_s is not None else None
        try:
            state = self.tracker.update(event.t_s, left_raw, right_raw, sent_s=sent_s)
        except ImplausibleEncoderReading as exc:
            self.get_logger().warning(f'dropped a damaged encoder reply: {exc}',
                                      throttle_duration_sec=2.0)
            # read again now rather than leave a gap until the next control step
            self.link.request_encoders()
            return
        self._log_discontinuity()
        if state is not None:
            self._measured = (state.left_rad_s, state.right_rad_s)
            self._publish(state, stamp)

    def _log_discontinuity(self) -> None:
        note = self.tracker.take_discontinuity()
        if note is None:
            return
        to_rad = self.protocol.counts_to_angle_rad
        if note.kind == 'continued':
            self.get_logger().info(
                f'encoder counts went on across the {note.gap_s:.2f} s break: keeping '
                f'{note.counts[0]} {note.counts[1]} counts ({to_rad(note.counts[0]):.3f} '
                f'{to_rad(note.counts[1]):.3f} rad) turned meanwhile')
        elif note.kind == 'reset':
            self.get_logger().warning(
                f'the board reset its encoder counts (now {note.counts[0]} '
                f'{note.counts[1]}): wheel motion during the {note.gap_s:.2f} s break is '
                'lost; angles carry on from the last published ones')
        else:
            self.get_logger().warning(
                f'encoder counts jumped by {note.counts[0]} {note.counts[1]} and stayed '
                f'there (board restarted?): motion over the last {note.gap_s:.2f} s is '
                'lost; angles carry on from the last published ones')

    def _on_error(self, event: LinkEvent) -> None:
        error: Optional[MotorBoardError] = event.error
        retry = ', retrying' if event.retrying else ''
        self.get_logger().warning(f'bad reply to {event.request}: {error}{retry}',
                                  throttle_duration_sec=2.0)
        if event.request == MOTOR and isinstance(error, InvalidCommandReply) \
                and not event.retrying:
            # the board did not take our speeds, twice: do not let it run on old ones
            self._stop_now()

    def _publish(self, state, stamp) -> None:
        msg = JointState()
        msg.header.stamp = stamp.to_msg()
        msg.name = list(self.joint_names)
        msg.position = [state.left_rad, state.right_rad]
        msg.velocity = [state.left_rad_s, state.right_rad_s]
        self._js_pub.publish(msg)
        self.counters['joint_states_published'] += 1

    # -- diagnostics and shutdown --------------------------------------------------

    def _diagnose(self) -> Tuple[bytes, str, dict]:
        stats = self.link.stats
        failures = (stats.timeouts, stats.errors, self.tracker.stats.rejected)
        new_failures = failures != self._diag_last
        self._diag_last = failures
        if self._serial is None:
            level, message = ERROR, f'disconnected: {self._problem}'
        elif self.link.silent:
            level, message = ERROR, self._problem
        elif not self.link.ready:
            level, message = ERROR, 'port open, waiting for the board to answer'
        elif new_failures:
            level, message = WARN, 'board answering, with timeouts or bad replies'
        else:
            level, message = OK, 'board answering'
        age = (math.inf if self._last_command_s is None
               else time.monotonic() - self._last_command_s)
        values = {
            'port': self.params['port'],
            'state': ('ready' if self.link.ready else 'silent' if self.link.silent else
                      'connecting' if self._serial is not None else 'disconnected'),
            'round_trip_last_ms': stats.last_rtt_s * 1e3,
            'round_trip_mean_ms': stats.mean_rtt_s * 1e3,
            'round_trip_max_ms': stats.max_rtt_s * 1e3,
            'requests': stats.requests,
            'replies': stats.replies,
            'timeouts': stats.timeouts,
            'errors': stats.errors,
            'invalid_command_replies': stats.invalid_command_replies,
            'malformed_replies': stats.malformed_replies,
            'unexpected_replies': stats.unexpected_replies,
            'partial_replies': stats.partial_replies,
            'stray_bytes': stats.stray_bytes,
            'retries': stats.retries,
            'implausible_readings': self.tracker.stats.rejected,
            'counts_continued_after_reconnect': self.tracker.stats.continued,
            'counter_resets': self.tracker.stats.resets,
            'counter_jumps': self.tracker.stats.jumps,
            'commanded_left_rad_s': self._commanded[0],
            'commanded_right_rad_s': self._commanded[1],
            'measured_left_rad_s': self._measured[0],
            'measured_right_rad_s': self._measured[1],
            'command_age_s': age,
        }
        values.update(self.counters)
        return level, message, values

    def close(self) -> None:
        """Stop the motors (``m 0 0`` written and drained) and close the port."""
        if self._serial is not None:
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
