"""
The wheels of the tracking benchmark: the motor board's firmware PID, or ideal.

:class:`BoardWheels` stands for ``motor_bridge`` plus the ROSArduinoBridge board: a wheel
speed command [rad/s] becomes an ``m`` argument in counts per PID frame, rounded as the
bridge rounds it (halves away from zero) with the frame the firmware really runs
(``1000 // pid_rate`` integer milliseconds: 33 ms for 30 Hz); a target below the board's
minimum (``board_min_counts``) is raised to it when it is at least half of it and set to
zero otherwise; ``0, 0`` is ``m 0 0`` (stop, PID reset). The firmware's integer PID
(:class:`navkf_ros.sim.firmware_pid.PidWheelDrive`, default gains) then runs once per
frame on the simulator's encoders and drives its wheels. ``ideal`` wheels take the
speed command directly (the simulator's motor lag only), as the benchmark did before.
"""

from __future__ import annotations

from typing import Tuple

from navkf_ros.core.kinematics import pid_frame_s, wheel_speed_to_counts_per_pid_frame
from navkf_ros.devices.motor_board import executable_counts, FIRMWARE_MIN_COUNTS
from navkf_ros.sim.firmware_pid import DEFAULT_GAINS, PidWheelDrive
from navkf_ros.sim.simulator import RobotSimulator

WHEEL_MODELS = ('pid', 'ideal')
#: the firmware's PID_RATE the benchmark assumes (params/robot.yaml's pid_rate)
PID_RATE_HZ = 30


def board_counts(wheel_rad_s: float, ticks_per_rev: int, pid_rate_hz: float,
                 min_counts: int) -> int:
    """Return the ``m`` argument of one wheel, as motor_bridge computes it."""
    return executable_counts(
        wheel_speed_to_counts_per_pid_frame(wheel_rad_s, ticks_per_rev, pid_rate_hz), min_counts)


class BoardWheels:
    """
    Wheel commands through the board model (``'pid'``) or straight to the plant.

    Parameters
    ----------
    sim
        The simulator (the plant: its motor model stands for the motors' mechanics).
    model
        ``'pid'`` or ``'ideal'``.
    pid_rate_hz, min_counts, gains
        The firmware's ``PID_RATE``, the board minimum, the PID gains Kp, Kd, Ki, Ko.

    """

    def __init__(self, sim: RobotSimulator, model: str = 'pid', pid_rate_hz: int = PID_RATE_HZ,
                 min_counts: int = FIRMWARE_MIN_COUNTS, gains=DEFAULT_GAINS) -> None:
        if model not in WHEEL_MODELS:
            raise ValueError(f'wheels must be one of {WHEEL_MODELS}, got {model!r}')
        self.sim = sim
        self.model = model
        self.pid_rate_hz = pid_rate_hz
        self.frame_s = pid_frame_s(pid_rate_hz)
        self.min_counts = min_counts
        self._drive = PidWheelDrive(sim, gains=gains) if model == 'pid' else None
        self._t = sim.time_s
        self._next_frame_s = self._t + self.frame_s
        self.targets: Tuple[int, int] = (0, 0)

    def command(self, left_rad_s: float, right_rad_s: float) -> None:
        """Send a wheel speed command [rad/s] (motor_bridge's ``m`` for the PID model)."""
        if self._drive is None:
            self.sim.set_wheel_targets(left_rad_s, right_rad_s)
            return
        ticks = self.sim.geometry.ticks_per_rev
        targets = (board_counts(left_rad_s, ticks, self.pid_rate_hz, self.min_counts),
                   board_counts(right_rad_s, ticks, self.pid_rate_hz, self.min_counts))
        self._drive.set_targets(*targets)
        self.targets = targets

    def advance(self, duration_s: float) -> None:
        """Advance the simulator, running a PID frame at every frame boundary."""
        end = self._t + duration_s
        if self._drive is not None:
            while self._next_frame_s <= end + 1e-9:
                self.sim.advance(max(0.0, self._next_frame_s - self._t))
                self._t = self._next_frame_s
                self._drive.frame()
                self._next_frame_s += self.frame_s
        self.sim.advance(max(0.0, end - self._t))
        self._t = end
