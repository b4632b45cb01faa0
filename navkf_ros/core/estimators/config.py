"""
The estimators' configuration: geometry and noise figures, validated once.

Every estimator is built from one :class:`EstimatorConfig`; ``ekf_node`` declares one
ROS parameter per field.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Any, Mapping

from navkf_ros.core.kinematics import TWO_PI

_DEG = math.pi / 180.0
#: The gyro outputs an estimator can take: the device's integrated angle, its rate, or
#: whichever each sample carries (the angle when it has one).
GYRO_INPUTS = ('auto', 'angle', 'rate')


@dataclass(frozen=True)
class EstimatorConfig:
    """
    Geometry and noise figures the estimators are built from (SI units, REP 103).

    The noise defaults describe the default error model of the simulator and of the
    CruizCore emulator (``params/error_model_default.yaml``): the filters are tuned for
    the sensors, not for a particular run. The fields, their ``ekf_node`` parameters and
    their defaults: doc/estimators.md.

    Attributes
    ----------
    wheel_radius_m, wheel_separation_m
        Nominal geometry (what the robot's software believes).
    left_wheel_radius_multiplier, right_wheel_radius_multiplier
        Each wheel's radius over ``wheel_radius_m`` (diff_drive_controller's names; a
        UMBmark calibration writes them): the wheels' travel is computed with
        :func:`navkf_ros.core.kinematics.wheel_radii`. 1.0 each: both wheels nominal.
    ticks_per_rev
        Encoder counts per wheel revolution: sets the encoder quantisation noise and
        the "wheel did not move" threshold (half a count).
    gyro_input
        ``'angle'``: use the device's integrated angle (increments of it); ``'rate'``:
        integrate the device's rate output; ``'auto'`` (default): the angle when a sample
        carries one, else the rate (see :mod:`navkf_ros.core.estimators.gyro_input`).
    gyro_timeout_s
        A gyro silent for longer than this (in stamp time) counts as lost: the
        estimators fall back to the encoders' heading and take the gyro back from its
        next sample on.
    wheel_speed_limit_rad_s
        A reading that would mean a wheel turned faster than this is dropped as
        corrupted (the motor board's text protocol has no checksum: one wrong digit is a
        metre-long jump, and a jump there and back does not cancel while turning).
        Three consecutive readings that agree with each other are taken as a real jump
        of the counters (a board reset): the estimators continue from there.
    slip_variance_m2_per_m
        Variance of each wheel's ground travel per metre it rolls (random slip).
    radius_scale_std
        Uncertainty of the mean wheel radius (a pure distance scale, unobservable here:
        it only widens the position covariance along the track).
    wheel_diameter_ratio_std
        Prior uncertainty of the right/left wheel diameter ratio (UMBmark ``E_d - 1``).
    wheelbase_scale_std
        Prior uncertainty of the wheelbase the encoders' heading is computed with: the
        true wheelbase over the true mean wheel radius, relative to ``wheel_separation_m``
        over ``wheel_radius_m`` (UMBmark's ``E_b - 1`` less the radius scale error).
        Small after a spin test
        (:func:`navkf_ros.core.calibration.spin_test_wheel_separation`): the EKF can
        then learn the gyro's scale factor from the turns (doc/estimators.md).
    gyro_arw_rad_per_sqrt_s
        Angle random walk of the gyro (white rate noise x sqrt(sample period)).
    gyro_bias_std_rad_s
        Prior uncertainty of the gyro's turn-on bias.
    gyro_bias_walk_rad_s_per_sqrt_s
        Random walk of the gyro bias (its instability).
    gyro_scale_std
        Prior uncertainty of the gyro scale factor.
    gyro_angle_lsb_rad, gyro_rate_lsb_rad_s
        Output resolution of the device (one LSB of its angle and of its rate).
    zupt_hold_s
        The wheels must have been still this long before the EKF treats the robot as
        standing (zero-velocity update: the gyro's whole output is then bias). Long
        enough for a stopping robot's last creep below one encoder count to end.
    ekf_window_s
        The EKF compares the encoders' and the gyro's heading change over windows this
        long: over a single wheel step the encoders' one-count quantisation is as large
        as the scale errors the comparison is there to find (doc/estimators.md).
    ekf_max_window_s
        A window that is due while the robot turns in place or stands stays open until
        the turn or the stop ends, at most this long (see ``ekf``).
    gate_chi2
        Mahalanobis gate of the EKF's scalar updates: the chi-square quantile (1 degree
        of freedom) of the fraction of good measurements the gate may reject.
    gyrodometry_threshold_rad_s
        Borenstein and Feng's switching threshold on the difference of the gyro's and
        the odometry's yaw rates over one wheel interval.
    kf_max_accel_m_s2, kf_max_yaw_rate_rad_s
        ``a_max`` and ``W_max`` of the paper's process noise matrix G (eq. 9).
    kf_heading_noise_rad
        Standard deviation of the paper's measurement (encoder minus gyro heading).
    ekf_turn_slip_std
        What slip can do to the encoders' heading in a turn, as a fraction of the turn
        (standard deviation) beyond what the wheelbase state explains: a skid-steer or
        slipping base reads every turn by its own, yaw-rate dependent factor. Added to
        the noise of every comparison that contains a turn.
    ekf_wheelbase_walk_per_sqrt_rad
        Random walk of the EKF's effective-wheelbase state per radian turned: a
        skid-steer base's effective wheelbase depends on the turn; 0 for a
        differential-drive base whose wheelbase was calibrated (a spin test).
    ekf_max_jump_m
        Largest position change one EKF update applies at once [m]; the rest of a larger
        correction is spread over the following wheel steps, at most this much each.

    """

    wheel_radius_m: float = 0.033
    wheel_separation_m: float = 0.16
    left_wheel_radius_multiplier: float = 1.0
    right_wheel_radius_multiplier: float = 1.0
    ticks_per_rev: float = 1320.0
    gyro_input: str = 'auto'
    gyro_timeout_s: float = 0.2
    wheel_speed_limit_rad_s: float = 30.0
    slip_variance_m2_per_m: float = 1e-8
    radius_scale_std: float = 0.1   # the ground the wheels roll on: grass read 13-19 % short
    wheel_diameter_ratio_std: float = 0.005
    wheelbase_scale_std: float = 0.02
    gyro_arw_rad_per_sqrt_s: float = 8.727e-5     # 0.05 deg/s per 100 Hz sample
    gyro_bias_std_rad_s: float = 1.454e-4         # 30 deg/h: 3 x the data sheet's drift
    gyro_bias_walk_rad_s_per_sqrt_s: float = 2.424e-6   # 3 x 10 deg/h per sqrt(h)
    gyro_scale_std: float = 0.005
    gyro_angle_lsb_rad: float = 0.01 * _DEG
    gyro_rate_lsb_rad_s: float = _DEG / 64.0   # a hobby MEMS part's; the R1001E's is 0.01 deg/s
    zupt_hold_s: float = 0.5
    ekf_window_s: float = 0.25
    ekf_max_window_s: float = 5.0
    gate_chi2: float = 10.83
    gyrodometry_threshold_rad_s: float = 0.05
    kf_max_accel_m_s2: float = 0.5
    kf_max_yaw_rate_rad_s: float = 2.0
    kf_heading_noise_rad: float = 8.727e-3        # 0.5 deg
    ekf_turn_slip_std: float = 0.2
    ekf_wheelbase_walk_per_sqrt_rad: float = 0.1
    ekf_max_jump_m: float = 0.01

    def __post_init__(self) -> None:
        """Validate every field; raise ValueError naming the bad one."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == 'gyro_input':
                if value not in GYRO_INPUTS:
                    raise ValueError(f'gyro_input must be one of {GYRO_INPUTS}, got {value!r}')
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{f.name} must be a number, got {value!r}')
            if not math.isfinite(value):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
            positive = f.name in ('wheel_radius_m', 'wheel_separation_m', 'ticks_per_rev',
                                  'left_wheel_radius_multiplier',
                                  'right_wheel_radius_multiplier',
                                  'gyro_timeout_s', 'gate_chi2', 'kf_heading_noise_rad',
                                  'ekf_window_s', 'ekf_max_window_s',
                                  'wheel_speed_limit_rad_s', 'ekf_max_jump_m')
            if positive and value <= 0.0:
                raise ValueError(f'{f.name} must be > 0, got {value!r}')
            if value < 0.0:
                raise ValueError(f'{f.name} must be >= 0, got {value!r}')
        if self.ekf_max_window_s < self.ekf_window_s:
            raise ValueError(f'ekf_max_window_s ({self.ekf_max_window_s!r}) must be >= '
                             f'ekf_window_s ({self.ekf_window_s!r})')

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> 'EstimatorConfig':
        """
        Build from a mapping of field names (missing keys keep their default).

        Raises
        ------
        ValueError
            On an unknown key or a bad value.

        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f'unknown estimator parameter(s) {unknown}; known: {sorted(names)}')
        return cls(**dict(d))

    @property
    def tick_rad(self) -> float:
        """One encoder count as a wheel angle [rad]."""
        return TWO_PI / self.ticks_per_rev
