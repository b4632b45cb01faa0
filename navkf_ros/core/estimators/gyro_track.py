"""
:class:`GyroTrack`: the gyro's heading as a continuous function of stamp time.

The estimators are wheel-clocked (see :mod:`navkf_ros.core.estimators.base`): gyro
samples only extend the track, and each wheel interval reads the gyro's heading change
over the same interval off it.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Deque, Optional, Tuple

from navkf_ros.core.estimators.config import GYRO_INPUTS
from navkf_ros.core.estimators.errors import EstimatorInputError, OutOfOrderError
from navkf_ros.core.kinematics import AngleUnwrapper


_NEEDS = {'angle': 'yaw_rad', 'rate': 'yaw_rate_rad_s', 'auto': 'yaw_rad or yaw_rate_rad_s'}


class GyroTrack:
    """
    The gyro's heading as a continuous function of (stamp) time.

    ``'angle'`` input: the device's integrated angle, unwrapped (it may wrap at any span
    of 2 pi); ``'rate'`` input: the rates are integrated, each sample taken as the mean
    rate over the period that ends at its stamp (what a gyro with a 50 Hz bandwidth
    sampled at 100 Hz outputs); ``'auto'``: each sample is taken as the angle when it
    carries one, else as the rate (:attr:`kind` says which the current segment holds; a
    change of kind starts a new segment). A gap longer than ``gap_s`` starts a new
    segment: a heading change is only read within one segment.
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
        self._kind: Optional[str] = None if mode == 'auto' else mode
        self.segment = 0

    @property
    def mode(self) -> str:
        """``'angle'``, ``'rate'`` or ``'auto'``."""
        return self._mode

    @property
    def kind(self) -> Optional[str]:
        """Return what the segment's samples are: ``'angle'``, ``'rate'`` (None: none yet)."""
        return self._kind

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
        kind = self._mode
        if kind == 'auto':
            kind = 'angle' if yaw_rad is not None else 'rate'
        value = yaw_rad if kind == 'angle' else yaw_rate_rad_s
        if value is None:
            raise EstimatorInputError(
                f"gyro_input '{self._mode}' needs " + _NEEDS[self._mode])
        if not (math.isfinite(value) and math.isfinite(t_s)):
            raise EstimatorInputError(f'gyro sample not finite: t={t_s!r}, value={value!r}')
        samples = self._samples
        if samples:
            t_last = samples[-1][0]
            if t_s <= t_last:
                raise OutOfOrderError(f'gyro stamp {t_s!r} is not after {t_last!r}')
            if t_s - t_last > self._gap_s or kind != self._kind:
                self.clear()
        self._kind = kind
        if kind == 'angle':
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
