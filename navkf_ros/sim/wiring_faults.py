"""
Wiring mistakes between the simulated robot and its motor board, and a floor oracle.

:class:`WiredPlant` sits between :class:`~navkf_ros.sim.simulator.RobotSimulator` and the
board emulator (anything with ``set_wheel_targets`` and ``encoder_counts``): the board's
motor outputs and encoder inputs pass through the :class:`WiringFaults`, as through a
robot builder's wires. The motors' side: the board's left output drives the right motor
when the motors are swapped, and a reversed motor turns backwards. The encoders' side:
each encoder counts its wheel's true rotation at its true counts per revolution
(``ticks_per_rev``, which may differ from the one configured), a reversed one counts
down, and swapped cables give the board the other wheel's count. :meth:`gyro_rate` and
:meth:`gyro_yaw` invert the gyro's input when it is mounted upside down. The UMBmark
errors (E_d, E_b, the mean radius) are the simulator's own.

:class:`FloorOracle` answers what a person would measure on the floor, from the ground
truth: the angle past a heading mark and the end position in the mark's frame, with a
reading error of a given standard deviation (seeded).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import random
from typing import Any, Optional, Tuple

from navkf_ros.core.kinematics import angle_diff, checked_ticks_per_rev, Pose2D

SIDES = ('', 'left', 'right')


@dataclass(frozen=True)
class WiringFaults:
    """
    How the robot is wired wrong (the defaults: correctly).

    Attributes
    ----------
    swap_motors, swap_encoders
        The two motors' (encoders') cables on each other's board channel.
    reverse_motor, reverse_encoder
        ``'left'`` or ``'right'``: that wheel's motor leads (encoder A/B) swapped; ``''``
        none.
    invert_gyro
        The gyro mounted upside down (its yaw rate negated).
    true_ticks_per_rev
        The encoders' real counts per wheel revolution; 0: the configured one.

    """

    swap_motors: bool = False
    swap_encoders: bool = False
    reverse_motor: str = ''
    reverse_encoder: str = ''
    invert_gyro: bool = False
    true_ticks_per_rev: float = 0

    def __post_init__(self) -> None:
        """Validate the sides and the counts."""
        for name in ('reverse_motor', 'reverse_encoder'):
            if getattr(self, name) not in SIDES:
                raise ValueError(f"{name} must be '', 'left' or 'right', "
                                 f'got {getattr(self, name)!r}')
        if self.true_ticks_per_rev != 0:
            checked_ticks_per_rev(self.true_ticks_per_rev, 'true_ticks_per_rev')

    @property
    def wrong(self) -> bool:
        """Return True when anything is wired wrong."""
        return self != WiringFaults()


class WiredPlant:
    """
    The simulator as the board sees it through the wiring (``set_wheel_targets``, counts).

    Every other attribute is the simulator's. :meth:`rewire` changes the faults while it
    runs (a robot rewired on the bench): the counts and the gyro's heading carry on from
    where they were, so the board and the gyro see no jump.
    """

    def __init__(self, plant: Any, faults: WiringFaults, ticks_per_rev: float) -> None:
        if not isinstance(faults, WiringFaults):
            raise TypeError(f'faults must be WiringFaults, got {faults!r}')
        self.plant = plant
        self._configured_ticks = checked_ticks_per_rev(ticks_per_rev)
        self._count_offset = (0, 0)
        self._yaw_offset = 0.0
        self.faults = faults
        self.ticks_per_rev = faults.true_ticks_per_rev or self._configured_ticks

    def rewire(self, faults: WiringFaults) -> None:
        """Wire the robot as ``faults`` from now on, the counts and heading continuous."""
        if not isinstance(faults, WiringFaults):
            raise TypeError(f'faults must be WiringFaults, got {faults!r}')
        counts = self.encoder_counts
        yaw = self.plant.gyro_truth.yaw_rad
        heading = self.gyro_yaw(yaw)
        self.faults = faults
        self.ticks_per_rev = faults.true_ticks_per_rev or self._configured_ticks
        self._count_offset = (0, 0)
        self._yaw_offset = 0.0
        raw = self.encoder_counts
        self._count_offset = (counts[0] - raw[0], counts[1] - raw[1])
        self._yaw_offset = heading - self.gyro_yaw(yaw)

    def set_wheel_targets(self, left_rad_s: float, right_rad_s: float) -> None:
        """Drive the motors with the board's two outputs, through the motor wiring."""
        f = self.faults
        if f.swap_motors:
            left_rad_s, right_rad_s = right_rad_s, left_rad_s
        if f.reverse_motor == 'left':
            left_rad_s = -left_rad_s
        elif f.reverse_motor == 'right':
            right_rad_s = -right_rad_s
        self.plant.set_wheel_targets(left_rad_s, right_rad_s)

    @property
    def encoder_counts(self) -> Tuple[int, int]:
        """Return the counts on the board's two inputs, through the encoder wiring."""
        f = self.faults
        if f.true_ticks_per_rev:
            scale = self.ticks_per_rev / (2.0 * math.pi)
            left, right = (math.floor(a * scale) for a in self.plant.wheel_angles_rad)
        else:
            left, right = self.plant.encoder_counts
        if f.reverse_encoder == 'left':
            left = -left
        elif f.reverse_encoder == 'right':
            right = -right
        if f.swap_encoders:
            left, right = right, left
        return left + self._count_offset[0], right + self._count_offset[1]

    def gyro_rate(self, yaw_rate_rad_s: float) -> float:
        """Return the yaw rate the gyro feels (negated when it is mounted inverted)."""
        return -yaw_rate_rad_s if self.faults.invert_gyro else yaw_rate_rad_s

    def gyro_yaw(self, yaw_rad: float) -> float:
        """Return the heading the gyro feels (negated when it is mounted inverted)."""
        return (-yaw_rad if self.faults.invert_gyro else yaw_rad) + self._yaw_offset

    def __getattr__(self, name: str) -> Any:
        """Give the simulator's other attributes (pose, advance, ...)."""
        return getattr(self.plant, name)


class FloorOracle:
    """
    What a person measures on the floor, from the true pose.

    ``mark(pose)`` puts the mark (position and heading) under the robot;
    ``measure(pose)`` returns ``(x, y, yaw)`` of the robot in the mark's frame, each with
    a Gaussian reading error (``position_std_m``, ``angle_std_rad``; the yaw wrapped to
    [-pi, pi)).
    """

    def __init__(self, position_std_m: float = 0.0, angle_std_rad: float = 0.0,
                 seed: Optional[int] = 0) -> None:
        for name, value in (('position_std_m', position_std_m),
                            ('angle_std_rad', angle_std_rad)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        self.position_std_m = float(position_std_m)
        self.angle_std_rad = float(angle_std_rad)
        self._rng = random.Random(seed)
        self._mark: Optional[Pose2D] = None

    @property
    def marked(self) -> bool:
        """Return True once a mark is down."""
        return self._mark is not None

    def mark(self, pose: Pose2D) -> None:
        """Put the mark under the robot at ``pose``."""
        self._mark = Pose2D(*pose)

    def measure(self, pose: Pose2D) -> Tuple[float, float, float]:
        """Return the robot's ``(x, y, yaw)`` in the mark's frame, as read off the floor."""
        if self._mark is None:
            raise ValueError('no mark: mark the floor first')
        m = self._mark
        dx, dy = pose.x - m.x, pose.y - m.y
        c, s = math.cos(m.yaw), math.sin(m.yaw)
        gauss = self._rng.gauss
        x = c * dx + s * dy + gauss(0.0, self.position_std_m)
        y = -s * dx + c * dy + gauss(0.0, self.position_std_m)
        yaw = angle_diff(pose.yaw + gauss(0.0, self.angle_std_rad), m.yaw)
        return x, y, yaw
