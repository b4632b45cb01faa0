"""
CruizCore R1001E emulator: the gyro's error model, its measurement, and its byte stream.

Pure and seedable (no serial I/O, no rclpy). Three layers, each usable on its own:

* :class:`GyroErrorModel` - the error parameters (defaults from the family's published
  performance table, see ``shared/specs/cruizcore.md``);
* :class:`GyroSensorModel` - the device's measurement without bytes: what benchmarks and
  estimator tests use;
* :class:`CruizCoreEmulator` - the byte-exact device: the 8-byte packet stream a real unit
  sends, answers to ``$MIB,RESET`` and ``$MIA``, and fault injection.

Sign: the true yaw rate given to these classes is REP 103 (counter-clockwise positive); the
readings they return are in the DEVICE convention (clockwise positive), as the real unit
reports them. The ``gyro_driver`` node negates them back with ``invert=true``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import random
from typing import Any, List, Mapping, Optional, Tuple

from navkf_ros.devices.cruizcore import (
    ANGLE_LSB_DEG, CommandError, CommandScanner, decode_reading, encode_packet, GyroReading,
    PACKET_SIZE, parse_mia, quantise_rate, RESET_BODY, SUPPORTED_RATES_HZ)

__all__ = ['CruizCoreEmulator', 'GyroErrorModel', 'GyroReading', 'GyroSensorModel']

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
    outputs are quantised to 0.01 deg/s and 0.01 deg with the angle wrapped to
    ``[-angle_wrap_deg, angle_wrap_deg)``.

    Parameters
    ----------
    errors
        The error model.
    seed
        Seed of the private random generator (``None``: nondeterministic).
    angle_wrap_deg
        Half-span at which the device's angle output wraps. The wrap of the R1001E is not
        documented; +/-180 deg is the natural choice and fits in int16.

    """

    def __init__(self, errors: GyroErrorModel = GyroErrorModel(), seed: Optional[int] = 0,
                 angle_wrap_deg: float = 180.0) -> None:
        if not isinstance(errors, GyroErrorModel):
            raise TypeError(f'errors must be a GyroErrorModel, got {type(errors).__name__}')
        _check_seed(seed)
        if not (math.isfinite(angle_wrap_deg)
                and 0.0 < angle_wrap_deg <= 32767 * ANGLE_LSB_DEG):
            raise ValueError(
                f'angle_wrap_deg must be in (0, 327.67] to fit int16, got {angle_wrap_deg!r}')
        self._errors = errors
        self._rng = random.Random(seed)
        self._wrap_deg = float(angle_wrap_deg)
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
        span_lsb = int(round(2.0 * self._wrap_deg / ANGLE_LSB_DEG))
        half_lsb = span_lsb // 2
        raw = int(round(angle_deg / ANGLE_LSB_DEG))
        return (raw + half_lsb) % span_lsb - half_lsb


class CruizCoreEmulator:
    """
    Byte-exact CruizCore device: the stream a real unit would send, driven by true rates.

    Call :meth:`step` often (at least at ``rate_hz``) with the current time and true yaw
    rate (REP 103); it returns the packet bytes due up to that time. Samples are taken on
    a fixed grid of ``1 / rate_hz`` starting at the first :meth:`step`; the true rate is
    taken as constant since the previous call. Host bytes go to :meth:`feed`:

    * ``$MIB,RESET*87`` sets the angle to zero and pauses the output for
      ``reset_pause_s`` (the unit re-estimates its bias; nothing is integrated meanwhile);
    * ``$MIA,...`` with a valid checksum changes the output rate when ``R`` is one of
      25/50/100 Hz (other fields are recorded; the emulator always streams the integer
      format and never stops streaming, not even for OUT=N);
    * a command with a wrong checksum is ignored (counted in ``commands_rejected``).

    Fault injection (attributes, may be changed at any time): ``corrupt_rate`` (per byte,
    the byte is XORed with a random non-zero value), ``drop_rate`` (per byte, the byte is
    lost), ``silent`` (no output at all while set; time and the angle still advance).

    Parameters
    ----------
    errors, seed, angle_wrap_deg
        As for :class:`GyroSensorModel` (faults use a separate generator derived from
        ``seed``, so switching faults on does not change the sensor's noise sequence).
    rate_hz
        Initial output rate: 25, 50 or 100 Hz.
    corrupt_rate, drop_rate
        Per-byte fault probabilities in [0, 1].
    reset_pause_s
        Output pause after ``$MIB,RESET`` [s] (undocumented; drivers wait 0.5 - 1.5 s).

    """

    def __init__(self, errors: GyroErrorModel = GyroErrorModel(), rate_hz: int = 100,
                 seed: Optional[int] = 0, corrupt_rate: float = 0.0, drop_rate: float = 0.0,
                 silent: bool = False, reset_pause_s: float = 0.5,
                 angle_wrap_deg: float = 180.0) -> None:
        self.sensor = GyroSensorModel(errors, seed, angle_wrap_deg)
        self._check_rate(rate_hz)
        if not (math.isfinite(reset_pause_s) and reset_pause_s >= 0.0):
            raise ValueError(f'reset_pause_s must be >= 0, got {reset_pause_s!r}')
        self._rate_hz = int(rate_hz)
        self._fault_rng = random.Random(None if seed is None else f'cruizcore-faults-{seed}')
        self.corrupt_rate = corrupt_rate
        self.drop_rate = drop_rate
        self.silent = bool(silent)
        self.reset_pause_s = float(reset_pause_s)
        self._scanner = CommandScanner()
        self._t_last: Optional[float] = None
        self._t_next: Optional[float] = None
        self._paused_until = -math.inf
        #: Verified commands received, as ``(t_s, body)``.
        self.commands: List[Tuple[float, str]] = []
        self.resets = 0
        self.commands_rejected = 0
        self.baud: Optional[int] = None
        self.fmt: Optional[str] = None
        self.last_reading: Optional[GyroReading] = None
        #: Packets put on the line, and how many of them a fault (corrupt/drop) touched.
        self.packets_sent = 0
        self.packets_hit = 0

    @staticmethod
    def _check_rate(rate_hz: int) -> None:
        if rate_hz not in SUPPORTED_RATES_HZ:
            raise ValueError(f'rate_hz must be one of {SUPPORTED_RATES_HZ}, got {rate_hz!r}')

    @staticmethod
    def _check_probability(name: str, value: float) -> float:
        if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
            raise ValueError(f'{name} must be in [0, 1], got {value!r}')
        return float(value)

    @property
    def corrupt_rate(self) -> float:
        """Return the per-byte probability of corrupting a byte."""
        return self._corrupt_rate

    @corrupt_rate.setter
    def corrupt_rate(self, value: float) -> None:
        self._corrupt_rate = self._check_probability('corrupt_rate', value)

    @property
    def drop_rate(self) -> float:
        """Return the per-byte probability of dropping a byte."""
        return self._drop_rate

    @drop_rate.setter
    def drop_rate(self, value: float) -> None:
        self._drop_rate = self._check_probability('drop_rate', value)

    @property
    def rate_hz(self) -> int:
        """Return the current output rate [Hz]."""
        return self._rate_hz

    @property
    def paused(self) -> bool:
        """Return whether the output is paused after a reset (as of the last step)."""
        return self._t_last is not None and self._t_last < self._paused_until

    def step(self, t_s: float, true_yaw_rate_rad_s: float) -> bytes:
        """
        Advance to ``t_s`` [s] at the true yaw rate (REP 103); return the bytes due.

        A ``t_s`` earlier than the previous call's returns nothing.
        """
        if not math.isfinite(t_s):
            raise ValueError(f't_s must be finite, got {t_s!r}')
        if self._t_next is None:
            self._t_next = t_s
        if self._t_last is not None and t_s < self._t_last:
            return b''
        self._t_last = t_s
        period = 1.0 / self._rate_hz
        out = bytearray()
        # Sample k is due at t_next; a tiny tolerance keeps float grids from slipping.
        while self._t_next <= t_s + 1e-9:
            t_k = self._t_next
            self._t_next = t_k + period
            if t_k < self._paused_until:
                continue
            reading = self.sensor.sample(period, true_yaw_rate_rad_s)
            self.last_reading = reading
            if not self.silent:
                out += encode_packet(reading.rate_raw, reading.angle_raw)
                self.packets_sent += 1
        if not out:
            return b''
        return self._inject_faults(bytes(out))

    def _inject_faults(self, data: bytes) -> bytes:
        if not (self._corrupt_rate or self._drop_rate):
            return data
        rnd = self._fault_rng.random
        randint = self._fault_rng.randint
        out = bytearray()
        for start in range(0, len(data), PACKET_SIZE):
            hit = False
            for b in data[start:start + PACKET_SIZE]:
                if self._drop_rate and rnd() < self._drop_rate:
                    hit = True
                    continue
                if self._corrupt_rate and rnd() < self._corrupt_rate:
                    b ^= randint(1, 255)
                    hit = True
                out.append(b)
            self.packets_hit += hit
        return bytes(out)

    def feed(self, data: bytes, t_s: float) -> None:
        """Receive host->device bytes at time ``t_s`` [s] and act on complete commands."""
        rejected_before = self._scanner.rejected
        for cmd in self._scanner.feed(data):
            if cmd.body == RESET_BODY:
                self.commands.append((t_s, cmd.body))
                self.resets += 1
                self.sensor.reset_angle()
                self._paused_until = t_s + self.reset_pause_s
            elif cmd.name == 'MIA':
                try:
                    settings = parse_mia(cmd)
                except CommandError:
                    self.commands_rejected += 1
                    continue
                if settings.rate_hz is not None and settings.rate_hz not in SUPPORTED_RATES_HZ:
                    self.commands_rejected += 1
                    continue
                self.commands.append((t_s, cmd.body))
                if settings.baud is not None:
                    self.baud = settings.baud
                if settings.fmt is not None:
                    self.fmt = settings.fmt
                if settings.rate_hz is not None and settings.rate_hz != self._rate_hz:
                    self._rate_hz = settings.rate_hz
                    if self._t_next is not None:
                        # Re-anchor the sample grid at the time of the command.
                        anchor = t_s if self._t_last is None else max(t_s, self._t_last)
                        self._t_next = anchor + 1.0 / self._rate_hz
            else:
                self.commands_rejected += 1
        self.commands_rejected += self._scanner.rejected - rejected_before
