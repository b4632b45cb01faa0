"""
Odometry calibration a robot builder does once: the spin test for the wheelbase.

With only wheel encoders and a gyro, a gyro scale-factor error and a wheelbase error are
seen only as their ratio, so one of the two must be known from outside for the EKF to
learn the other. The wheelbase is the one to calibrate: it is mechanical and stays put,
while a MEMS gyro's scale factor moves with temperature (the EKF tracks it online).

The spin test: turn the robot in place ``N`` full turns by its own odometry and read off
a floor mark how far it really turned. The encoders' heading is
``r_nom (phi_R - phi_L) / b``, so the wheelbase that makes it right is
``b * odometry turn / true turn`` (:func:`spin_test_wheel_separation`): the wheelbase over
the true mean wheel radius, relative to the nominal radius, which is what the encoders'
heading needs. The same turns measure the gyro's scale factor: its integrated turn
(less its bias times the duration) over the true turn (:func:`spin_test`). The procedure,
its accuracy and what to set afterwards are in doc/calibration.md.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

TWO_PI = 2.0 * math.pi


def spin_test_wheel_separation(wheel_separation_m: float, odometry_turn_rad: float,
                               measured_turn_rad: float) -> float:
    """
    Return the wheel separation [m] that makes the odometry's turn the measured one.

    Parameters
    ----------
    wheel_separation_m
        The wheel separation the odometry used during the test.
    odometry_turn_rad
        How far the odometry says the robot turned (for example ``10 * 2 pi``).
    measured_turn_rad
        How far it really turned (the full turns plus the angle read off the floor
        mark), same sign as ``odometry_turn_rad``.

    Raises
    ------
    ValueError
        A value is not finite, the separation is not positive, the turn is shorter
        than one full turn, or the two turns differ by more than 20 % or in sign (a
        miscounted turn rather than a calibration).

    """
    for name, value in (('wheel_separation_m', wheel_separation_m),
                        ('odometry_turn_rad', odometry_turn_rad),
                        ('measured_turn_rad', measured_turn_rad)):
        if not math.isfinite(value):
            raise ValueError(f'{name} must be finite, got {value!r}')
    if wheel_separation_m <= 0.0:
        raise ValueError(f'wheel_separation_m must be > 0, got {wheel_separation_m!r}')
    if abs(odometry_turn_rad) < 2.0 * math.pi:
        raise ValueError(
            f'turn at least one full turn (10 for 0.03 %), got {odometry_turn_rad!r} rad')
    ratio = odometry_turn_rad / measured_turn_rad if measured_turn_rad != 0.0 else 0.0
    if not 0.8 < ratio < 1.25:
        raise ValueError(
            f'odometry turn {odometry_turn_rad!r} rad and measured turn '
            f'{measured_turn_rad!r} rad differ by more than 20 %: a full turn miscounted?')
    return wheel_separation_m * ratio


def true_turn_rad(odometry_turn_rad: float, past_mark_rad: float) -> float:
    """
    Return the true turn from the odometry's turn and the angle read off the floor mark.

    ``past_mark_rad`` is how far the robot is past its start mark in the direction it
    turned (short of the mark: negative); the number of full turns is the one that
    brings the odometry's turn closest, so an overshoot of the stop does not matter.
    """
    if not (math.isfinite(odometry_turn_rad) and math.isfinite(past_mark_rad)):
        raise ValueError(f'turns must be finite, got {odometry_turn_rad!r}, {past_mark_rad!r}')
    if abs(past_mark_rad) > math.pi:
        raise ValueError(f'the angle past the mark must be within 180 deg, got '
                         f'{math.degrees(past_mark_rad):.1f} deg')
    signed = past_mark_rad * math.copysign(1.0, odometry_turn_rad)
    return signed + TWO_PI * round((odometry_turn_rad - signed) / TWO_PI)


@dataclass(frozen=True)
class SpinResult:
    """What the spin test found (see :func:`spin_test`)."""

    true_turn_rad: float
    odometry_turn_rad: float
    wheel_separation_m: float
    gyro_turn_rad: Optional[float]
    gyro_scale: Optional[float]

    @property
    def wheel_separation_multiplier(self) -> float:
        """Return the new wheelbase over the one the test ran with."""
        return self.odometry_turn_rad / self.true_turn_rad


def spin_test(wheel_separation_m: float, odometry_turn_rad: float, past_mark_rad: float,
              gyro_turn_rad: Optional[float] = None, gyro_bias_rad_s: float = 0.0,
              duration_s: float = 0.0, gyro_scale: float = 1.0) -> SpinResult:
    """
    Return the wheelbase and, with the gyro's turn, the gyro's scale from one spin test.

    Parameters
    ----------
    wheel_separation_m, odometry_turn_rad
        The odometry's wheelbase and turn during the test.
    past_mark_rad
        The angle read off the floor mark (see :func:`true_turn_rad`).
    gyro_turn_rad
        The gyro's (driver's output) turn over the same time, or None.
    gyro_bias_rad_s, duration_s
        The gyro's bias (measured standing still before) and the test's duration: the
        bias times the duration is taken off the gyro's turn.
    gyro_scale
        The driver's ``scale`` during the test; the result is the one to set instead.

    """
    true_turn = true_turn_rad(odometry_turn_rad, past_mark_rad)
    separation = spin_test_wheel_separation(wheel_separation_m, odometry_turn_rad, true_turn)
    new_scale = None
    if gyro_turn_rad is not None:
        gyro_turn = gyro_turn_rad - gyro_bias_rad_s * duration_s
        ratio = gyro_turn / true_turn if true_turn else 0.0
        if not 0.8 < ratio < 1.25:
            raise ValueError(
                f'the gyro turned {math.degrees(gyro_turn):.1f} deg for a true '
                f'{math.degrees(true_turn):.1f} deg: inverted or not the same turn')
        new_scale = gyro_scale / ratio
    return SpinResult(true_turn, odometry_turn_rad, separation, gyro_turn_rad, new_scale)
