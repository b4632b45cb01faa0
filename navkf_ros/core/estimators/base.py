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
import copy
import math
from typing import Any, Deque, Dict, NamedTuple, Optional, Sequence, Tuple

from navkf_ros.core.estimators.config import EstimatorConfig
from navkf_ros.core.estimators.errors import EstimatorInputError, OutOfOrderError
from navkf_ros.core.estimators.gyro_track import GyroTrack
from navkf_ros.core.kinematics import (
    integrate_arc, Pose2D, wheel_radii, wheel_travel, wheel_travel_to_body)
import numpy as np

#: A small matrix as nested tuples (row-major), what the estimators' outputs are.
Matrix = Tuple[Tuple[float, ...], ...]

#: State members of these types are shared, not copied, by :meth:`Estimator.snapshot`
#: (every tuple in an estimator's state holds numbers).
_SHARED = (int, float, bool, str, type(None), tuple)


def _copy_state(value: Any) -> Any:
    """Copy a piece of estimator state: containers and objects anew, numbers shared."""
    if isinstance(value, _SHARED):
        return value
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, list):
        return [_copy_state(v) for v in value]
    if isinstance(value, dict):
        return {k: _copy_state(v) for k, v in value.items()}
    if isinstance(value, deque):
        return deque((_copy_state(v) for v in value), value.maxlen)
    new = copy.copy(value)   # an object: its attributes copied in turn
    for name in getattr(type(value), '__slots__', ()):
        object.__setattr__(new, name, _copy_state(getattr(value, name)))
    if hasattr(value, '__dict__'):
        new.__dict__ = {k: _copy_state(v) for k, v in value.__dict__.items()}
    return new


class Event(NamedTuple):
    """A warning of an estimator: ``seq`` (1, 2, ...), the wheel stamp, its kind and text."""

    seq: int
    t_s: Optional[float]
    kind: str
    text: str


_EVENTS_KEPT = 32


class WheelStep(NamedTuple):
    """
    What happened over one wheel interval, as the estimators consume it.

    ``left_m``/``right_m`` are the wheels' travel from the encoders with each wheel's
    radius (the nominal one times its multiplier); ``ds_m``/``dyaw_enc_rad`` the
    odometry's distance and heading change;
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
        self._radii = wheel_radii(config.wheel_radius_m, config.left_wheel_radius_multiplier,
                                  config.right_wheel_radius_multiplier)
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
        self._events: Deque[Event] = deque(maxlen=_EVENTS_KEPT)
        self._event_seq = 0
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
                self._record_event('wheel readings', 'three implausible wheel readings in '
                                   'a row that agree with each other: continued from them '
                                   '(the counters jumped)')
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
        left_m, right_m = wheel_travel(d_left, d_right, self._radii)
        ds, dyaw_enc = wheel_travel_to_body(left_m, right_m, self.config.wheel_separation_m)
        self._counts['wheel_updates'] += 1
        if self.uses_gyro:
            self._gyro_in_use = dyaw_gyro is not None
            if dyaw_gyro is None:
                self._counts['gyro_fallback_steps'] += 1
        self._step(WheelStep(t_s, dt, left_m, right_m, ds, dyaw_enc, dyaw_gyro, still,
                             self._still_s))
        return True

    def snapshot(self) -> Dict[str, Any]:
        """
        Return a copy of the whole state (filter, learned values, gyro track, counters).

        For rewinding: :meth:`restore` puts it back. The configuration is shared.
        """
        return {k: v if k == 'config' else _copy_state(v) for k, v in self.__dict__.items()}

    def restore(self, state: Dict[str, Any]) -> None:
        """Put back a :meth:`snapshot` (it becomes the live state: restore it only once)."""
        self.__dict__.update(state)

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
    def events(self) -> Tuple[Event, ...]:
        """
        Return the latest warnings (at most ``_EVENTS_KEPT``), oldest first.

        A gate that rejected a run of inputs of one kind, and what the estimator did
        about it. ``seq`` increases by one per event: a caller logs those newer than the
        last it logged (a rewind may repeat an event with the seq it had).
        """
        return tuple(self._events)

    def _record_event(self, kind: str, text: str) -> None:
        self._event_seq += 1
        self._events.append(Event(self._event_seq, self._t_s, kind, text))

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
