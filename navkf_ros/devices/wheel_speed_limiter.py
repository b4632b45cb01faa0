"""
Limits on the wheel speeds sent to a motor board: a maximum speed and acceleration.

Pure code: the motor bridge steps it at its control rate.
"""

from __future__ import annotations

import math
from typing import Tuple


class WheelSpeedLimiter:
    """
    Clamp wheel speed targets to a maximum and ramp them at a maximum acceleration.

    Both limits scale the two wheels together: a target over the speed limit is scaled
    down as a pair, and the step towards the target is shortened as a pair, so the
    ratio of the wheel speeds (the turning radius) is kept while limiting.
    """

    def __init__(self, max_speed_rad_s: float, max_accel_rad_s2: float) -> None:
        if not (math.isfinite(max_speed_rad_s) and max_speed_rad_s > 0.0):
            raise ValueError(f'max_wheel_speed must be positive, got {max_speed_rad_s!r}')
        if not (math.isfinite(max_accel_rad_s2) and max_accel_rad_s2 > 0.0):
            raise ValueError(f'max_wheel_accel must be positive, got {max_accel_rad_s2!r}')
        self.max_speed_rad_s = float(max_speed_rad_s)
        self.max_accel_rad_s2 = float(max_accel_rad_s2)
        self._out = (0.0, 0.0)

    @property
    def output(self) -> Tuple[float, float]:
        """Return the last limited (left, right) speeds [rad/s]."""
        return self._out

    def reset(self) -> None:
        """Set the output to zero at once (a stop)."""
        self._out = (0.0, 0.0)

    def clamp(self, left_rad_s: float, right_rad_s: float) -> Tuple[float, float]:
        """Scale a target pair down so that neither wheel exceeds the maximum speed."""
        if not (math.isfinite(left_rad_s) and math.isfinite(right_rad_s)):
            raise ValueError(f'wheel speeds must be finite, got {(left_rad_s, right_rad_s)!r}')
        peak = max(abs(left_rad_s), abs(right_rad_s))
        if peak <= self.max_speed_rad_s:
            return left_rad_s, right_rad_s
        scale = self.max_speed_rad_s / peak
        return left_rad_s * scale, right_rad_s * scale

    def step(self, left_rad_s: float, right_rad_s: float, dt_s: float) -> Tuple[float, float]:
        """Move the output towards the clamped target by at most ``max_accel * dt_s``."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f'dt_s must be >= 0, got {dt_s!r}')
        target_left, target_right = self.clamp(left_rad_s, right_rad_s)
        d_left = target_left - self._out[0]
        d_right = target_right - self._out[1]
        peak = max(abs(d_left), abs(d_right))
        max_step = self.max_accel_rad_s2 * dt_s
        if peak > max_step:
            scale = max_step / peak
            d_left *= scale
            d_right *= scale
            self._out = (self._out[0] + d_left, self._out[1] + d_right)
        else:
            self._out = (target_left, target_right)
        return self._out
