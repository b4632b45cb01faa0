"""
A wheel's speed step: rise time, steady-state error, and the smallest command that moves.

From a wheel's angle samples after a step of its commanded speed (the step at ``t = 0``):
the speed is the angle's slope between samples, the rise time the time from 10 % to
90 % of the commanded speed (the first crossings), the steady-state error the mean speed
over the last third of the record against the command. :func:`smallest_moving_command`
takes the commands tried from rest, in any order, and the angle each one moved the wheel.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

from navkf_ros.core.kinematics import wheel_speed_to_ticks_per_frame
import numpy as np


@dataclass(frozen=True)
class StepResponse:
    """The figures of one speed step (speeds in rad/s, times in s)."""

    command_rad_s: float
    rise_time_s: Optional[float]
    steady_speed_rad_s: float
    steady_state_error: float
    peak_speed_rad_s: float

    @property
    def overshoot(self) -> float:
        """Return the peak speed over the command, less one (0 without overshoot)."""
        return max(0.0, self.peak_speed_rad_s / self.command_rad_s - 1.0)


def wheel_speeds(times_s: Sequence[float],
                 angles_rad: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``(mid times, speeds)`` of angle samples (slope between neighbours)."""
    t = np.asarray(times_s, dtype=float)
    a = np.asarray(angles_rad, dtype=float)
    if t.shape != a.shape or t.size < 3:
        raise ValueError('need at least 3 samples, as many times as angles')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
        raise ValueError('samples must be finite')
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        raise ValueError('sample times must increase')
    return 0.5 * (t[1:] + t[:-1]), np.diff(a) / dt


def step_response(times_s: Sequence[float], angles_rad: Sequence[float],
                  command_rad_s: float) -> StepResponse:
    """Return the figures of a step to ``command_rad_s`` at ``t = 0`` (see the module)."""
    if not math.isfinite(command_rad_s) or command_rad_s == 0.0:
        raise ValueError(f'command_rad_s must be non-zero and finite, got {command_rad_s!r}')
    mid, speeds = wheel_speeds(times_s, angles_rad)
    after = mid >= 0.0
    mid, speeds = mid[after], speeds[after]
    if speeds.size < 3:
        raise ValueError('need at least 3 speed samples after the step')
    sign = math.copysign(1.0, command_rad_s)
    rel = speeds * sign / abs(command_rad_s)
    rise = None
    low = np.nonzero(rel >= 0.1)[0]
    high = np.nonzero(rel >= 0.9)[0]
    if low.size and high.size:
        rise = float(_crossing(mid, rel, 0.9, high[0]) - _crossing(mid, rel, 0.1, low[0]))
    steady = float(np.mean(speeds[-max(1, speeds.size // 3):]))
    return StepResponse(float(command_rad_s), rise, steady,
                        (steady - command_rad_s) / command_rad_s,
                        float(sign * np.max(speeds * sign)))


def _crossing(t: np.ndarray, y: np.ndarray, level: float, index: int) -> float:
    """Return the time ``y`` crosses ``level`` between ``index - 1`` and ``index``."""
    if index == 0 or y[index] == y[index - 1]:
        return float(t[index])
    frac = (level - y[index - 1]) / (y[index] - y[index - 1])
    return float(t[index - 1] + frac * (t[index] - t[index - 1]))


def smallest_moving_command(trials: Sequence[Tuple[float, float]],
                            moved_rad: float = 0.05) -> Optional[float]:
    """
    Return the smallest command magnitude that moved the wheel from rest, or None.

    ``trials`` are ``(command_rad_s, angle moved [rad])``; a trial moved when the wheel
    turned at least ``moved_rad`` in the command's direction. A smaller command that
    moved above a larger one that did not is still the answer (the smallest that moved).
    """
    moving = [abs(c) for c, moved in trials if c != 0.0 and moved * math.copysign(1.0, c)
              >= moved_rad]
    return min(moving) if moving else None


def counts_per_frame(speed_rad_s: float, ticks_per_rev: float, pid_rate_hz: float) -> int:
    """Return the board's ``m`` argument for a speed (rounded counts per PID frame)."""
    return int(round(wheel_speed_to_ticks_per_frame(speed_rad_s, ticks_per_rev, pid_rate_hz)))
