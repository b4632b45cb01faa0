"""
The CruizCore R1001E's measurement without bytes: its error model and its readings.

Pure and seedable (no serial I/O, no rclpy). :class:`GyroErrorModel` holds the error
parameters (defaults from the family's published performance table, see
``doc/protocols/cruizcore.md``); :class:`GyroSensorModel` is the device's measurement,
what benchmarks, the sensor feed and estimator tests use, and what
:class:`navkf_ros.sim.cruizcore_emulator.CruizCoreEmulator` turns into bytes.

Sign: the true yaw rate given to these classes is REP 103 (counter-clockwise positive); the
readings they return are in the DEVICE convention (clockwise positive), as the real unit
reports them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import random
from typing import Any, Mapping, Optional

from navkf_ros.devices.cruizcore import (
    ANGLE_LSB_DEG, decode_reading, GyroReading, quantise_rate)

__all__ = ['GyroErrorModel', 'GyroReading', 'GyroSensorModel', 'MEMS_RATE_LSB_RAD_S',
           'MemsGyroSensorModel', 'WRAP_MODES']

#: The device's angle wrap modes and their periods in angle LSB (0.01 deg).
WRAP_MODES = {'pm180': 36000, 'int16': 65536}

_DEG_PER_H = math.radians(1.0) / 3600.0  # 1 deg/h in rad/s


@dataclass(frozen=True)
class GyroErrorModel:
    """
    Error parameters of the yaw gyro (all in SI units, REP 103 sense).

    The measured rate is ``(1 + scale_factor_error) * true_rate + bias + noise``, where
    the bias starts at ``bias_rad_s`` and performs a random walk with
    ``bias_drift_rad_s_per_sqrt_s``, and ``noise`` is white with ``rate_noise_std_rad_s``
    per sample. The device integrates the measured rate into its angle output, so the
    angle inherits bias, drift, noise (as an angle random walk) and scale factor.

    Defaults (from the family's performance table):

    ``bias_rad_s`` = 5 deg/h
        residual turn-on bias after the unit's own start-up bias estimation; the table
        gives no turn-on figure, half the drift figure is a plausible residual.
    ``bias_drift_rad_s_per_sqrt_s`` = 10 deg/h / sqrt(3600 s)
        the bias wanders by about 10 deg/h (one sigma) over an hour ("bias drift
        10 deg/hour typical").
    ``rate_noise_std_rad_s`` = 0.05 deg/s
        per 100 Hz sample ("rate noise < 0.1 deg/s").
    ``scale_factor_error`` = +0.005
        "0.5 % typical".
    """

    bias_rad_s: float = 5.0 * _DEG_PER_H
    bias_drift_rad_s_per_sqrt_s: float = 10.0 * _DEG_PER_H / 60.0
    rate_noise_std_rad_s: float = math.radians(0.05)
    scale_factor_error: float = 0.005

    def __post_init__(self) -> None:
        """Validate: finite values, non-negative noise and drift, scale error > -1."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f'{f.name} must be a number, got {value!r}')
            if not math.isfinite(value):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
        if self.bias_drift_rad_s_per_sqrt_s < 0.0:
            raise ValueError('bias_drift_rad_s_per_sqrt_s must be >= 0, got '
                             f'{self.bias_drift_rad_s_per_sqrt_s}')
        if self.rate_noise_std_rad_s < 0.0:
            raise ValueError(
                f'rate_noise_std_rad_s must be >= 0, got {self.rate_noise_std_rad_s}')
        if self.scale_factor_error <= -1.0:
            raise ValueError(f'scale_factor_error must be > -1, got {self.scale_factor_error}')

    @classmethod
    def ideal(cls) -> 'GyroErrorModel':
        """Return a model without errors (the device still quantises its output)."""
        return cls(bias_rad_s=0.0, bias_drift_rad_s_per_sqrt_s=0.0,
                   rate_noise_std_rad_s=0.0, scale_factor_error=0.0)

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> 'GyroErrorModel':
        """
        Build a model from a mapping of field names (missing keys keep their default).

        Raises
        ------
        ValueError
            On an unknown key or a bad value.

        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f'unknown gyro error model key(s) {unknown}; known: {sorted(names)}')
        try:
            return cls(**{k: float(v) for k, v in d.items()})
        except (TypeError, ValueError) as exc:
            raise ValueError(f'bad gyro error model value: {exc}') from exc

    def as_dict(self) -> dict:
        """Return the fields as a plain dict (inverse of :meth:`from_mapping`)."""
        return dataclasses.asdict(self)


def _check_seed(seed: Optional[int]) -> None:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise TypeError(f'seed must be an int or None, got {seed!r}')


class GyroSensorModel:
    """
    The device's measurement, without bytes: quantised, device-convention readings.

    Each :meth:`sample` advances the device by ``dt_s``: the bias random walk takes a step,
    the measured rate (scale factor, bias, white noise) is integrated into the device's
    internal angle (kept at full resolution, as the unit does internally), and the
    outputs are quantised to 0.01 deg/s and 0.01 deg with the angle wrapped as
    ``wrap_mode`` says.

    Parameters
    ----------
    errors
        The error model.
    seed
        Seed of the private random generator (``None``: nondeterministic).
    wrap_mode
        How the device's angle output wraps; the R1001E's wrap is undocumented, so both
        plausible behaviours are offered (:data:`WRAP_MODES`): ``'pm180'`` wraps over
        ``[-180, 180)`` deg (period 360 deg); ``'int16'`` lets the int16 angle word
        overflow, i.e. wraps over ``[-327.68, 327.67]`` deg (period 655.36 deg).

    """

    def __init__(self, errors: GyroErrorModel = GyroErrorModel(), seed: Optional[int] = 0,
                 wrap_mode: str = 'pm180') -> None:
        if not isinstance(errors, GyroErrorModel):
            raise TypeError(f'errors must be a GyroErrorModel, got {type(errors).__name__}')
        _check_seed(seed)
        if wrap_mode not in WRAP_MODES:
            raise ValueError(f'wrap_mode must be one of {sorted(WRAP_MODES)}, got {wrap_mode!r}')
        self._errors = errors
        self._rng = random.Random(seed)
        self.wrap_mode = wrap_mode
        self._span_lsb = WRAP_MODES[wrap_mode]
        self._bias_rad_s = errors.bias_rad_s
        self._angle_rad = 0.0  # internal angle, REP 103 sense, unwrapped, full resolution

    @property
    def errors(self) -> GyroErrorModel:
        """Return the error model."""
        return self._errors

    @property
    def bias_rad_s(self) -> float:
        """Return the current bias [rad/s] (REP 103 sense), for evaluation."""
        return self._bias_rad_s

    @property
    def internal_angle_rad(self) -> float:
        """Return the device's unquantised, unwrapped angle (REP 103 sense)."""
        return self._angle_rad

    def reset_angle(self) -> None:
        """Set the device's integrated angle to zero (what ``$MIB,RESET`` does)."""
        self._angle_rad = 0.0

    def sample(self, dt_s: float, true_yaw_rate_rad_s: float) -> GyroReading:
        """
        Advance by ``dt_s`` at the true yaw rate (REP 103) and return the device's reading.

        Returns
        -------
        GyroReading
            Device convention (clockwise positive), quantised, angle wrapped.

        """
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be positive and finite, got {dt_s!r}')
        if not math.isfinite(true_yaw_rate_rad_s):
            raise ValueError(f'true_yaw_rate_rad_s must be finite, got {true_yaw_rate_rad_s!r}')
        e = self._errors
        gauss = self._rng.gauss
        if e.bias_drift_rad_s_per_sqrt_s:
            self._bias_rad_s += e.bias_drift_rad_s_per_sqrt_s * math.sqrt(dt_s) * gauss(0.0, 1.0)
        measured = (1.0 + e.scale_factor_error) * true_yaw_rate_rad_s + self._bias_rad_s
        if e.rate_noise_std_rad_s:
            measured += e.rate_noise_std_rad_s * gauss(0.0, 1.0)
        self._angle_rad += measured * dt_s
        # Device convention: clockwise positive.
        rate_raw = quantise_rate(-math.degrees(measured))
        angle_raw = self._wrapped_angle_raw(-math.degrees(self._angle_rad))
        return decode_reading(rate_raw, angle_raw)

    def _wrapped_angle_raw(self, angle_deg: float) -> int:
        span_lsb = self._span_lsb
        half_lsb = span_lsb // 2
        raw = int(round(angle_deg / ANGLE_LSB_DEG))
        return (raw + half_lsb) % span_lsb - half_lsb


#: A hobby MEMS part's rate resolution: 1/64 deg/s (a real lawn robot's gyro).
MEMS_RATE_LSB_RAD_S = math.radians(1.0 / 64.0)


class MemsGyroSensorModel(GyroSensorModel):
    """
    A hobby MEMS yaw gyro: its rate quantised to ``rate_lsb_rad_s``, an on-board heading.

    The same error model as :class:`GyroSensorModel` (scale, bias with its random walk,
    white noise); the rate output is rounded to ``rate_lsb_rad_s`` (default 1/64 deg/s),
    the heading (what an IMU's on-board fusion publishes as its orientation) is the
    measured rate integrated at full resolution, wrapped to [-pi, pi). Readings in the
    device convention (clockwise positive) as :class:`GyroSensorModel`'s; ``rate_raw``
    counts the rate's LSB, ``angle_raw`` is 0 (no integer angle word).
    """

    def __init__(self, errors: GyroErrorModel = GyroErrorModel(), seed: Optional[int] = 0,
                 rate_lsb_rad_s: float = MEMS_RATE_LSB_RAD_S) -> None:
        super().__init__(errors, seed)
        if not (math.isfinite(rate_lsb_rad_s) and rate_lsb_rad_s > 0.0):
            raise ValueError(f'rate_lsb_rad_s must be positive, got {rate_lsb_rad_s!r}')
        self._lsb = rate_lsb_rad_s

    def sample(self, dt_s: float, true_yaw_rate_rad_s: float) -> GyroReading:
        """Advance by ``dt_s`` at the true yaw rate (REP 103); return the reading."""
        angle_before = self._angle_rad
        super().sample(dt_s, true_yaw_rate_rad_s)
        measured = (self._angle_rad - angle_before) / dt_s
        rate_raw = int(round(-measured / self._lsb))
        angle = math.remainder(-self._angle_rad, 2.0 * math.pi)
        return GyroReading(rate_raw, 0, rate_raw * self._lsb, angle)
