"""
The velocity profile: speed and acceleration limits, approach slow-down, turning in place.

The published quadratic-curve law has no acceleration limits and stops abruptly inside an
end radius. :class:`VelocityProfile` turns a law's request into a command that

* never exceeds ``max_linear_speed`` / ``max_angular_speed``;
* changes by at most ``max_*_accel * dt`` per control period (a rate limiter on the
  previous command); when the yaw rate is clipped the linear speed is scaled with it where
  the linear limit allows, so the curvature the law asked for is kept;
* slows down on approach along :func:`stopping_speed`, the fastest speed from which the
  robot can still stop at the goal with the deceleration limit, blended into a linear
  approach ``v ~ gain * distance`` near the goal so the last centimetres are an
  exponential approach (no overshoot, no chatter at the stop);
* turns in place to a heading with the same shape of profile on the angle.

:func:`trapezoid_time_s` and :func:`minimum_time_s` give the minimum time the limits allow
(the benchmark's reference).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Tuple


def _positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive finite number, got {value!r}')


@dataclass(frozen=True)
class MotionLimits:
    """
    Speed and acceleration limits of the base.

    Attributes
    ----------
    max_linear_speed_m_s, max_angular_speed_rad_s
        Speed limits [m/s], [rad/s].
    max_linear_accel_m_s2, max_angular_accel_rad_s2
        Acceleration (and deceleration) limits [m/s^2], [rad/s^2].

    """

    max_linear_speed_m_s: float = 0.3
    max_angular_speed_rad_s: float = 1.5
    max_linear_accel_m_s2: float = 0.5
    max_angular_accel_rad_s2: float = 2.0

    def __post_init__(self) -> None:
        """Validate: every limit positive and finite; raise ValueError naming it."""
        for name in ('max_linear_speed_m_s', 'max_angular_speed_rad_s',
                     'max_linear_accel_m_s2', 'max_angular_accel_rad_s2'):
            _positive(name, getattr(self, name))


def stopping_speed(distance: float, decel: float, gain_1_s: float) -> float:
    """
    Highest speed toward a stop ``distance`` away: ``sqrt(2 a d + (a/k)^2) - a/k``.

    For a large distance this is ``sqrt(2 a d)`` (braking at ``a``); near zero it is
    ``k d`` (an exponential approach with time constant ``1/k``). Its deceleration
    ``v dv/dd = a (1 - (a/k) / sqrt(2 a d + (a/k)^2))`` stays below ``a`` everywhere.
    Works for linear [m, m/s] and angular [rad, rad/s] motion alike.
    """
    if distance <= 0.0:
        return 0.0
    c = decel / gain_1_s
    return math.sqrt(2.0 * decel * distance + c * c) - c


def _step_toward(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


class VelocityProfile:
    """
    Turns law requests into rate-limited (v, w) commands, remembering the last command.

    Parameters
    ----------
    limits
        The base's speed and acceleration limits.
    approach_gain_1_s
        ``k`` of :func:`stopping_speed` for the approach to the goal position [1/s].
    rotate_gain_1_s
        ``k`` of :func:`stopping_speed` for turns in place [1/s].
    decel_margin
        Fraction of the acceleration limits the approach profiles plan with (< 1), so
        the rate limiter, which enforces the full limit, never has to cut in while
        braking (which would make the robot late to slow down and overshoot).
    min_linear_speed_m_s, min_angular_speed_rad_s
        Floors of the speed toward a goal not yet reached [m/s], [rad/s]: a motor board
        whose PID works in whole encoder counts per frame does not start a wheel below
        a minimum count per frame, and an exponential approach would stall there.

    """

    def __init__(self, limits: MotionLimits, approach_gain_1_s: float = 3.0,
                 rotate_gain_1_s: float = 3.0, decel_margin: float = 0.9,
                 min_linear_speed_m_s: float = 0.0,
                 min_angular_speed_rad_s: float = 0.0) -> None:
        _positive('approach_gain_1_s', approach_gain_1_s)
        _positive('rotate_gain_1_s', rotate_gain_1_s)
        if not 0.0 < decel_margin <= 1.0:
            raise ValueError(f'decel_margin must be in (0, 1], got {decel_margin!r}')
        for name, value, top in (
                ('min_linear_speed_m_s', min_linear_speed_m_s, limits.max_linear_speed_m_s),
                ('min_angular_speed_rad_s', min_angular_speed_rad_s,
                 limits.max_angular_speed_rad_s)):
            if isinstance(value, bool) or not (math.isfinite(value) and 0.0 <= value <= top):
                raise ValueError(f'{name} must be in [0, {top}], got {value!r}')
        self.limits = limits
        self._v_min, self._w_min = min_linear_speed_m_s, min_angular_speed_rad_s
        self._k_lin, self._k_ang = approach_gain_1_s, rotate_gain_1_s
        self._margin = decel_margin
        self.reset()

    @property
    def command(self) -> Tuple[float, float]:
        """Return the last command: v [m/s], w [rad/s]."""
        return self._v, self._w

    def reset(self, v_m_s: float = 0.0, w_rad_s: float = 0.0) -> None:
        """Set the command the next step is rate-limited from (the robot's motion now)."""
        lim = self.limits
        self._v = max(-lim.max_linear_speed_m_s, min(lim.max_linear_speed_m_s, v_m_s))
        self._w = max(-lim.max_angular_speed_rad_s, min(lim.max_angular_speed_rad_s, w_rad_s))

    def approach_speed(self, distance_m: float) -> float:
        """Speed limit toward a stop ``distance_m`` ahead [m/s]."""
        return stopping_speed(distance_m, self._margin * self.limits.max_linear_accel_m_s2,
                              self._k_lin)

    def rotation_speed(self, angle_rad: float) -> float:
        """Yaw-rate limit toward a stop after turning ``|angle_rad|`` [rad/s]."""
        return stopping_speed(abs(angle_rad),
                              self._margin * self.limits.max_angular_accel_rad_s2, self._k_ang)

    def track(self, v_request_m_s: float, curvature_1_m: float, remaining_m: float,
              dt_s: float) -> Tuple[float, float]:
        """
        Command for driving along a curvature, stopping after ``remaining_m``.

        The speed is the smallest of the law's ``|v_request|``, ``max_linear_speed``,
        ``max_angular_speed / |curvature|`` and the approach speed (but not below the
        floor while there is distance left), with the law's sign.
        """
        lim = self.limits
        speed = min(abs(v_request_m_s), lim.max_linear_speed_m_s,
                    self.approach_speed(remaining_m))
        if curvature_1_m != 0.0:
            speed = min(speed, lim.max_angular_speed_rad_s / abs(curvature_1_m))
        if remaining_m > 0.0 and v_request_m_s != 0.0:
            speed = max(speed, self._v_min)
        v_target = math.copysign(speed, v_request_m_s)
        dv = lim.max_linear_accel_m_s2 * dt_s
        dw = lim.max_angular_accel_rad_s2 * dt_s
        v = _step_toward(self._v, v_target, dv)
        w_target = curvature_1_m * v
        w = _step_toward(self._w, w_target, dw)
        if w != w_target and curvature_1_m != 0.0:
            # The yaw rate could not follow: slow down with it to keep the curvature, as
            # far as the linear limit lets the speed drop this period.
            v_keep = w / curvature_1_m
            if v_keep * v >= 0.0 and abs(v_keep) < abs(v):
                v = _step_toward(self._v, v_keep, dv)
        return self._set(v, w)

    def rotate(self, angle_rad: float, dt_s: float) -> Tuple[float, float]:
        """Command for turning in place through ``angle_rad`` (signed); v brakes to 0."""
        lim = self.limits
        rate = min(lim.max_angular_speed_rad_s,
                   max(self._w_min, self.rotation_speed(angle_rad)))
        w_target = math.copysign(rate, angle_rad) if angle_rad != 0.0 else 0.0
        v = _step_toward(self._v, 0.0, lim.max_linear_accel_m_s2 * dt_s)
        w = _step_toward(self._w, w_target, lim.max_angular_accel_rad_s2 * dt_s)
        return self._set(v, w)

    def stop(self, dt_s: float) -> Tuple[float, float]:
        """Command for braking to a standstill within the acceleration limits."""
        lim = self.limits
        v = _step_toward(self._v, 0.0, lim.max_linear_accel_m_s2 * dt_s)
        w = _step_toward(self._w, 0.0, lim.max_angular_accel_rad_s2 * dt_s)
        return self._set(v, w)

    def _set(self, v: float, w: float) -> Tuple[float, float]:
        lim = self.limits
        self._v = max(-lim.max_linear_speed_m_s, min(lim.max_linear_speed_m_s, v))
        self._w = max(-lim.max_angular_speed_rad_s, min(lim.max_angular_speed_rad_s, w))
        return self._v, self._w


def trapezoid_time_s(distance: float, max_speed: float, max_accel: float) -> float:
    """
    Minimum rest-to-rest time over ``distance`` with a speed and an acceleration limit.

    ``d / v + v / a`` when the speed limit is reached (``d >= v^2 / a``), else the
    triangular ``2 sqrt(d / a)``. Linear or angular units alike.
    """
    _positive('max_speed', max_speed)
    _positive('max_accel', max_accel)
    distance = abs(distance)
    if distance >= max_speed * max_speed / max_accel:
        return distance / max_speed + max_speed / max_accel
    return 2.0 * math.sqrt(distance / max_accel)


def minimum_time_s(path_length_m: float, start_turn_rad: float, end_turn_rad: float,
                   limits: MotionLimits) -> float:
    """
    Minimum time to follow a reference path exactly, from rest to rest.

    Turn in place through ``start_turn_rad`` (onto the path's first direction), drive its
    ``path_length_m`` with the linear limits, turn in place through ``end_turn_rad``
    (to the goal heading). Curvature speed limits are ignored, so on a curved path this
    is a lower bound.
    """
    t = trapezoid_time_s(path_length_m, limits.max_linear_speed_m_s,
                         limits.max_linear_accel_m_s2)
    for turn in (start_turn_rad, end_turn_rad):
        t += trapezoid_time_s(turn, limits.max_angular_speed_rad_s,
                              limits.max_angular_accel_rad_s2)
    return t
