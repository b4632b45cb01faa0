"""
``gyro_driver``: the CruizCore R1001E serial driver.

Reads the device's 8-byte packet stream with pyserial in reads that never block (the
port has ``timeout=0`` and a read takes only what is waiting). The read runs when bytes
arrive (``wake_on_data``: a helper thread ``select``s on the port, then reads, parses
and publishes) and from a ``read_rate`` timer that also reopens a lost port; the two,
and the ``~/reset`` service, take one lock around the port and the parser. It publishes

* ``imu/data_raw`` (sensor_msgs/Imu): ``angular_velocity.z`` with its variance;
  orientation and linear acceleration marked unknown (covariance[0] = -1);
* ``imu/data``: the same plus the device's integrated yaw as orientation, unwrapped so
  that it is continuous across the device's angle wrap;
* ``/diagnostics`` at 1 Hz: packet rate, checksum failures, bytes skipped, resyncs,
  reconnects, age of the last packet, the angle's wrap period (detected or given) and
  the jumps of the angle that its rate did not explain (a WARN for a while after one).

The device's angle wrap is undocumented (+/-180 deg or the int16 +/-327.68 deg): by
default (``angle_wrap_deg`` 0) it is found from the rate at the first wrap
(:mod:`navkf_ros.devices.angle_unwrap`).

Service ``~/reset`` (std_srvs/Trigger) sends ``$MIB,RESET*87``. When the port cannot be
opened, vanishes or goes silent, the node says so once, retries with a backoff capped at
1 s and resumes by itself. The port is a :class:`~navkf_ros.devices.serial_port.SerialPort`,
opened and read as motor_bridge reads its own. The protocol and its sign are documented in
``navkf_ros/devices/cruizcore.py`` and ``doc/protocols/cruizcore.md``.
"""

from __future__ import annotations

import math
import select
import sys
import threading
import time
from typing import Any, Dict, List, Optional, Tuple

from navkf_ros.devices.cruizcore import (
    build_config, build_reset, SUPPORTED_BAUDS, SUPPORTED_RATES_HZ, TERMINATORS)
from navkf_ros.devices.cruizcore_host import CruizCoreHost, HostSample
from navkf_ros.devices.serial_port import Backoff, PortFailed, PortUnavailable, SerialPort
from navkf_ros.nodes.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from navkf_ros.nodes.messages import yaw_quaternion
from navkf_ros.nodes.parameters import declare_parameters, non_empty, ParamSpec
from navkf_ros.nodes.qos import default_qos, OVERRIDABLE
from navkf_ros.nodes.qos_watch import WatchedNode
from navkf_ros.nodes.runner import run_node, steady_clock
from navkf_ros.nodes.shared_parameters import frame_prefix_spec, prefixed_frames
from rclpy.time import Time
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

#: Variance put on the axes a yaw-only gyro does not measure (x/y rate, roll/pitch).
UNMEASURED_VARIANCE = 1e6
#: No packet for this long is an ERROR in the diagnostics.
NO_PACKET_ERROR_S = 0.5
#: A packet rate below this fraction of ``rate_hz`` is a WARN.
LOW_RATE_FRACTION = 0.8
#: After ``~/reset`` the device pauses its output; silence then is expected, not an error.
RESET_GRACE_S = 1.5
#: Retry schedule when the port is missing or silent (the cap bounds recovery time).
BACKOFF_INITIAL_S = 0.1
BACKOFF_MAX_S = 1.0
#: The diagnostics WARN for this long after an angle jump the rate did not explain.
JUMP_WARN_S = 10.0


def _jump_text(jump: Any) -> str:
    return (f'angle jump of {jump.step_deg:.2f} deg in {jump.interval_s:.3f} s not explained '
            f'by the rate (which says {jump.expected_deg:.2f} deg)')


def _check_wrap(value: Any) -> Optional[str]:
    if 0.0 < value < 1.0:
        return 'must be 0 (automatic) or >= 1'
    return None


PARAMS = [
    ParamSpec('port', '/dev/ttyUSB0', 'Serial device of the gyro (a USB-serial adapter)',
              check=non_empty),
    ParamSpec('baud', 115200, 'Serial baud rate, 8N1', 'baud', choices=list(SUPPORTED_BAUDS)),
    ParamSpec('rate_hz', 100, "Device's output rate (and the rate sent by configure_device)",
              'Hz', choices=list(SUPPORTED_RATES_HZ)),
    ParamSpec('frame_id', 'imu_link', 'frame_id of the published Imu messages',
              check=non_empty),
    frame_prefix_spec(),
    ParamSpec('invert', True,
              "Negate the device's clockwise-positive rate and angle (true gives REP 103 "
              'counter-clockwise-positive yaw)'),
    ParamSpec('scale', 1.0, 'Scale-factor correction applied to rate and yaw',
              min_value=0.5, max_value=2.0),
    ParamSpec('angle_wrap_deg', 0.0,
              '0: the wrap period of the device angle (360 or 655.36 deg) is detected from '
              "the packets' rate at the first wrap; > 0: the angle is known to wrap over "
              '[-angle_wrap_deg, angle_wrap_deg) and the yaw is unwrapped with period '
              '2*angle_wrap_deg', 'deg', min_value=0.0, max_value=327.68,
              check=_check_wrap),
    ParamSpec('yaw_rate_variance', math.radians(0.05) ** 2,
              'Variance of angular_velocity.z (angular_velocity_covariance[8])', '(rad/s)^2',
              min_value=0.0, exclusive_min=True, max_value=1.0),
    ParamSpec('yaw_variance', math.radians(1.0) ** 2,
              'Variance of the yaw in imu/data (orientation_covariance[8])', 'rad^2',
              min_value=0.0, exclusive_min=True, max_value=10.0),
    ParamSpec('configure_device', False,
              'Send $MIA,I,B,<baud>,R,<rate_hz>,D,Y,N (integer format, stream on, not saved '
              'to flash) each time the port is opened'),
    ParamSpec('reset_on_start', False,
              'Send $MIB,RESET when the port is first opened (the unit must be still)'),
    ParamSpec('command_terminator', 'cr', "Bytes after a command's *hh checksum",
              choices=sorted(TERMINATORS)),
    ParamSpec('read_rate', 10.0,
              'How often the port is polled (reopening a lost port, the silence check, what '
              'is waiting); with wake_on_data the reads happen as bytes arrive and this is '
              'only the safety net (each poll is a wake-up: 10 Hz); without it, the read '
              'rate: set 2 x the device rate or more', 'Hz',
              min_value=10.0, max_value=1000.0),
    ParamSpec('wake_on_data', True,
              'Read when bytes arrive: a helper thread waits on the port with select and '
              'reads, parses and publishes them (one lock with the timer and ~/reset). '
              'False: poll only, at read_rate'),
    ParamSpec('reopen_timeout', 1.0,
              'Reopen the port when no byte arrived for this long (catches a device that '
              'was replaced behind the same path)', 's', min_value=0.1, max_value=60.0),
]


class GyroDriver(WatchedNode):
    """The CruizCore gyro driver node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('gyro_driver')
        self._params = prefixed_frames(declare_parameters(self, PARAMS), self.get_namespace(),
                                       ('frame_id',))
        p = self._params
        self._check_rate_vs_baud(p['rate_hz'], p['baud'])
        self._port_name: str = p['port']
        self._terminator = TERMINATORS[p['command_terminator']]
        self._host = CruizCoreHost(p['rate_hz'], p['invert'], p['scale'], p['angle_wrap_deg'])
        self._raw_template = self._make_template(orientation=False)
        self._data_template = self._make_template(orientation=True)

        # REP 2003: a driver publishes with the system default profile
        self._pub_raw = self.create_publisher(Imu, 'imu/data_raw', default_qos(50),
                                              qos_overriding_options=OVERRIDABLE)
        self._pub_data = self.create_publisher(Imu, 'imu/data', default_qos(50),
                                               qos_overriding_options=OVERRIDABLE)
        self._srv_reset = self.create_service(Trigger, '~/reset', self._on_reset)

        self._port = SerialPort(p['port'], p['baud'])
        self._backoff = Backoff(BACKOFF_INITIAL_S, BACKOFF_MAX_S)
        self._next_open_s = 0.0
        self._opened_once = False
        self._had_data = False
        self._reconnects = 0
        self._problem: Optional[str] = None  # logged once until the link is healthy again
        self._last_byte_s = 0.0
        self._last_packet_s: Optional[float] = None
        self._reset_until_s = -math.inf
        self._resets_sent = 0
        self._diag_last: Tuple[float, int] = (time.monotonic(), 0)
        self._period_logged: Optional[float] = self._host.unwrapper.period_deg
        self._jumps_logged = 0

        self._diag = DiagnosticsPublisher(self, hardware_id=f'CruizCore R1001E on {p["port"]}')
        self._diag.add('gyro', self._diagnostics)
        # Serial reads on a steady clock: with use_sim_time and no /clock they must not stall.
        self._io_lock = threading.Lock()   # the port, the parser, their counters
        self._timer = self.create_timer(1.0 / p['read_rate'], self._tick_locked,
                                        clock=steady_clock())
        self._wake_stop = threading.Event()
        self._wake_errors = 0
        self._wake_thread: Optional[threading.Thread] = None
        if p['wake_on_data']:
            self._wake_thread = threading.Thread(
                target=self._wake_loop, name='gyro_driver_wake', daemon=True)
            self._wake_thread.start()
        self.get_logger().info(
            f"gyro_driver: {p['port']} at {p['baud']} baud, {p['rate_hz']} Hz, "
            f"invert={p['invert']}, frame '{p['frame_id']}'")
        self._tick_locked()

    # -- parameters and messages -----------------------------------------------------
    def _check_rate_vs_baud(self, rate_hz: int, baud: int) -> None:
        # The vendor's rule (medium confidence): > 25 Hz needs >= 9600, > 50 Hz >= 19200.
        need = 19200 if rate_hz > 50 else (9600 if rate_hz > 25 else 0)
        if baud < need:
            self.get_logger().warn(
                f'rate_hz {rate_hz} at {baud} baud: the device family documents >= {need} '
                'baud for this rate; expect a lower packet rate')

    def _make_template(self, orientation: bool) -> Imu:
        msg = Imu()
        msg.header.frame_id = self._params['frame_id']
        big = UNMEASURED_VARIANCE
        msg.angular_velocity_covariance = [big, 0.0, 0.0, 0.0, big, 0.0,
                                           0.0, 0.0, self._params['yaw_rate_variance']]
        msg.linear_acceleration_covariance = [-1.0] + [0.0] * 8
        if orientation:
            msg.orientation_covariance = [big, 0.0, 0.0, 0.0, big, 0.0,
                                          0.0, 0.0, self._params['yaw_variance']]
        else:
            msg.orientation_covariance = [-1.0] + [0.0] * 8
        return msg

    def _publish(self, sample: HostSample) -> None:
        # A sample is stamped a little before its arrival; under use_sim_time before the
        # first /clock the ROS clock reads 0, and a stamp cannot go below it.
        # imu/data first: ekf_node's default input (gyro_input 'angle') does not wait for
        # the imu/data_raw publish (its cost: doc/benchmarks.md, latency).
        stamp = Time(nanoseconds=max(0, sample.stamp_ns)).to_msg()
        data = Imu()
        data.header.stamp = stamp
        data.header.frame_id = self._data_template.header.frame_id
        data.angular_velocity.z = sample.rate_rad_s
        data.orientation = yaw_quaternion(sample.yaw_rad)
        data.angular_velocity_covariance = self._data_template.angular_velocity_covariance
        data.orientation_covariance = self._data_template.orientation_covariance
        data.linear_acceleration_covariance = \
            self._data_template.linear_acceleration_covariance
        self._pub_data.publish(data)

        raw = Imu()
        raw.header = data.header
        raw.angular_velocity.z = sample.rate_rad_s
        raw.angular_velocity_covariance = self._raw_template.angular_velocity_covariance
        raw.orientation_covariance = self._raw_template.orientation_covariance
        raw.linear_acceleration_covariance = self._raw_template.linear_acceleration_covariance
        self._pub_raw.publish(raw)

    # -- the link ------------------------------------------------------------------------
    def _report(self, text: str) -> None:
        """Log a link problem once; repeats of the same episode go to debug."""
        if self._problem is None:
            self.get_logger().warn(f'{text}; retrying every <= {BACKOFF_MAX_S:g} s')
        else:
            self.get_logger().debug(text)
        self._problem = text

    def _try_open(self, now_s: float) -> None:
        if now_s < self._next_open_s:
            return
        try:
            self._port.connect()
        except PortUnavailable as exc:
            self._report(str(exc))
            self._next_open_s = now_s + self._backoff.next_delay()
            return
        # Bytes queued before we opened are stale: stamping them now would lie.
        self._port.discard_input()
        self._host.reset_link()
        self._last_byte_s = now_s
        if self._problem is None:
            self.get_logger().info(f'opened {self._port_name}')
        else:
            self.get_logger().debug(f'opened {self._port_name}')
        if self._params['configure_device']:
            self._write(build_config('I', self._params['baud'], self._params['rate_hz'], 'D',
                                     True, False, self._terminator), 'configuration')
        if self._params['reset_on_start'] and not self._opened_once:
            self._send_reset()
        self._opened_once = True

    def _close(self) -> None:
        self._port.close()

    def _lost(self, text: str, now_s: float) -> None:
        self._close()
        self._report(text)
        self._next_open_s = now_s + self._backoff.next_delay()

    def _write(self, data: bytes, what: str) -> bool:
        if not self._port.is_open:
            return False
        try:
            written = self._port.write(data)
        except PortFailed as exc:
            self.get_logger().warn(f'writing the {what} command failed: {exc}')
            return False
        if written != len(data):
            self.get_logger().warn(f'{what} command: only {written} of {len(data)} bytes sent')
            return False
        return True

    def _send_reset(self) -> bool:
        ok = self._write(build_reset(self._terminator), 'reset')
        if ok:
            self._resets_sent += 1
            self._host.reset_yaw()
            self._reset_until_s = time.monotonic() + RESET_GRACE_S
            self.get_logger().info('sent $MIB,RESET*87; the yaw restarts from zero')
        return ok

    def _wake_loop(self) -> None:
        """
        Wait for bytes on the port and read them (helper thread, ``wake_on_data``).

        The read, the parsing and the publishing run here, under the lock the timer and
        ``~/reset`` take (rclpy's publish may be called from any thread). Handing the
        read to the executor instead (a guard condition, which rclpy's EventsExecutor
        does not support, or ``executor.create_task``) cost two more thread switches per
        packet and a handshake, so that unread bytes could not make this loop spin:
        measured, 40 % of the driver's CPU (doc/benchmarks.md#cpu). Reading here
        consumes the bytes, so the next ``select`` waits for new ones.
        """
        while not self._wake_stop.is_set():
            fd = self._port.fileno()
            if fd is None:
                self._wake_stop.wait(0.05)
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.1)
            except (OSError, ValueError):  # the port was closed under us
                self._wake_stop.wait(0.01)
                continue
            if ready and not self._wake_stop.is_set():
                try:
                    self._tick_locked()
                except Exception as exc:  # noqa: B902 - a bug must not end the reads
                    self._wake_errors += 1
                    self.get_logger().error(
                        f'reading in the wake thread failed ({self._wake_errors}): '
                        f'{type(exc).__name__}: {exc}', throttle_duration_sec=5.0)
                    self._wake_stop.wait(0.01)

    def _tick_locked(self) -> None:
        with self._io_lock:
            self._tick()

    def _tick(self) -> None:
        now_s = time.monotonic()
        if not self._port.is_open:
            self._try_open(now_s)
            if not self._port.is_open:
                return
        try:
            data = self._port.read()
        except PortFailed as exc:
            self._lost(f'{self._port_name} failed: {exc}', now_s)
            return
        if not data:
            silent_s = now_s - self._last_byte_s
            if silent_s > self._params['reopen_timeout'] and now_s >= self._reset_until_s:
                self._lost(f'no data from {self._port_name} for {silent_s:.1f} s', now_s)
            return
        self._last_byte_s = now_s
        samples = self._host.process(data, self.get_clock().now().nanoseconds)
        if not samples:
            return
        self._last_packet_s = now_s
        if self._problem is not None:
            if self._had_data:
                self._reconnects += 1
            self.get_logger().info(
                f'receiving from {self._port_name} again (reconnects: {self._reconnects})')
            self._problem = None
            self._backoff.reset()
        self._had_data = True
        for sample in samples:
            self._publish(sample)
        unwrapper = self._host.unwrapper
        if unwrapper.period_deg != self._period_logged or \
                unwrapper.unexplained_jumps != self._jumps_logged:
            self._log_unwrap()

    def _log_unwrap(self) -> None:
        unwrapper = self._host.unwrapper
        if unwrapper.period_deg != self._period_logged:
            self._period_logged = unwrapper.period_deg
            self.get_logger().info(
                f'the device angle wraps with a period of {unwrapper.period_deg:g} deg '
                '(detected from the rate at the first wrap)')
        if unwrapper.unexplained_jumps != self._jumps_logged:
            self._jumps_logged = unwrapper.unexplained_jumps
            self.get_logger().warn(f'{_jump_text(unwrapper.last_jump)}; the yaw follows the '
                                   f'rate over it (jumps so far: {self._jumps_logged})')

    # -- service and diagnostics ---------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        with self._io_lock:   # not between the wake thread's read and its parse
            return self._reset_response(response)

    def _reset_response(self, response: Trigger.Response) -> Trigger.Response:
        if not self._port.is_open:
            response.success = False
            response.message = f'{self._port_name} is not open'
        elif self._send_reset():
            response.success = True
            response.message = 'sent $MIB,RESET*87 (the unit must be still while it resets)'
        else:
            response.success = False
            response.message = 'writing the reset command failed'
        return response

    def _diagnostics(self) -> Tuple[int, str, Dict[str, Any]]:
        with self._io_lock:   # the counters as one read left them
            return self._diagnostics_now()

    def _diagnostics_now(self) -> Tuple[int, str, Dict[str, Any]]:
        now = time.monotonic()
        counters = self._host.parser.counters()
        t_prev, packets_prev = self._diag_last
        dt = now - t_prev
        rate = (counters['packets'] - packets_prev) / dt if dt > 0 else 0.0
        self._diag_last = (now, counters['packets'])
        age = None if self._last_packet_s is None else now - self._last_packet_s
        expected = float(self._params['rate_hz'])
        values: Dict[str, Any] = {
            'port': self._port_name, 'port_open': self._port.is_open,
            'packet_rate_hz': rate, 'expected_rate_hz': expected,
            'packets': counters['packets'], 'checksum_failures': counters['checksum_failures'],
            'bytes_skipped': counters['bytes_skipped'], 'resyncs': counters['resyncs'],
            'reconnects': self._reconnects, 'resets_sent': self._resets_sent,
            'last_packet_age_s': math.inf if age is None else age,
        }
        values.update(self._unwrap_values())
        resetting = now < self._reset_until_s
        if not self._port.is_open:
            level, message = ERROR, self._problem or f'{self._port_name} not open'
        elif age is None or age > NO_PACKET_ERROR_S:
            level = WARN if resetting else ERROR
            message = ('device resetting' if resetting else
                       'no packet yet' if age is None else f'no packet for {age:.1f} s')
        elif rate < LOW_RATE_FRACTION * expected:
            level, message = WARN, f'packet rate {rate:.1f} Hz < 80 % of {expected:g} Hz'
        else:
            level, message = OK, f'{rate:.1f} packets/s'
        jump = self._host.unwrapper.last_jump
        if level == OK and jump is not None and \
                self.get_clock().now().nanoseconds - jump.stamp_ns < JUMP_WARN_S * 1e9:
            level, message = WARN, _jump_text(jump)
        return level, message, values

    def _unwrap_values(self) -> Dict[str, Any]:
        unwrapper = self._host.unwrapper
        period = unwrapper.period_deg
        if not unwrapper.automatic:
            how = f'{period:g} (angle_wrap_deg)'
        elif period is None:
            how = 'not detected yet (no wrap seen)'
        else:
            how = f'{period:g} (detected)'
        return {'angle_wrap_period_deg': how, 'angle_wraps': unwrapper.wraps,
                'unexplained_angle_jumps': unwrapper.unexplained_jumps}

    def close(self) -> None:
        """Stop the wake thread and close the port (run_node calls it on every way out)."""
        self._wake_stop.set()
        if self._wake_thread is not None:
            self._wake_thread.join(timeout=1.0)
        with self._io_lock:
            self._close()


def main(args: Optional[List[str]] = None) -> int:
    """Run the gyro_driver node."""
    return run_node(GyroDriver, args)


if __name__ == '__main__':
    sys.exit(main())
