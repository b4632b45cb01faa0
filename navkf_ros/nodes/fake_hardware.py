"""
fake_hardware: the robot, simulated, on two pseudo-terminals.

Runs the simulator core in real time and puts the two devices on the wire at the byte
level: a CruizCore R1001E stream (the gyro emulator) behind the symlink ``gyro_port`` and
a ROSArduinoBridge motor board (the board emulator) behind ``motor_port``, so that
``gyro_driver`` and ``motor_bridge`` run unmodified against it. Publishes the true pose
on ``ground_truth/odom``.

The device loop runs in its own thread at ``loop_rate`` (a real device does not wait for
ROS callbacks); ROS only sees the ground-truth timer and the parameters. Fault injection
is by parameters that may be changed at run time (``gyro_corrupt_rate``,
``motor_corrupt_rate``, ``gyro_silent``, ``motor_silent``, ``gyro_connected``,
``motor_connected``): a disconnected port is closed and its symlink removed, as a pulled
USB adapter; reconnecting creates a new pty behind the same symlink.

The board runs the firmware's integer PID (``motor_firmware_pid``, on by default) with
the power-up gains ``motor_pid_gains`` on a motor model (``motor_full_pwm_speed``,
``motor_static_pwm``, then the wheel lag ``motor_time_constant`` and
``motor_max_accel``), and it resets whenever ``motor_bridge`` opens its port, as an
Arduino does: deaf for ``motor_boot_time``, counts zero, gains back to the power-up ones.

Two inputs act on the robot itself, as a safety test needs: ``~/estop`` (std_msgs/Bool,
reliable and transient local) is the contact of a physical emergency-stop button: true
cuts the motors' power (the board and its PID go on, the wheels run down to rest
whatever it commands), false restores it; remap it to ``estop`` to wire the button to
``motor_bridge`` too. ``~/push`` (geometry_msgs/Twist) is an external force: the base
rolls at that body velocity on top of what its motors do, for ``push_duration`` after
each message (a zero twist ends it), so a stopped robot can be seen moving.

The ``wiring_*`` parameters wire the robot wrong on purpose (``navkf_ros.sim.wiring``;
also at run time, by a parameter set), and the services ``~/floor_mark`` and
``~/floor_measure`` answer ``navkf_setup``'s floor measurements from the ground truth
(``--oracle``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import select
import threading
import time
from typing import Any, Dict, List, Optional

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from navkf_ros.core.kinematics import inverse_kinematics
from navkf_ros.devices.motor_board import (
    check_pid_gains, FIRMWARE_PID_GAINS, pid_gains_problem)
from navkf_ros.nodes.command_inputs import latched_qos
from navkf_ros.nodes.diagnostics import DiagnosticsPublisher, OK, WARN
from navkf_ros.nodes.messages import planar_odometry
from navkf_ros.nodes.parameters import (
    declare_parameters, non_empty, ParameterError, ParamSpec, validate_value)
from navkf_ros.nodes.qos_watch import WatchedNode
from navkf_ros.nodes.runner import run_node
from navkf_ros.nodes.shared_parameters import (
    encoder_specs, frame_specs, geometry_specs, pid_rate_spec, prefixed_frames)
from navkf_ros.sim.cruizcore_emulator import CruizCoreEmulator
from navkf_ros.sim.faults import ByteCorrupter
from navkf_ros.sim.gyro_model import GyroErrorModel
from navkf_ros.sim.motor_board_emulator import MotorBoardEmulator
from navkf_ros.sim.pty_device import PtyDevice, PtyDeviceError
from navkf_ros.sim.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
from navkf_ros.sim.wiring_faults import FloorOracle, WiredPlant, WiringFaults
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import Bool, Header
from std_srvs.srv import Trigger

_DEFAULT_ODOM = OdometryErrorModel()
_DEFAULT_GYRO = GyroErrorModel()
_DEFAULT_MOTOR = MotorModel()


RUNTIME_SPECS = [
    ParamSpec('gyro_corrupt_rate', 0.0, 'Probability that a gyro byte is corrupted',
              min_value=0.0, max_value=1.0, read_only=False),
    ParamSpec('motor_corrupt_rate', 0.0,
              'Probability that a byte of a motor-board reply is corrupted',
              min_value=0.0, max_value=1.0, read_only=False),
    ParamSpec('gyro_silent', False, 'Gyro sends nothing while true', read_only=False),
    ParamSpec('motor_silent', False, 'Motor board answers nothing while true',
              read_only=False),
    ParamSpec('gyro_connected', True,
              'False closes the gyro pty and removes its link (a pulled cable)',
              read_only=False),
    ParamSpec('motor_connected', True,
              'False closes the motor pty and removes its link (a pulled cable)',
              read_only=False),
]

SPECS = geometry_specs() + frame_specs() + [
    s for s in encoder_specs() if s.name == 'ticks_per_rev'] + [
    ParamSpec('gyro_port', '/tmp/navkf/gyro', 'Symlink created to the gyro pty',
              check=non_empty),
    ParamSpec('motor_port', '/tmp/navkf/motor', 'Symlink created to the motor-board pty',
              check=non_empty),
    ParamSpec('seed', 1, 'Seed of every random process (same seed, same errors)',
              min_value=0),
    pid_rate_spec(),
    ParamSpec('motor_baud', 57600, 'Baud the board reports for `b`', 'baud', min_value=1),
    ParamSpec('motor_reply_latency', 0.002, 'Board reply latency', 's',
              min_value=0.0, max_value=1.0),
    ParamSpec('motor_firmware_pid', True,
              "The board runs the firmware's integer PID (false: wheel speeds are exactly "
              "m's counts per frame, an ideal PID)"),
    ParamSpec('motor_pid_gains', list(FIRMWARE_PID_GAINS),
              "The board's PID gains [Kp, Kd, Ki, Ko] at power-up and after every reset",
              check=pid_gains_problem),
    ParamSpec('motor_full_pwm_speed', 20.0, 'Wheel speed at PWM 255 (motor no-load speed)',
              'rad/s', min_value=0.0, max_value=1000.0, exclusive_min=True),
    ParamSpec('motor_static_pwm', 0, 'PWM magnitudes below this do not turn a wheel', 'PWM',
              min_value=0, max_value=255),
    ParamSpec('motor_boot_time', 1.0,
              "The board's bootloader: deaf this long after every port open", 's',
              min_value=0.0, max_value=10.0),
    ParamSpec('gyro_rate_hz', 100, 'Gyro output rate at power-up', 'Hz',
              choices=[25, 50, 100]),
    ParamSpec('gyro_wrap_mode', 'pm180', 'How the gyro angle wraps: pm180 over [-180, 180) '
              'deg, int16 at the int16 limit (+/-327.68 deg)', choices=['int16', 'pm180']),
    ParamSpec('loop_rate', 500.0, 'Device loop rate (simulation advanced each pass)', 'Hz',
              min_value=50.0, max_value=5000.0),
    ParamSpec('sim_step', 0.001, 'Simulator internal integration step', 's',
              min_value=1e-5, max_value=0.02),
    ParamSpec('ground_truth_rate', 50.0, 'ground_truth/odom publication rate', 'Hz',
              min_value=1.0, max_value=1000.0),
    ParamSpec('push_duration', 0.5, 'How long one ~/push message pushes the robot', 's',
              min_value=0.0, max_value=60.0, exclusive_min=True),
    ParamSpec('publish_packet_times', False,
              'Publish the wall time of every gyro packet written on ~/gyro_packet_times '
              '(std_msgs/Header; for navkf_bench latency)'),
    # Odometry error model (navkf_ros.sim.simulator.OdometryErrorModel).
    ParamSpec('e_d', _DEFAULT_ODOM.e_d, 'True right/left wheel diameter ratio (UMBmark E_d)',
              min_value=0.5, max_value=2.0),
    ParamSpec('e_b', _DEFAULT_ODOM.e_b, 'True/nominal wheelbase ratio (UMBmark E_b)',
              min_value=0.5, max_value=2.0),
    ParamSpec('radius_scale', _DEFAULT_ODOM.radius_scale,
              'Mean true wheel radius / nominal', min_value=0.5, max_value=2.0),
    ParamSpec('slip_variance', _DEFAULT_ODOM.slip_variance_m2_per_m,
              "Variance of each wheel's ground travel noise per metre travelled", 'm^2/m',
              min_value=0.0, max_value=1.0),
    ParamSpec('motor_time_constant', _DEFAULT_MOTOR.time_constant_s,
              'Wheel speed loop first-order time constant', 's', min_value=0.0,
              max_value=5.0),
    ParamSpec('motor_max_accel', _DEFAULT_MOTOR.max_accel_rad_s2,
              'Wheel acceleration limit of the motors', 'rad/s^2', min_value=0.0,
              max_value=1e6, exclusive_min=True),
    # Gyro error model (navkf_ros.sim.gyro_model.GyroErrorModel).
    ParamSpec('gyro_bias', _DEFAULT_GYRO.bias_rad_s, 'Gyro turn-on bias', 'rad/s',
              min_value=-1.0, max_value=1.0),
    ParamSpec('gyro_bias_drift', _DEFAULT_GYRO.bias_drift_rad_s_per_sqrt_s,
              'Gyro bias random walk', 'rad/s/sqrt(s)', min_value=0.0, max_value=1.0),
    ParamSpec('gyro_noise', _DEFAULT_GYRO.rate_noise_std_rad_s,
              'Gyro white rate noise (std per sample)', 'rad/s', min_value=0.0,
              max_value=1.0),
    ParamSpec('gyro_scale_error', _DEFAULT_GYRO.scale_factor_error,
              'Gyro scale-factor error (0.005 = +0.5 %)', min_value=-0.5, max_value=0.5),
] + RUNTIME_SPECS

# Wiring mistakes on purpose (navkf_ros.sim.wiring_faults) and the floor oracle: issue 14.
#: the wiring parameters and the WiringFaults field each sets; they may change at run
#: time too (a robot rewired between tests; the counts and heading carry on, no jump)
WIRING_FIELDS = {
    'wiring_swap_motors': 'swap_motors', 'wiring_swap_encoders': 'swap_encoders',
    'wiring_reverse_motor': 'reverse_motor', 'wiring_reverse_encoder': 'reverse_encoder',
    'wiring_invert_gyro': 'invert_gyro', 'wiring_ticks_per_rev': 'true_ticks_per_rev',
}
WIRING_SPECS = [
    ParamSpec('wiring_swap_motors', False, "The two motors on each other's board channel",
              read_only=False),
    ParamSpec('wiring_swap_encoders', False,
              "The two encoders on each other's board channel", read_only=False),
    ParamSpec('wiring_reverse_motor', '', "This wheel's motor leads swapped ('' none)",
              choices=['', 'left', 'right'], read_only=False),
    ParamSpec('wiring_reverse_encoder', '', "This wheel's encoder A/B swapped ('' none)",
              choices=['', 'left', 'right'], read_only=False),
    ParamSpec('wiring_invert_gyro', False, 'The gyro mounted upside down', read_only=False),
    ParamSpec('wiring_ticks_per_rev', 0.0,
              "The encoders' real counts per wheel turn (0: ticks_per_rev)", 'counts/rev',
              min_value=0.0, read_only=False),
    ParamSpec('floor_position_std', 0.0,
              'Reading error of a position measured on the floor (~/floor_measure)', 'm',
              min_value=0.0, max_value=1.0),
    ParamSpec('floor_angle_std', 0.0,
              'Reading error of an angle read off the floor mark (~/floor_measure)', 'rad',
              min_value=0.0, max_value=1.0),
]
SPECS += WIRING_SPECS


class _Port:
    """One emulated device behind a pty: its link, its emulator and its faults."""

    def __init__(self, name: str, link_path: str, corrupter: ByteCorrupter,
                 detect_open: bool = False) -> None:
        self.name = name
        self.device = PtyDevice(link_path, detect_open=detect_open)
        self.corrupter = corrupter
        self.bytes_out = 0
        self.bytes_in = 0
        self.losses = 0

    def set_connected(self, connected: bool) -> None:
        if connected and not self.device.is_open:
            self.device.reappear()
        elif not connected and self.device.is_open:
            self.device.vanish()
            self.losses += 1

    def send(self, data: bytes) -> None:
        if data and self.device.is_open:
            self.bytes_out += self.device.write(self.corrupter.apply(data))

    def receive(self) -> bytes:
        data = self.device.read()
        self.bytes_in += len(data)
        return data


class FakeHardware(WatchedNode):
    """The simulated robot: simulator core + gyro and motor-board emulators on ptys."""

    def __init__(self) -> None:
        super().__init__('fake_hardware')
        self._params = prefixed_frames(declare_parameters(self, SPECS), self.get_namespace())
        p = self._params
        self._lock = threading.Lock()
        try:
            geometry = RobotGeometry(p['wheel_radius'], p['wheel_separation'],
                                     p['ticks_per_rev'])
            errors = OdometryErrorModel(p['e_d'], p['e_b'], p['radius_scale'],
                                        p['slip_variance'])
            motor = MotorModel(p['motor_time_constant'], p['motor_max_accel'])
            gyro_errors = GyroErrorModel(p['gyro_bias'], p['gyro_bias_drift'],
                                         p['gyro_noise'], p['gyro_scale_error'])
            self.sim = RobotSimulator(geometry, motor, errors, seed=p['seed'],
                                      step_s=p['sim_step'])
            self.gyro = CruizCoreEmulator(gyro_errors, rate_hz=p['gyro_rate_hz'],
                                          seed=p['seed'], wrap_mode=p['gyro_wrap_mode'])
            self.wired = WiredPlant(self.sim, WiringFaults(**{
                field: p[name] for name, field in WIRING_FIELDS.items()}), p['ticks_per_rev'])
            self.oracle = FloorOracle(p['floor_position_std'], p['floor_angle_std'],
                                      p['seed'] + 303)
            self.board = MotorBoardEmulator(
                self.wired, p['ticks_per_rev'], pid_rate_hz=p['pid_rate'],
                reply_latency_s=p['motor_reply_latency'], baud=p['motor_baud'],
                seed=p['seed'], boot_s=p['motor_boot_time'],
                firmware_pid=p['motor_firmware_pid'],
                pid_gains=check_pid_gains(p['motor_pid_gains']),
                full_pwm_speed_rad_s=p['motor_full_pwm_speed'],
                static_pwm=p['motor_static_pwm'])
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        try:
            self.gyro_port = _Port('gyro', p['gyro_port'],
                                   ByteCorrupter(p['gyro_corrupt_rate'], p['seed'] + 101))
            # the board resets when its port is opened (an inotify watch on the pty tells)
            self.motor_port = _Port('motor', p['motor_port'],
                                    ByteCorrupter(p['motor_corrupt_rate'], p['seed'] + 202),
                                    detect_open=True)
        except (OSError, PtyDeviceError) as exc:
            self.close()
            raise ParameterError(f'cannot create the device links: {exc}') from exc
        self._apply_runtime({s.name: p[s.name] for s in RUNTIME_SPECS})
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._gt_pub = self.create_publisher(Odometry, 'ground_truth/odom', 10)
        self._packet_pub = None
        if p['publish_packet_times']:
            self._packet_pub = self.create_publisher(Header, '~/gyro_packet_times', 100)
        self._packets_written = 0
        self.create_timer(1.0 / p['ground_truth_rate'], self._publish_ground_truth)
        self._push_until_s: Optional[float] = None
        self._power_cuts = 0
        self._pushes = 0
        self.create_subscription(Bool, '~/estop', self._on_estop, latched_qos())
        self.create_subscription(Twist, '~/push', self._on_push, 10)
        self.create_service(Trigger, '~/floor_mark', self._on_floor_mark)
        self.create_service(Trigger, '~/floor_measure', self._on_floor_measure)
        self._diag = DiagnosticsPublisher(self)
        self._diag.add('devices', self._diag_status)
        self._running = True
        self._loop_error: Optional[str] = None
        self._thread = threading.Thread(target=self._device_loop, name='devices', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"gyro on {p['gyro_port']} -> {self.gyro_port.device.slave_name}, "
            f"motor board on {p['motor_port']} -> {self.motor_port.device.slave_name}, "
            f"seed {p['seed']}")

    # -- faults ---------------------------------------------------------------------
    def _apply_runtime(self, values: Dict[str, Any]) -> None:
        with self._lock:
            if 'gyro_corrupt_rate' in values:
                self.gyro_port.corrupter.rate = values['gyro_corrupt_rate']
            if 'motor_corrupt_rate' in values:
                self.motor_port.corrupter.rate = values['motor_corrupt_rate']
            if 'gyro_silent' in values:
                self.gyro.silent = values['gyro_silent']
            if 'motor_silent' in values:
                self.board.no_reply = values['motor_silent']
            if 'gyro_connected' in values:
                self.gyro_port.set_connected(values['gyro_connected'])
            if 'motor_connected' in values:
                self.motor_port.set_connected(values['motor_connected'])

    def _on_estop(self, msg: Bool) -> None:
        """Take the button's contact: true cuts the motors' power."""
        with self._lock:
            was_on = self.sim.motor_power
            self.sim.set_motor_power(not msg.data)
        if was_on == msg.data:
            self._power_cuts += int(msg.data)
            self.get_logger().warning('emergency stop button: motor power ' +
                                      ('CUT' if msg.data else 'restored'))

    def _on_push(self, msg: Twist) -> None:
        """Push the base at a body velocity for push_duration (zero: stop pushing)."""
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().warning(f'~/push ignored: not finite ({v}, {w})')
            return
        p = self._params
        left, right = inverse_kinematics(v, w, p['wheel_radius'], p['wheel_separation'])
        with self._lock:
            self.sim.set_push(left, right)
            pushing = v != 0.0 or w != 0.0
            self._push_until_s = self.sim.time_s + p['push_duration'] if pushing else None
        self._pushes += int(pushing)
        self.get_logger().warning(f'fault injection: pushed at {v:g} m/s, {w:g} rad/s')

    def _on_set_parameters(self, params: List[Any]) -> SetParametersResult:
        runtime = {s.name: s for s in RUNTIME_SPECS + WIRING_SPECS if not s.read_only}
        values = {}
        for param in params:
            spec = runtime.get(param.name)
            if spec is None:
                return SetParametersResult(
                    successful=False, reason=f'{param.name} cannot change at run time')
            try:
                values[param.name] = validate_value(spec, param.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        wiring = {WIRING_FIELDS[k]: v for k, v in values.items() if k in WIRING_FIELDS}
        if wiring:
            try:
                faults = dataclasses.replace(self.wired.faults, **wiring)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            with self._lock:
                self.wired.rewire(faults)
        self._apply_runtime(values)
        for name, value in values.items():
            self.get_logger().warning(f'fault injection: {name} = {value}')
        return SetParametersResult(successful=True)

    # -- the device loop ------------------------------------------------------------
    def _device_loop(self) -> None:
        period = 1.0 / self._params['loop_rate']
        t0 = time.monotonic()
        try:
            while self._running:
                fds = [port.device.fileno() for port in (self.gyro_port, self.motor_port)
                       if port.device.is_open]
                with self._lock:
                    t = time.monotonic() - t0
                    self._service(t)
                try:
                    select.select(fds, [], [], period)
                except (OSError, ValueError):
                    time.sleep(period)  # a port vanished between the lists
        except Exception as exc:  # noqa: B902 - report any simulator fault, then stop
            self._loop_error = repr(exc)
            self.get_logger().error(f'device loop stopped: {exc!r}')

    def _service(self, t: float) -> None:
        sim = self.sim
        if t > sim.time_s:
            sim.advance(t - sim.time_s)
        if self._push_until_s is not None and sim.time_s >= self._push_until_s:
            sim.set_push(0.0, 0.0)
            self._push_until_s = None
        command = self.motor_port.receive()
        if self.motor_port.device.is_open and self.motor_port.device.take_opened():
            self.board.power_cycle(t)
        if command:
            self.board.feed(command, t)
        self.motor_port.send(self.board.tick(t))
        host = self.gyro_port.receive()
        if host:
            self.gyro.feed(host, t)
        # The true heading, not a rate: the emulator integrates its changes exactly, however
        # uneven this loop's passes are (CruizCoreEmulator.step_to_yaw).
        packets = self.gyro.step_to_yaw(t, self.wired.gyro_yaw(sim.gyro_truth.yaw_rad))
        wall_ns = time.time_ns()   # before the write: the driver may read the bytes at once
        self.gyro_port.send(packets)
        if self._packet_pub is not None and packets and self.gyro_port.device.is_open:
            for _ in range(len(packets) // 8):
                self._packets_written += 1
                stamp = Header(frame_id=str(self._packets_written))
                stamp.stamp.sec, stamp.stamp.nanosec = divmod(wall_ns, 1_000_000_000)
                self._packet_pub.publish(stamp)

    # -- ROS side -------------------------------------------------------------------
    def _publish_ground_truth(self) -> None:
        with self._lock:
            pose = self.sim.pose
            v, w = self.sim.twist
        msg = planar_odometry(self.get_clock().now().to_msg(), self._params['odom_frame'],
                              self._params['base_frame'], pose.x, pose.y, pose.yaw, v, w)
        self._gt_pub.publish(msg)

    def _on_floor_mark(self, _request, response):
        """Put the floor mark under the robot (its true pose now)."""
        with self._lock:
            self.oracle.mark(self.sim.pose)
        response.success, response.message = True, 'marked'
        return response

    def _on_floor_measure(self, _request, response):
        """Answer what a person measures: JSON x, y [m], yaw_deg in the mark's frame."""
        with self._lock:
            if not self.oracle.marked:
                response.success, response.message = False, 'no mark: call ~/floor_mark'
                return response
            x, y, yaw = self.oracle.measure(self.sim.pose)
        response.success = True
        response.message = json.dumps({'x': x, 'y': y, 'yaw_deg': math.degrees(yaw)})
        return response

    def _diag_status(self):
        with self._lock:
            values = {
                'sim_time_s': self.sim.time_s,
                'gyro_packets_sent': self.gyro.packets_sent,
                # the truth, for evaluating navkf_setup gyro (REP 103 sense)
                'gyro_true_bias_deg_h': math.degrees(self.gyro.sensor.bias_rad_s) * 3600.0,
                'gyro_bytes_corrupted': self.gyro_port.corrupter.corrupted,
                'gyro_connected': self.gyro_port.device.is_open,
                'motor_commands_received': self.board.commands_received,
                'motor_bytes_corrupted': self.motor_port.corrupter.corrupted,
                'motor_connected': self.motor_port.device.is_open,
                'motor_auto_stops': self.board.auto_stops,
                'motor_resets': self.board.power_cycles,
                'motor_pid_gains': ':'.join(str(g) for g in self.board.pid_gains),
                'motor_pwm': ' '.join(str(v) for v in self.board.pwm),
                'motor_power': self.sim.motor_power,
                'motor_power_cuts': self._power_cuts,
                'pushes': self._pushes,
                'pushing': self._push_until_s is not None,
            }
        if self._loop_error:
            return WARN, f'device loop stopped: {self._loop_error}', values
        return OK, 'simulating', values

    def close(self) -> None:
        """Stop the device loop and remove both links."""
        self._running = False
        thread = getattr(self, '_thread', None)
        if thread is not None:
            thread.join(timeout=2.0)
        for name in ('gyro_port', 'motor_port'):
            port = getattr(self, name, None)
            if port is not None:
                port.device.close()


def main(args=None) -> int:
    """Run the fake_hardware node."""
    return run_node(FakeHardware, args)
