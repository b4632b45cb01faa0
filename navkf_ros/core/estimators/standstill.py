"""
:class:`StandstillDetector`: whether the robot stands, and how noisy its gyro is.

A robot stands when both wheels have been at rest for ``hold_s`` AND the gyro's rate,
over the last steps, scatters no more than its noise explains (a robot pushed or carried
while its wheels stand is not still). What the scatter is compared with is the gyro's
noise as configured, or as learned here from earlier standstills when that is larger
(:attr:`arw2`): a part noisier than its configuration is still recognised, within
:data:`SCATTER_FACTOR` of the figure it is compared with, and what it taught is used from
then on.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Deque, Optional, Tuple

#: The rate scatter may be up to this many times the noise's standard deviation.
SCATTER_FACTOR = 4.0
#: Rates kept for the scatter (at least this many must be in before it is judged).
_KEEP = 10
_MIN_SAMPLES = 5


class StandstillDetector:
    """
    Standstill from the wheels and the gyro's rate scatter; the gyro noise it shows.

    Parameters
    ----------
    hold_s
        The wheels must have been still this long.
    arw2
        The configured angle random walk squared [rad^2/s]: a step of ``dt`` has a rate
        variance ``arw2 / dt`` plus the output's quantisation.

    """

    def __init__(self, hold_s: float, arw2: float) -> None:
        self._hold_s = hold_s
        self._arw2_config = arw2
        self._shown_sum = 0.0
        self._shown_n = 0
        self._rates: Deque[Tuple[float, float]] = deque(maxlen=_KEEP)
        self.rejected_by_scatter = 0   # steps with the wheels still but the gyro moving
        self.last_scatter_ratio = 0.0  # the last judged scatter over the expected one

    @property
    def arw2(self) -> float:
        """Return the angle random walk squared in use: the configured or the learned one."""
        return max(self._arw2_config, self.learned_arw2)

    @property
    def learned_arw2(self) -> float:
        """Return the angle random walk squared the standstills showed (0: none yet)."""
        return self._shown_sum / self._shown_n if self._shown_n else 0.0

    def update(self, wheels_still_s: float, dt_s: float, dyaw_gyro_rad: Optional[float],
               quant_rate_var: float) -> bool:
        """
        Take one wheel step; return whether the robot stands (see the module docstring).

        ``wheels_still_s``: how long the wheels have been still (0 while they turn);
        ``dyaw_gyro_rad``: the gyro's heading change over the step (None: no gyro, then
        the wheels alone decide); ``quant_rate_var``: the variance the output's
        quantisation adds to one step's rate.
        """
        if wheels_still_s <= 0.0 or dyaw_gyro_rad is None:
            self._rates.clear()
            return dyaw_gyro_rad is None and wheels_still_s >= self._hold_s
        rates = self._rates
        rates.append((dyaw_gyro_rad / dt_s, dt_s))
        n = len(rates)
        if wheels_still_s < self._hold_s or n < _MIN_SAMPLES:
            return False
        mean = sum(r for r, _ in rates) / n
        var = sum((r - mean) ** 2 for r, _ in rates) / (n - 1)
        dt_mean = sum(d for _, d in rates) / n
        expected = self.arw2 / dt_mean + quant_rate_var
        self.last_scatter_ratio = var / expected if expected > 0.0 else math.inf
        if var > SCATTER_FACTOR ** 2 * expected:
            self.rejected_by_scatter += 1
            return False
        if n == _KEEP and quant_rate_var < self._arw2_config / dt_mean:
            # A full, still window: the gyro's own noise, less what the quantisation adds
            # (learned only where the noise, not the output's resolution, dominates: the
            # steps of a quantised angle are not independent, their scatter is no noise).
            self._shown_sum += max(var - quant_rate_var, 0.0) * dt_mean
            self._shown_n += 1
        return True
