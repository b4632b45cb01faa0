"""
The interface every dead-reckoning estimator shares, and the pieces they all use.

One shape for all five estimators (``encoder``, ``gyro``, ``gyrodometry``, ``kf``,
``ekf``)::

    est.reset(pose, t_s)                           # start over at a pose
    est.update_gyro(t_s, yaw_rad=...)              # or yaw_rate_rad_s=..., REP 103 sign
    est.update_wheels(t_s, left_rad, right_rad)    # cumulative wheel angles
    est.pose, est.twist, est.pose_covariance, est.twist_covariance, est.stats

The estimators are *wheel-clocked*: the pose advances at every wheel update, over the
interval since the previous one. Gyro samples only extend a :class:`GyroTrack` (the
gyro's own heading as a function of time); at a wheel update the gyro's heading change
over the same interval is read off the track (interpolated between samples, extrapolated
a little with the latest rate past the newest one). Differencing one continuous track
telescopes: interpolation errors and the device's 0.01 deg angle quantisation never
accumulate, and the two streams may arrive in any interleaving as long as each stream's
own stamps increase. A gyro gap longer than ``gyro_timeout_s`` breaks the track; the
estimators then use the encoders' heading until the gyro is back (``stats['gyro_in_use']``).
"""

from __future__ import annotations

import abc
from collections import deque
from dataclasses import dataclass, fields
import math
from typing import Any, Deque, Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

from navkf_ros.core.kinematics import (
    AngleUnwrapper, integrate_arc, integrate_midpoint, Pose2D, TWO_PI, wheel_travel_to_body)

Matrix = Tuple[Tuple[float, ...], ...]

_DEG = math.pi / 180.0
GYRO_INPUTS = ('angle', 'rate')


class EstimatorError(Exception):
    """Base class of the estimators' errors."""


class EstimatorInputError(EstimatorError, ValueError):
    """An input the estimator cannot use: not finite, or missing."""


class OutOfOrderError(EstimatorError):
    """A sample is not newer than the previous one of the same stream."""


@dataclass(frozen=True)
class EstimatorConfig:
    """
    Geometry and noise figures the estimators are built from (SI units, REP 103).

    The noise defaults describe the default error model of the simulator and of the
    CruizCore emulator (``params/error_model_default.yaml``): the filters are tuned for
    the sensors, not for a particular run.

    Attributes
    ----------
    wheel_radius_m, wheel_separation_m
        Nominal geometry (what the robot's software believes).
    ticks_per_rev
        Encoder counts per wheel revolution: sets the encoder quantisation noise and
        the "wheel did not move" threshold (half a count).
    gyro_input
        ``'angle'``: use the device's integrated angle (increments of it); ``'rate'``:
        integrate the device's rate output.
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
        About 1 - 2 % on an uncalibrated robot; 0.05 % after a 10-turn spin test read
        to 1 deg (:func:`navkf_ros.core.calibration.spin_test_wheel_separation`), and
        then the EKF can learn the gyro's scale factor from the turns.
    gyro_arw_rad_per_sqrt_s
        Angle random walk of the gyro (0.05 deg/s white noise per 100 Hz sample).
    gyro_bias_std_rad_s
        Prior uncertainty of the gyro's turn-on bias.
    gyro_bias_walk_rad_s_per_sqrt_s
        Random walk of the gyro bias (instability; default 3 x 10 deg/h per sqrt(h)).
    gyro_scale_std
        Prior uncertainty of the gyro scale factor (0.5 % typical for the family).
    gyro_angle_lsb_rad, gyro_rate_lsb_rad_s
        Output resolution of the device (0.01 deg and 0.01 deg/s).
    zupt_hold_s
        The wheels must have been still this long before the EKF treats the robot as
        standing (zero-velocity update: the gyro's whole output is then bias). Long
        enough for a stopping robot's last creep below one encoder count to end.
    ekf_window_s
        The EKF compares the encoders' and the gyro's heading change over windows this
        long: per 20 ms step the encoders' one-count quantisation is as large as the
        scale errors the comparison is there to find.
    ekf_max_window_s
        A window that is due while the robot turns in place or stands stays open until
        the turn or the stop ends, at most this long (see ``ekf``).
    gate_chi2
        Mahalanobis gate of the EKF's scalar updates (chi-square, 1 degree of freedom;
        10.83 rejects 0.1 % of good measurements).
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
    ticks_per_rev: int = 1320
    gyro_input: str = 'angle'
    gyro_timeout_s: float = 0.2
    wheel_speed_limit_rad_s: float = 30.0
    slip_variance_m2_per_m: float = 1e-8
    radius_scale_std: float = 0.003
    wheel_diameter_ratio_std: float = 0.005
    wheelbase_scale_std: float = 0.02
    gyro_arw_rad_per_sqrt_s: float = 8.727e-5     # 0.05 deg/s per 100 Hz sample
    gyro_bias_std_rad_s: float = 1.454e-4         # 30 deg/h: 3 x the data sheet's drift
    gyro_bias_walk_rad_s_per_sqrt_s: float = 2.424e-6   # 3 x 10 deg/h per sqrt(h)
    gyro_scale_std: float = 0.005
    gyro_angle_lsb_rad: float = 0.01 * _DEG
    gyro_rate_lsb_rad_s: float = 0.01 * _DEG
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


class WheelStep(NamedTuple):
    """
    What happened over one wheel interval, as the estimators consume it.

    ``left_m``/``right_m`` are the wheels' travel from the encoders with the nominal
    radius; ``ds_m``/``dyaw_enc_rad`` the odometry's distance and heading change;
    ``dyaw_gyro_rad`` the gyro track's heading change over the same interval, or None
    when the gyro did not cover it; ``still`` is True when neither wheel turned, and
    ``still_s`` how long the wheels have been still (0 while moving).
    """

    t_s: float
    dt_s: float
    left_m: float
    right_m: float
    ds_m: float
    dyaw_enc_rad: float
    dyaw_gyro_rad: Optional[float]
    still: bool
    still_s: float


class GyroTrack:
    """
    The gyro's heading as a continuous function of (stamp) time.

    ``'angle'`` input: the device's integrated angle, unwrapped (it may wrap at any span
    of 2 pi); ``'rate'`` input: the rates are integrated, each sample taken as the mean
    rate over the period that ends at its stamp (what a gyro with a 50 Hz bandwidth
    sampled at 100 Hz outputs). A gap longer than ``gap_s`` starts a new segment: a
    heading change is only read within one segment.
    """

    _KEEP = 16  # samples kept for interpolation: a wheel stamp may lag the gyro by 0.15 s

    def __init__(self, mode: str, gap_s: float, rate_window_s: float = 0.05) -> None:
        if mode not in GYRO_INPUTS:
            raise ValueError(f'mode must be one of {GYRO_INPUTS}, got {mode!r}')
        self._mode = mode
        self._gap_s = gap_s
        self._rate_window_s = rate_window_s
        self._samples: Deque[Tuple[float, float]] = deque(maxlen=self._KEEP)
        self._unwrap = AngleUnwrapper()
        self._rate = 0.0
        self.segment = 0
        self.count = 0

    @property
    def mode(self) -> str:
        """``'angle'`` or ``'rate'``."""
        return self._mode

    @property
    def last_t_s(self) -> Optional[float]:
        """Stamp of the newest sample (None when empty)."""
        return self._samples[-1][0] if self._samples else None

    @property
    def rate_rad_s(self) -> float:
        """Latest yaw rate of the track (the rate input, or the angle's recent slope)."""
        return self._rate

    def clear(self) -> None:
        """Forget every sample; the next one starts a new segment."""
        self._samples.clear()
        self._unwrap.reset()
        self._rate = 0.0
        self.segment += 1

    def add(self, t_s: float, yaw_rad: Optional[float] = None,
            yaw_rate_rad_s: Optional[float] = None) -> None:
        """
        Append one sample (its value named by the track's mode).

        Raises
        ------
        EstimatorInputError
            The value the mode needs is missing or not finite, or ``t_s`` is not finite.
        OutOfOrderError
            ``t_s`` is not newer than the previous sample's.

        """
        value = yaw_rad if self._mode == 'angle' else yaw_rate_rad_s
        if value is None:
            raise EstimatorInputError(
                f"gyro_input '{self._mode}' needs "
                f"{'yaw_rad' if self._mode == 'angle' else 'yaw_rate_rad_s'}")
        if not (math.isfinite(value) and math.isfinite(t_s)):
            raise EstimatorInputError(f'gyro sample not finite: t={t_s!r}, value={value!r}')
        samples = self._samples
        if samples:
            t_last = samples[-1][0]
            if t_s <= t_last:
                raise OutOfOrderError(f'gyro stamp {t_s!r} is not after {t_last!r}')
            if t_s - t_last > self._gap_s:
                self.clear()
        if self._mode == 'angle':
            yaw = self._unwrap.update(value)
            # Slope over a few samples: one increment alone carries +-1 LSB of quantisation.
            for t_old, yaw_old in samples:
                if t_s - t_old <= self._rate_window_s:
                    self._rate = (yaw - yaw_old) / (t_s - t_old)
                    break
        else:
            yaw = samples[-1][1] + value * (t_s - samples[-1][0]) if samples else 0.0
            self._rate = value
        samples.append((t_s, yaw))
        self.count += 1

    def yaw_at(self, t_s: float, max_extrapolation_s: float) -> Optional[float]:
        """
        Heading of the track at ``t_s`` (None when the track does not cover it).

        Linear between samples; past the newest sample, extrapolated with the latest rate
        for at most ``max_extrapolation_s``. Before the oldest kept sample: None.
        """
        samples = self._samples
        if not samples:
            return None
        t_last, yaw_last = samples[-1]
        if t_s >= t_last:
            if t_s - t_last > max_extrapolation_s:
                return None
            return yaw_last + self._rate * (t_s - t_last)
        t_next, yaw_next = t_last, yaw_last
        for i in range(len(samples) - 2, -1, -1):
            t_prev, yaw_prev = samples[i]
            if t_prev <= t_s:
                return yaw_prev + (yaw_next - yaw_prev) * (t_s - t_prev) / (t_next - t_prev)
            t_next, yaw_next = t_prev, yaw_prev
        return None


class Estimator(abc.ABC):
    """
    Common bookkeeping of the estimators; subclasses implement :meth:`_step`.

    Parameters
    ----------
    config
        Geometry and noise figures; ``EstimatorConfig()`` when omitted.

    """

    #: Registry name, set by each subclass.
    name = ''
    #: Whether the estimator uses the gyro at all.
    uses_gyro = True

    def __init__(self, config: Optional[EstimatorConfig] = None) -> None:
        if config is None:
            config = EstimatorConfig()
        if not isinstance(config, EstimatorConfig):
            raise TypeError(f'config must be an EstimatorConfig, got {config!r}')
        self.config = config
        self._r = config.wheel_radius_m
        self._inv_sep = 1.0 / config.wheel_separation_m
        self._still_eps_rad = 0.5 * config.tick_rad
        self._track = GyroTrack(config.gyro_input, config.gyro_timeout_s)
        self.reset()

    # ------------------------------------------------------------------ inputs

    def reset(self, pose: Pose2D = Pose2D(0.0, 0.0, 0.0), t_s: Optional[float] = None) -> None:
        """
        Start over at ``pose`` with no history: priors back, gyro track cleared.

        The next :meth:`update_wheels` only latches the wheel angles. ``t_s`` is kept as
        the time of the pose (informational).
        """
        pose = _check_pose(pose)
        self._track.clear()
        self._last_wheels: Optional[Tuple[float, float, float]] = None
        self._gyro_ref: Optional[float] = None
        self._gyro_ref_segment = -1
        self._still_s = 0.0
        self._t_s = t_s
        self._twist = (0.0, 0.0)
        self._twist_cov: Matrix = ((0.0, 0.0), (0.0, 0.0))
        self._counts: Dict[str, int] = {
            'wheel_updates': 0, 'gyro_updates': 0, 'gyro_fallback_steps': 0,
            'wheel_outliers': 0, 'wheel_relatches': 0}
        self._rejected: Optional[Tuple[float, float, float]] = None
        self._rejected_run = 0
        self._gyro_in_use = False
        self._reset_state(pose)

    def set_pose(self, pose: Pose2D, covariance: Optional[Sequence[Sequence[float]]] = None
                 ) -> None:
        """
        Move the estimate to ``pose`` (3x3 ``covariance``, zero when omitted).

        Unlike :meth:`reset` this keeps what was learned (gyro bias, scale factors) and
        the input history.
        """
        pose = _check_pose(pose)
        cov = _check_cov3(covariance)
        self._set_pose(pose, cov)

    def update_gyro(self, t_s: float, yaw_rad: Optional[float] = None,
                    yaw_rate_rad_s: Optional[float] = None) -> None:
        """
        Take one gyro sample (REP 103 sign): the heading or the rate, per ``gyro_input``.

        Raises
        ------
        EstimatorInputError, OutOfOrderError
            See :meth:`GyroTrack.add`.

        """
        self._track.add(t_s, yaw_rad, yaw_rate_rad_s)
        self._counts['gyro_updates'] += 1

    def update_wheels(self, t_s: float, left_angle_rad: float, right_angle_rad: float) -> bool:
        """
        Take the cumulative wheel angles [rad] at ``t_s`` and advance the pose.

        Returns False when the reading was only latched (the first one) or dropped as
        implausible (see ``wheel_speed_limit_rad_s``), True when the pose advanced.

        Raises
        ------
        EstimatorInputError
            An input is not finite.
        OutOfOrderError
            ``t_s`` is not after the previous wheel sample's.

        """
        if not (math.isfinite(t_s) and math.isfinite(left_angle_rad)
                and math.isfinite(right_angle_rad)):
            raise EstimatorInputError(
                f'wheel sample not finite: t={t_s!r}, left={left_angle_rad!r}, '
                f'right={right_angle_rad!r}')
        last = self._last_wheels
        track = self._track
        yaw_g = track.yaw_at(t_s, self.config.gyro_timeout_s) if self.uses_gyro else None
        if last is None:
            self._last_wheels = (t_s, left_angle_rad, right_angle_rad)
            self._gyro_ref = yaw_g
            self._gyro_ref_segment = track.segment
            self._t_s = t_s
            return False
        t0, left0, right0 = last
        if t_s <= t0:
            raise OutOfOrderError(f'wheel stamp {t_s!r} is not after {t0!r}')
        dt = t_s - t0
        d_left = left_angle_rad - left0
        d_right = right_angle_rad - right0
        if not self._plausible(dt, d_left, d_right):
            self._counts['wheel_outliers'] += 1
            rejected = self._rejected
            if rejected is not None and t_s > rejected[0] and self._plausible(
                    t_s - rejected[0], left_angle_rad - rejected[1],
                    right_angle_rad - rejected[2]):
                self._rejected_run += 1
            else:
                self._rejected_run = 1
            self._rejected = (t_s, left_angle_rad, right_angle_rad)
            if self._rejected_run >= 3:
                # The counters really jumped: continue from here without moving.
                self._counts['wheel_relatches'] += 1
                self._last_wheels = self._rejected
                self._gyro_ref = yaw_g
                self._gyro_ref_segment = track.segment
                self._rejected = None
                self._rejected_run = 0
                self._t_s = t_s
            return False
        self._rejected = None
        self._rejected_run = 0
        eps = self._still_eps_rad
        still = -eps < d_left < eps and -eps < d_right < eps
        self._still_s = self._still_s + dt if still else 0.0
        if yaw_g is not None and self._gyro_ref is not None \
                and self._gyro_ref_segment == track.segment:
            dyaw_gyro: Optional[float] = yaw_g - self._gyro_ref
        else:
            dyaw_gyro = None
        self._gyro_ref = yaw_g
        self._gyro_ref_segment = track.segment
        self._last_wheels = (t_s, left_angle_rad, right_angle_rad)
        self._t_s = t_s
        left_m = self._r * d_left
        right_m = self._r * d_right
        ds, dyaw_enc = wheel_travel_to_body(left_m, right_m, self.config.wheel_separation_m)
        self._counts['wheel_updates'] += 1
        if self.uses_gyro:
            self._gyro_in_use = dyaw_gyro is not None
            if dyaw_gyro is None:
                self._counts['gyro_fallback_steps'] += 1
        self._step(WheelStep(t_s, dt, left_m, right_m, ds, dyaw_enc, dyaw_gyro, still,
                             self._still_s))
        return True

    def pose_at(self, t_s: float) -> Pose2D:
        """
        Return the pose extrapolated from the newest wheel sample to ``t_s``.

        Output only, the state does not change. The distance comes from the last twist;
        the heading change from the gyro track since the newest wheel sample for the
        estimators that use the gyro (raw: over one wheel interval its bias and scale
        error are far below the counts' quantisation), else from the last yaw rate.
        For publishing odometry at a gyro sample's time without waiting for the next
        wheel reading. A ``t_s`` at or before the newest wheel sample, or more than
        ``gyro_timeout`` after it, gives :attr:`pose` unchanged.
        """
        pose = self.pose
        t0 = self._t_s
        if t0 is None or self._last_wheels is None \
                or not (t0 < t_s <= t0 + self.config.gyro_timeout_s):
            return pose
        dt = t_s - t0
        v, w = self._twist
        dyaw = w * dt
        if self.uses_gyro and self._gyro_ref is not None:
            yaw_g = self._track.yaw_at(t_s, 0.0)
            if yaw_g is not None and self._track.segment == self._gyro_ref_segment:
                dyaw = yaw_g - self._gyro_ref
        return integrate_arc(pose, v * dt, dyaw)

    def _plausible(self, dt_s: float, d_left_rad: float, d_right_rad: float) -> bool:
        # Two counts of slack: a slow wheel may tick twice between close stamps.
        limit = self.config.wheel_speed_limit_rad_s * dt_s + 2.0 * self.config.tick_rad
        return -limit <= d_left_rad <= limit and -limit <= d_right_rad <= limit

    # ------------------------------------------------------------------ outputs

    @property
    def t_s(self) -> Optional[float]:
        """Stamp of the newest wheel sample (the time of :attr:`pose`)."""
        return self._t_s

    @property
    def gyro_in_use(self) -> bool:
        """Whether the last wheel interval used the gyro."""
        return self._gyro_in_use

    @property
    def twist(self) -> Tuple[float, float]:
        """``(v_m_s, w_rad_s)`` over the last wheel interval."""
        return self._twist

    @property
    def twist_covariance(self) -> Matrix:
        """2x2 covariance of :attr:`twist` (rows/columns v, w)."""
        return self._twist_cov

    @property
    def stats(self) -> Dict[str, Any]:
        """Counters and estimated quantities for diagnostics."""
        out: Dict[str, Any] = dict(self._counts)
        out['gyro_in_use'] = self._gyro_in_use
        out['standing_still'] = self._still_s > 0.0
        out.update(self._extra_stats())
        return out

    @property
    @abc.abstractmethod
    def pose(self) -> Pose2D:
        """Return the current pose estimate (yaw continuous, not wrapped)."""

    @property
    @abc.abstractmethod
    def pose_covariance(self) -> Matrix:
        """3x3 covariance of :attr:`pose` (rows/columns x, y, yaw)."""

    # ------------------------------------------------------------------ for subclasses

    @abc.abstractmethod
    def _reset_state(self, pose: Pose2D) -> None:
        """Set the state to ``pose`` and the priors."""

    @abc.abstractmethod
    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        """Overwrite the pose part of the state."""

    @abc.abstractmethod
    def _step(self, step: WheelStep) -> None:
        """Advance over one wheel interval."""

    def _extra_stats(self) -> Dict[str, Any]:
        return {}

    def _odometry_variances(self, step: WheelStep) -> Tuple[float, float, float]:
        """
        Variances of the odometry's ``(ds, dyaw)`` over a step and their covariance.

        Slip (variance growing with each wheel's travel) and encoder quantisation (each
        wheel's travel is known to one count; the count error is uniform and, since the
        counts are cumulative, does not accumulate, so it is counted once per step as an
        approximation).
        """
        cfg = self.config
        quant = (self._r * cfg.tick_rad) ** 2 / 12.0
        var_l = cfg.slip_variance_m2_per_m * abs(step.left_m) + quant
        var_r = cfg.slip_variance_m2_per_m * abs(step.right_m) + quant
        inv = self._inv_sep
        return (0.25 * (var_l + var_r), (var_l + var_r) * inv * inv,
                0.5 * (var_r - var_l) * inv)

    def _gyro_variance(self, step: WheelStep) -> float:
        """
        Variance of the raw gyro's heading change over a step (no bias estimation).

        Angle random walk, the turn-on bias taken as an unknown rate, and the scale
        factor. White approximations of errors that are partly systematic, as is usual for
        an odometry covariance.
        """
        cfg = self.config
        dt = step.dt_s
        dyaw = step.dyaw_gyro_rad or 0.0
        return (cfg.gyro_arw_rad_per_sqrt_s ** 2 * dt + (cfg.gyro_bias_std_rad_s * dt) ** 2
                + (cfg.gyro_scale_std * dyaw) ** 2)


def _check_pose(pose: Any) -> Pose2D:
    try:
        p = Pose2D(*(float(v) for v in pose))
    except (TypeError, ValueError):
        raise EstimatorInputError(f'pose must be (x, y, yaw), got {pose!r}') from None
    if not all(math.isfinite(v) for v in p):
        raise EstimatorInputError(f'pose must be finite, got {pose!r}')
    return p


def _check_cov3(cov: Optional[Sequence[Sequence[float]]]) -> Matrix:
    if cov is None:
        return ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    try:
        rows = tuple(tuple(float(v) for v in row) for row in cov)
    except (TypeError, ValueError):
        raise EstimatorInputError(f'covariance must be 3x3 numbers, got {cov!r}') from None
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise EstimatorInputError(f'covariance must be 3x3, got {cov!r}')
    if not all(math.isfinite(v) for r in rows for v in r):
        raise EstimatorInputError(f'covariance must be finite, got {cov!r}')
    if any(rows[i][i] < 0.0 for i in range(3)):
        raise EstimatorInputError(f'covariance diagonal must be >= 0, got {cov!r}')
    # Symmetrise: a caller's rounding must not make the filter's P asymmetric.
    return tuple(tuple(0.5 * (rows[i][j] + rows[j][i]) for j in range(3)) for i in range(3))


class PoseCovariance:
    """
    A 3x3 pose covariance propagated through midpoint odometry steps (pure Python).

    The step ``x += ds cos(m)``, ``y += ds sin(m)``, ``yaw += dyaw`` with
    ``m = yaw + dyaw / 2`` (paper eq. 2-4) is linearised in the pose and in the inputs
    ``(ds, dyaw)``; the inputs' variances come from the estimator's noise model.
    """

    __slots__ = ('xx', 'xy', 'xt', 'yy', 'yt', 'tt')

    def __init__(self, cov: Matrix = ((0.0, 0.0, 0.0),) * 3) -> None:
        self.assign(cov)

    def assign(self, cov: Matrix) -> None:
        """Overwrite with a 3x3 matrix."""
        self.xx, self.xy, self.xt = cov[0][0], cov[0][1], cov[0][2]
        self.yy, self.yt = cov[1][1], cov[1][2]
        self.tt = cov[2][2]

    def propagate(self, yaw_mid_rad: float, ds_m: float, var_ds: float, var_dyaw: float,
                  cov_ds_dyaw: float = 0.0) -> None:
        """Advance through one step (see the class docstring)."""
        c = math.cos(yaw_mid_rad)
        s = math.sin(yaw_mid_rad)
        # F = [[1, 0, a], [0, 1, b], [0, 0, 1]] with a = -ds s, b = ds c.
        a = -ds_m * s
        b = ds_m * c
        xx = self.xx + 2.0 * a * self.xt + a * a * self.tt
        xy = self.xy + a * self.yt + b * self.xt + a * b * self.tt
        xt = self.xt + a * self.tt
        yy = self.yy + 2.0 * b * self.yt + b * b * self.tt
        yt = self.yt + b * self.tt
        # Inputs: G = [[c, a/2], [s, b/2], [0, 1]] applied to cov(ds, dyaw).
        ha = 0.5 * a
        hb = 0.5 * b
        xx += c * c * var_ds + 2.0 * c * ha * cov_ds_dyaw + ha * ha * var_dyaw
        xy += c * s * var_ds + (c * hb + s * ha) * cov_ds_dyaw + ha * hb * var_dyaw
        xt += c * cov_ds_dyaw + ha * var_dyaw
        yy += s * s * var_ds + 2.0 * s * hb * cov_ds_dyaw + hb * hb * var_dyaw
        yt += s * cov_ds_dyaw + hb * var_dyaw
        self.xx, self.xy, self.xt, self.yy, self.yt = xx, xy, xt, yy, yt
        self.tt += var_dyaw

    def matrix(self) -> Matrix:
        """Return the 3x3 matrix."""
        return ((self.xx, self.xy, self.xt), (self.xy, self.yy, self.yt),
                (self.xt, self.yt, self.tt))


class OdometryEstimator(Estimator):
    """
    An estimator that integrates ``(ds, dyaw)`` with paper eq. 2-4 and a 3x3 covariance.

    Subclasses choose the heading change of each step in :meth:`_heading_change` and
    its variance; ``encoder``, ``gyro`` and ``gyrodometry`` are this shape.
    """

    def _reset_state(self, pose: Pose2D) -> None:
        self._pose = pose
        self._cov = PoseCovariance()

    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        self._pose = pose
        self._cov.assign(cov)

    @property
    def pose(self) -> Pose2D:
        """Return the current pose estimate (yaw continuous, not wrapped)."""
        return self._pose

    @property
    def pose_covariance(self) -> Matrix:
        """3x3 covariance of :attr:`pose` (rows/columns x, y, yaw)."""
        return self._cov.matrix()

    @abc.abstractmethod
    def _heading_change(self, step: WheelStep, odo: Tuple[float, float, float]
                        ) -> Tuple[float, float, float]:
        """
        Return ``(dyaw_rad, var_dyaw, cov_ds_dyaw)`` of the step.

        ``odo`` is the odometry's ``(var_ds, var_dyaw, cov_ds_dyaw)``; an estimator that
        takes the encoders' heading change returns their variance and covariance, one that
        takes the gyro's returns its variance and 0 (the two sensors' errors are
        independent).
        """

    def _step(self, step: WheelStep) -> None:
        odo = self._odometry_variances(step)
        dyaw, var_dyaw, cov = self._heading_change(step, odo)
        var_ds = odo[0]
        ds = step.ds_m
        self._cov.propagate(self._pose.yaw + 0.5 * dyaw, ds, var_ds, var_dyaw, cov)
        self._pose = integrate_midpoint(self._pose, ds, dyaw)
        inv_dt = 1.0 / step.dt_s
        self._twist = (ds * inv_dt, dyaw * inv_dt)
        inv2 = inv_dt * inv_dt
        self._twist_cov = ((var_ds * inv2, cov * inv2), (cov * inv2, var_dyaw * inv2))
