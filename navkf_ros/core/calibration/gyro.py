"""
The gyro standing still (bias, noise, overlapping Allan deviation) and its scale factor.

:func:`allan_deviation` is the overlapping Allan deviation (IEEE Std 952, the estimator
with all overlapping clusters) of a rate series at a fixed sample period, computed from
the integrated angle: ``sigma^2(tau) = <(theta_{k+2m} - 2 theta_{k+m} + theta_k)^2> /
(2 tau^2)``. On its log-log plot white rate noise is the slope -1/2 (its value at
``tau = 1 s`` is the angle random walk), the flat bottom the bias instability (divided by
0.664 by the usual convention). :func:`still_gyro` gives the bias (the mean rate), its
standard error (the Allan deviation at the longest cluster that fits twice, an honest
figure when the bias wanders), and the noise. :func:`gyro_scale_from_turn` is the scale
factor from whole turns against a floor mark.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

from navkf_ros.core.calibration.spin import true_turn_rad
import numpy as np

DEG_PER_H = math.radians(1.0) / 3600.0   # 1 deg/h in rad/s


def allan_deviation(rates_rad_s: Sequence[float], dt_s: float,
                    points_per_decade: int = 8) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return ``(taus_s, adev_rad_s)``: the overlapping Allan deviation of a rate series.

    Cluster sizes are log-spaced, from one sample up to a third of the series.

    Raises
    ------
    ValueError
        Fewer than 10 samples, a non-finite sample, or a bad ``dt_s``.

    """
    rates = np.asarray(rates_rad_s, dtype=float)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f'dt_s must be a positive finite number, got {dt_s!r}')
    if rates.ndim != 1 or rates.size < 10:
        raise ValueError(f'need at least 10 rate samples, got {rates.size}')
    if not np.all(np.isfinite(rates)):
        raise ValueError('rate samples must be finite')
    n = rates.size
    theta = np.concatenate(([0.0], np.cumsum(rates) * dt_s))
    max_m = max(1, n // 3)
    sizes = np.unique(np.round(np.logspace(
        0.0, math.log10(max_m), max(2, int(points_per_decade * math.log10(max_m)) + 1)))
        .astype(int))
    taus, adevs = [], []
    for m in sizes:
        diff = theta[2 * m:] - 2.0 * theta[m:-m] + theta[:-2 * m]
        tau = m * dt_s
        taus.append(tau)
        adevs.append(math.sqrt(float(np.mean(diff * diff)) / (2.0 * tau * tau)))
    return np.array(taus), np.array(adevs)


@dataclass(frozen=True)
class StillGyro:
    """The gyro standing still: figures in rad/s (``*_deg_h`` properties for people)."""

    bias_rad_s: float
    bias_uncertainty_rad_s: float
    noise_std_rad_s: float
    angle_random_walk_rad_sqrt_s: float
    bias_instability_rad_s: float
    duration_s: float
    samples: int
    taus_s: np.ndarray
    adev_rad_s: np.ndarray

    @property
    def bias_deg_h(self) -> float:
        """Return the bias [deg/h]."""
        return self.bias_rad_s / DEG_PER_H

    @property
    def bias_uncertainty_deg_h(self) -> float:
        """Return the bias's standard error [deg/h]."""
        return self.bias_uncertainty_rad_s / DEG_PER_H


def still_gyro(rates_rad_s: Sequence[float], dt_s: float) -> StillGyro:
    """Return the bias, its uncertainty, the noise and the Allan deviation of a still gyro."""
    rates = np.asarray(rates_rad_s, dtype=float)
    taus, adev = allan_deviation(rates, dt_s)
    duration = rates.size * dt_s
    # White noise: sigma(tau) sqrt(tau) is flat; at tau = 1 s it is the angle random walk
    # (read off the shortest clusters, where white noise dominates).
    arw = float(adev[0] * math.sqrt(taus[0]))
    # The mean over T has the spread of the Allan deviation at tau = T (white noise and
    # slow wander alike); the longest cluster computed is T / 3, scaled by sqrt(3) down.
    uncertainty = float(adev[-1] * math.sqrt(taus[-1] / duration))
    return StillGyro(float(np.mean(rates)), uncertainty, float(np.std(rates)), arw,
                     float(np.min(adev)) / 0.664, duration, int(rates.size), taus, adev)


def gyro_scale_from_turn(gyro_turn_rad: float, past_mark_rad: float,
                         gyro_bias_rad_s: float = 0.0, duration_s: float = 0.0,
                         gyro_scale: float = 1.0) -> Tuple[float, float]:
    """
    Return ``(true turn [rad], new gyro scale)`` from whole turns against a floor mark.

    The gyro's turn (the driver's output, bias times duration taken off) decides the
    number of full turns; ``past_mark_rad`` as :func:`~.spin.true_turn_rad`. The new scale
    replaces ``gyro_scale`` (the driver's ``scale`` during the turns).
    """
    turn = gyro_turn_rad - gyro_bias_rad_s * duration_s
    if abs(turn) < 2.0 * math.pi * 0.9:
        raise ValueError(f'turn at least one full turn, the gyro saw '
                         f'{math.degrees(turn):.1f} deg')
    true_turn = true_turn_rad(turn, past_mark_rad)
    ratio = turn / true_turn
    if not 0.8 < ratio < 1.25:
        raise ValueError(f'gyro turn {math.degrees(turn):.1f} deg against a true '
                         f'{math.degrees(true_turn):.1f} deg: not a calibration')
    return true_turn, gyro_scale / ratio


def stamps_period_s(stamps_s: Sequence[float]) -> Optional[float]:
    """Return the median sample period of a series of stamps [s], or None if too few."""
    stamps = np.asarray(stamps_s, dtype=float)
    if stamps.size < 3:
        return None
    steps = np.diff(stamps)
    steps = steps[steps > 0.0]
    return float(np.median(steps)) if steps.size else None
