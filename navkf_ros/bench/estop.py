"""
Stopping distance and time of motor_bridge's emergency stop, on the simulated clock.

The bridge's real decisions (``MotorBridgeLogic`` with its ``CommandGate``) on the real
link and codec drive the ROSArduinoBridge firmware emulator and the simulator's motor
model, all stepped on one simulated clock (no DDS, no pty, no scheduling noise): drive
straight at each of ``--speeds``, latch the stop, and report when the wheels are at rest
(the robot slower than ``--rest-speed``) and how far it rolled, next to what the motors'
deceleration alone allows (``w0 / a`` and ``w0^2 / 2a``). Then the dead-man switch: the
heartbeat stops, and the time to the first ``m 0 0`` is reported. The real-time figure
(processes, DDS, ground truth) is ``test/test_estop_fake_hardware.py``; both are in
doc/safety.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import List, Optional, Tuple

from navkf_ros.devices.command_gate import CommandGate
from navkf_ros.devices.command_mux import CommandMux, default_inputs
from navkf_ros.devices.emergency_stop import EmergencyStop
from navkf_ros.devices.motor_board import ROSArduinoBridgeProtocol
from navkf_ros.devices.motor_bridge_logic import BridgeSettings, MotorBridgeLogic
from navkf_ros.sim.motor_board_emulator import MotorBoardEmulator
from navkf_ros.sim.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)

#: the simulated clock's step [s]
DT_S = 0.001


@dataclasses.dataclass(frozen=True)
class StopFigure:
    """One stop: the speed before it, the time and distance to rest, the motors' bound."""

    wheel_speed_rad_s: float
    speed_m_s: float
    time_s: float
    distance_m: float
    brake_time_s: float
    brake_distance_m: float


class SimulatedBridge:
    """motor_bridge's logic wired to the emulated board, stepped on a simulated clock."""

    def __init__(self, ticks_per_rev: int = 1320, pid_rate_hz: float = 30.0,
                 motor: MotorModel = MotorModel(), radius_m: float = 0.033,
                 max_wheel_speed: float = 15.0, heartbeat_s: float = 0.0) -> None:
        self.plant = RobotSimulator(RobotGeometry(radius_m, 0.16, ticks_per_rev), motor,
                                    OdometryErrorModel.ideal(), seed=0)
        self.board = MotorBoardEmulator(self.plant, ticks_per_rev, pid_rate_hz,
                                        reply_latency_s=0.002, boot_s=0.0)
        protocol = ROSArduinoBridgeProtocol(ticks_per_rev, pid_rate_hz)
        settings = BridgeSettings(
            port='simulated', baud=57600, wheel_radius=radius_m, wheel_separation=0.16,
            wheel_speed_limit=2.0 * max_wheel_speed, max_wheel_speed=max_wheel_speed,
            max_wheel_accel=30.0, command_timeout=0.5, poll_rate=30.0, startup_delay=0.1,
            reply_timeout=0.1, silence_tolerance=0.5, silent_timeout=1.0)
        gate = CommandGate(CommandMux(default_inputs(settings.command_timeout)),
                           EmergencyStop(heartbeat_s, t_s=0.0))
        self.logic = MotorBridgeLogic(protocol, settings, gate=gate)
        self.t_s = 0.0
        self._received = b''
        self._next_control_s = 0.0
        self.logic.on_port_opened(0.0)

    def run(self, duration_s: float, wheels: Optional[Tuple[float, float]] = None,
            heartbeat: bool = False) -> None:
        """Run for ``duration_s``, commanding ``wheels`` (and a heartbeat) every step."""
        logic = self.logic
        period_s = 1.0 / logic.settings.poll_rate
        for _ in range(int(round(duration_s / DT_S))):
            self.t_s += DT_S
            self.plant.advance(DT_S)
            if logic.link.ready and self.t_s >= self._next_control_s:
                self._next_control_s = self.t_s + period_s
                if heartbeat:
                    logic.emergency_stop(self.t_s, 'heartbeat', stop=False, from_topic=True)
                if wheels is not None:
                    logic.wheel_command(list(wheels), self.t_s)
                logic.control_step(self.t_s)
            step = logic.step(self.t_s, self._received)
            if step.drop is not None:
                raise RuntimeError(f'the simulated board was lost: {step.drop.problem}')
            if step.write:
                self.board.feed(step.write, self.t_s)
            self._received = self.board.tick(self.t_s)

    def first_stop_after(self, t_s: float) -> Optional[float]:
        """Return when the board got its first ``m 0 0`` after ``t_s``."""
        return next((c[0] for c in self.board.motor_commands
                     if c[0] > t_s and c[1:] == (0, 0)), None)


def measure_stop(wheel_rad_s: float, rest_m_s: float = 1e-3, **options) -> StopFigure:
    """Drive at ``wheel_rad_s``, latch the stop, measure the time and distance to rest."""
    bridge = SimulatedBridge(**options)
    plant = bridge.plant
    bridge.run(0.3)
    bridge.run(1.5, (wheel_rad_s, wheel_rad_s))
    w0 = plant.wheel_speeds_rad_s[0]
    radius = plant.geometry.wheel_radius_m
    t_stop, x0 = bridge.t_s, plant.pose.x
    bridge.logic.emergency_stop(t_stop, 'navkf_bench estop', from_topic=True)
    while abs(plant.wheel_speeds_rad_s[0]) * radius >= rest_m_s:
        if bridge.t_s > t_stop + 10.0:
            raise RuntimeError('the wheels did not come to rest within 10 s')
        bridge.run(DT_S, (wheel_rad_s, wheel_rad_s))
    accel = plant.motor.max_accel_rad_s2
    return StopFigure(w0, w0 * radius, bridge.t_s - t_stop, plant.pose.x - x0,
                      w0 / accel, 0.5 * w0 * w0 / accel * radius)


def measure_dead_man(heartbeat_s: float, **options) -> float:
    """Drive with a heartbeat, stop it; return the time to the first ``m 0 0`` [s]."""
    bridge = SimulatedBridge(heartbeat_s=heartbeat_s, **options)
    bridge.run(0.3, heartbeat=True)
    bridge.logic.release(bridge.t_s, 'navkf_bench estop')
    bridge.run(1.0, (5.0, 5.0), heartbeat=True)
    t_last = bridge.t_s
    bridge.run(heartbeat_s + 0.5, (5.0, 5.0))
    first = bridge.first_stop_after(t_last)
    if first is None:
        raise RuntimeError('the dead-man switch did not stop the board')
    return first - t_last


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this benchmark's options."""
    parser.add_argument('--speeds', type=float, nargs='+', default=[5.0, 10.0, 15.0],
                        help='wheel speeds to stop from [rad/s] (default 5 10 15)')
    parser.add_argument('--max-accel', type=float, default=MotorModel().max_accel_rad_s2,
                        help="the motors' acceleration limit [rad/s^2] (default: the "
                        "simulator's, fake_hardware's motor_max_accel)")
    parser.add_argument('--time-constant', type=float, default=MotorModel().time_constant_s,
                        help="the motors' speed loop lag [s] (default: the simulator's)")
    parser.add_argument('--rest-speed', type=float, default=1e-3,
                        help='robot speed that counts as at rest [m/s] (default 0.001)')
    parser.add_argument('--heartbeat', type=float, default=0.5,
                        help='dead-man heartbeat timeout [s] (default 0.5)')


def run(args: argparse.Namespace) -> int:
    """Print the stopping figures."""
    motor = MotorModel(args.time_constant, args.max_accel)
    rows: List[StopFigure] = [measure_stop(w, args.rest_speed, motor=motor)
                              for w in args.speeds]
    print(f'emergency stop on the simulated clock (motors: {motor.max_accel_rad_s2:g} '
          f'rad/s^2, lag {motor.time_constant_s:g} s; 33 mm wheels; at rest below '
          f'{args.rest_speed * 1e3:g} mm/s)')
    print(f"{'wheel rad/s':>11} {'m/s':>6} {'to rest ms':>10} {'distance mm':>11} "
          f"{'motors ms':>9} {'motors mm':>9}")
    for r in rows:
        print(f'{r.wheel_speed_rad_s:11.2f} {r.speed_m_s:6.3f} {r.time_s * 1e3:10.0f} '
              f'{r.distance_m * 1e3:11.1f} {r.brake_time_s * 1e3:9.0f} '
              f'{r.brake_distance_m * 1e3:9.1f}')
    if args.heartbeat > 0.0:
        delay = measure_dead_man(args.heartbeat, motor=motor)
        print(f'dead-man: heartbeat timeout {args.heartbeat:g} s, first m 0 0 '
              f'{delay * 1e3:.0f} ms after the last heartbeat')
    return 0 if all(math.isfinite(r.distance_m) for r in rows) else 1
