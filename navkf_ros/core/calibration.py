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
heading needs. The procedure, its accuracy and what to set afterwards are in
doc/estimators.md ("Calibration").
"""

from __future__ import annotations

import math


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
