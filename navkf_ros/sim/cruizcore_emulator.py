"""
CruizCore R1001E emulator: the byte-exact device over the gyro's measurement model.

Pure and seedable (no serial I/O, no rclpy). :class:`CruizCoreEmulator` sends the 8-byte
packet stream a real unit sends (protocol: ``doc/protocols/cruizcore.md``), answers
``$MIB,RESET`` and ``$MIA``, and injects faults. The measurement itself (error model,
quantised readings) is :mod:`navkf_ros.sim.gyro_model`.

Sign: the true yaw rate given to the emulator is REP 103 (counter-clockwise positive); the
readings it sends are in the DEVICE convention (clockwise positive), as the real unit
reports them. The ``gyro_driver`` node negates them back with ``invert=true``.
"""

from __future__ import annotations

import math
import random
from typing import List, Optional, Tuple

from navkf_ros.devices.cruizcore import (
    CommandError, CommandScanner, encode_packet, GyroReading, PACKET_SIZE, parse_mia,
    RESET_BODY, SUPPORTED_RATES_HZ)
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel

__all__ = ['CruizCoreEmulator']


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
    errors, seed, wrap_mode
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
                 wrap_mode: str = 'pm180') -> None:
        self.sensor = GyroSensorModel(errors, seed, wrap_mode)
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
        # step_to_yaw: (t, true heading) of the previous call, true heading at the last sample
        self._yaw_call: Optional[Tuple[float, float]] = None
        self._yaw_at_sample: Optional[float] = None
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

        Every sample due gets the same rate: right when the rate is constant between
        calls. A caller whose calls are uneven and whose rate varies should use
        :meth:`step_to_yaw`. A ``t_s`` earlier than the previous call's returns nothing.
        """
        if not math.isfinite(true_yaw_rate_rad_s):
            raise ValueError(f'true_yaw_rate_rad_s must be finite, got {true_yaw_rate_rad_s!r}')
        return self._advance(t_s, lambda t_k: true_yaw_rate_rad_s)

    def step_to_yaw(self, t_s: float, true_yaw_rad: float) -> bytes:
        """
        Advance to ``t_s`` [s], where the true heading is ``true_yaw_rad`` (REP 103).

        The heading is taken as linear between this call and the previous one, and each
        sample gets the true heading change since the sample before it as its rate, so
        the device angle integrates the true heading exactly, however unevenly the caller
        calls (a loaded machine) and however the rate ripples between calls (a PID-held
        wheel). Sampling the rate once per call instead (:meth:`step`) turns uneven calls
        and a rippling rate into a heading random walk that is not the gyro's.
        """
        if not (math.isfinite(t_s) and math.isfinite(true_yaw_rad)):
            raise ValueError(f't_s and true_yaw_rad must be finite, got {t_s!r}, '
                             f'{true_yaw_rad!r}')
        previous = self._yaw_call
        if previous is not None and t_s < previous[0]:
            return b''
        self._yaw_call = (t_s, true_yaw_rad)
        if previous is None or self._yaw_at_sample is None:
            self._yaw_at_sample = true_yaw_rad
            previous = (t_s, true_yaw_rad)
        t0, yaw0 = previous
        span = t_s - t0
        period = 1.0 / self._rate_hz

        def rate_of_sample(t_k: float) -> float:
            yaw_k = yaw0 + (true_yaw_rad - yaw0) * min(1.0, max(0.0, (t_k - t0) / span)) \
                if span > 0.0 else true_yaw_rad
            rate = (yaw_k - self._yaw_at_sample) / period
            self._yaw_at_sample = yaw_k
            return rate
        return self._advance(t_s, rate_of_sample)

    def _advance(self, t_s: float, rate_of_sample) -> bytes:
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
            rate = rate_of_sample(t_k)   # also for a paused sample: the heading moves on
            if t_k < self._paused_until:
                continue
            reading = self.sensor.sample(period, rate)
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
