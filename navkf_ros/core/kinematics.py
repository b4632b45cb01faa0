"""
Differential-drive kinematics: the one place the wheel/body formulas live.

Conventions (REP 103): x forward, y left, yaw counter-clockwise positive, SI units.
Wheel speeds are positive when the wheel drives the robot forward.

Paper eq. 1 is ``v = r/2 (w_r + w_l)``, ``w = r/L (w_r - w_l)`` with ``L`` the
distance between the wheel contact points (``wheel_separation``); eq. 2-4 are the
midpoint pose update implemented by :func:`integrate_midpoint`.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Tuple

TWO_PI = 2.0 * math.pi


class Pose2D(NamedTuple):
    """A planar pose: ``x`` [m], ``y`` [m], ``yaw`` [rad] (not necessarily wrapped)."""

    x: float
    y: float
    yaw: float


def _check_geometry(wheel_radius_m: float, wheel_separation_m: float) -> None:
    if not (math.isfinite(wheel_radius_m) and wheel_radius_m > 0.0):
        raise ValueError(f'wheel_radius must be a positive finite number, got {wheel_radius_m!r}')
    if not (math.isfinite(wheel_separation_m) and wheel_separation_m > 0.0):
        raise ValueError(
            f'wheel_separation must be a positive finite number, got {wheel_separation_m!r}')


def _check_multiplier(name: str, value: float) -> None:
    if isinstance(value, bool) or not (isinstance(value, (int, float))
                                       and math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive finite number, got {value!r}')


class WheelRadii(NamedTuple):
    """Each wheel's effective rolling radius [m]."""

    left_m: float
    right_m: float


def wheel_radii(wheel_radius_m: float, left_multiplier: float = 1.0,
                right_multiplier: float = 1.0) -> WheelRadii:
    """
    Return the per-wheel radii: the nominal radius times each wheel's multiplier.

    The multipliers are diff_drive_controller's ``left_wheel_radius_multiplier`` and
    ``right_wheel_radius_multiplier`` (UMBmark: ``2 / (E_d + 1)`` and
    ``2 E_d / (E_d + 1)``, which keep the mean radius). Every conversion between wheel
    angles and ground travel in this package goes through here.

    Raises
    ------
    ValueError
        The radius or a multiplier is not a positive finite number.

    """
    if not (math.isfinite(wheel_radius_m) and wheel_radius_m > 0.0):
        raise ValueError(f'wheel_radius must be a positive finite number, got {wheel_radius_m!r}')
    _check_multiplier('left_wheel_radius_multiplier', left_multiplier)
    _check_multiplier('right_wheel_radius_multiplier', right_multiplier)
    return WheelRadii(wheel_radius_m * left_multiplier, wheel_radius_m * right_multiplier)


def forward_kinematics(
        left_rad_s: float, right_rad_s: float,
        wheel_radius_m: float, wheel_separation_m: float,
        left_multiplier: float = 1.0, right_multiplier: float = 1.0) -> Tuple[float, float]:
    """
    Convert wheel speeds to the body twist (paper eq. 1, each wheel with its own radius).

    ``left_multiplier``/``right_multiplier`` scale ``wheel_radius_m`` per wheel
    (:func:`wheel_radii`).

    Returns
    -------
    (v_m_s, w_rad_s)
        Linear speed along x [m/s] and yaw rate [rad/s].

    """
    _check_geometry(wheel_radius_m, wheel_separation_m)
    r_left, r_right = wheel_radii(wheel_radius_m, left_multiplier, right_multiplier)
    v = 0.5 * (r_right * right_rad_s + r_left * left_rad_s)
    w = (r_right * right_rad_s - r_left * left_rad_s) / wheel_separation_m
    return v, w


def inverse_kinematics(
        v_m_s: float, w_rad_s: float,
        wheel_radius_m: float, wheel_separation_m: float,
        left_multiplier: float = 1.0, right_multiplier: float = 1.0) -> Tuple[float, float]:
    """
    Convert a body twist to wheel speeds, the inverse of :func:`forward_kinematics`.

    Returns
    -------
    (left_rad_s, right_rad_s)

    """
    _check_geometry(wheel_radius_m, wheel_separation_m)
    r_left, r_right = wheel_radii(wheel_radius_m, left_multiplier, right_multiplier)
    half = 0.5 * w_rad_s * wheel_separation_m
    return (v_m_s - half) / r_left, (v_m_s + half) / r_right


def wheel_travel(left_rad: float, right_rad: float, radii: WheelRadii) -> Tuple[float, float]:
    """Convert wheel angle changes [rad] to each wheel's ground travel [m]."""
    return radii.left_m * left_rad, radii.right_m * right_rad


def wheel_travel_to_body(
        left_m: float, right_m: float, wheel_separation_m: float) -> Tuple[float, float]:
    """Convert one step's wheel ground travel to (distance [m], heading change [rad])."""
    if not (math.isfinite(wheel_separation_m) and wheel_separation_m > 0.0):
        raise ValueError(
            f'wheel_separation must be a positive finite number, got {wheel_separation_m!r}')
    return 0.5 * (left_m + right_m), (right_m - left_m) / wheel_separation_m


def integrate_midpoint(pose: Pose2D, ds_m: float, dyaw_rad: float) -> Pose2D:
    """
    Advance a pose by a travelled distance and heading change (paper eq. 2-4).

    The step is taken along the heading at the middle of the interval
    (second-order Runge-Kutta), as in the paper.
    """
    mid = pose.yaw + 0.5 * dyaw_rad
    return Pose2D(pose.x + ds_m * math.cos(mid), pose.y + ds_m * math.sin(mid),
                  pose.yaw + dyaw_rad)


def integrate_arc(pose: Pose2D, ds_m: float, dyaw_rad: float) -> Pose2D:
    """
    Advance a pose along the exact circular arc of length ``ds_m``.

    Exact for constant curvature during the step: the chord of the arc has length
    ``2 R sin(dyaw/2)`` with ``R = ds/dyaw``, taken along the midpoint heading.
    Falls back to a series expansion when ``|dyaw|`` is tiny, so a straight line is
    not a division by zero.
    """
    half = 0.5 * dyaw_rad
    if abs(half) < 1e-6:
        # sin(h)/h = 1 - h^2/6 + O(h^4)
        chord_scale = 1.0 - half * half / 6.0
    else:
        chord_scale = math.sin(half) / half
    chord = ds_m * chord_scale
    mid = pose.yaw + half
    return Pose2D(pose.x + chord * math.cos(mid), pose.y + chord * math.sin(mid),
                  pose.yaw + dyaw_rad)


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi); a non-finite angle gives NaN."""
    if not math.isfinite(angle_rad):
        return math.nan
    # math.remainder is exact (IEEE remainder), unlike (a + pi) % 2pi - pi, which can
    # round to +pi for angles just below -pi and loses tiny angles near zero.
    wrapped = math.remainder(angle_rad, TWO_PI)
    return -math.pi if wrapped >= math.pi else wrapped


def angle_diff(a_rad: float, b_rad: float) -> float:
    """Return the shortest signed difference ``a - b`` wrapped to [-pi, pi)."""
    return wrap_angle(a_rad - b_rad)


class AngleUnwrapper:
    """
    Turn a wrapping angle signal into a continuous one by tracking deltas.

    ``period`` is the signal's wrap period (2 pi for a heading in radians; a device
    that wraps at another span passes its own). Every step between two samples is
    assumed to be less than half a period.
    """

    def __init__(self, period: float = TWO_PI) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be positive and finite, got {period!r}')
        self._period = period
        self._last_raw: float | None = None
        self._value = 0.0

    def reset(self) -> None:
        """Forget the history: the next sample starts the output afresh."""
        self._last_raw = None
        self._value = 0.0

    def update(self, raw: float) -> float:
        """
        Feed a wrapped sample, return the continuous value.

        Raises
        ------
        ValueError
            If ``raw`` is not finite (the state is left unchanged, so one bad sample
            does not poison every later output).

        """
        if not math.isfinite(raw):
            raise ValueError(f'angle sample must be finite, got {raw!r}')
        if self._last_raw is None:
            self._value = raw
        else:
            half = 0.5 * self._period
            delta = (raw - self._last_raw + half) % self._period - half
            self._value += delta
        self._last_raw = raw
        return self._value

    @property
    def value(self) -> float:
        """Return the last continuous output; 0 before any sample."""
        return self._value


def _check_ticks(ticks_per_rev: float) -> None:
    if not (math.isfinite(ticks_per_rev) and ticks_per_rev > 0):
        raise ValueError(f'ticks_per_rev must be positive, got {ticks_per_rev!r}')


def checked_ticks_per_rev(ticks_per_rev: object, name: str = 'ticks_per_rev') -> float:
    """
    Return ``ticks_per_rev`` as a float, or raise ValueError: a finite number > 0.

    Fractional counts per turn are allowed (a gear ratio that is not whole: 253.3).
    """
    if isinstance(ticks_per_rev, bool) or not isinstance(ticks_per_rev, (int, float)) \
            or not (math.isfinite(ticks_per_rev) and ticks_per_rev > 0):
        raise ValueError(f'{name} must be a finite number > 0, got {ticks_per_rev!r}')
    return float(ticks_per_rev)


def ticks_to_angle(counts: float, ticks_per_rev: float) -> float:
    """Convert encoder counts to wheel angle [rad]."""
    _check_ticks(ticks_per_rev)
    return counts * TWO_PI / ticks_per_rev


def angle_to_ticks(angle_rad: float, ticks_per_rev: float) -> float:
    """Convert a wheel angle [rad] to (fractional) encoder counts; the caller rounds."""
    _check_ticks(ticks_per_rev)
    return angle_rad * ticks_per_rev / TWO_PI


def wheel_speed_to_ticks_per_frame(
        wheel_speed_rad_s: float, ticks_per_rev: float, pid_rate_hz: float) -> float:
    """Convert a wheel speed [rad/s] to counts per frame at pid_rate_hz frames/s (unrounded)."""
    _check_ticks(ticks_per_rev)
    if not (math.isfinite(pid_rate_hz) and pid_rate_hz > 0):
        raise ValueError(f'pid_rate must be positive, got {pid_rate_hz!r}')
    return wheel_speed_rad_s / TWO_PI * ticks_per_rev / pid_rate_hz


def ticks_per_frame_to_wheel_speed(
        ticks_per_frame: float, ticks_per_rev: float, pid_rate_hz: float) -> float:
    """Convert counts per frame of ``pid_rate_hz`` frames per second to wheel speed [rad/s]."""
    _check_ticks(ticks_per_rev)
    if not (math.isfinite(pid_rate_hz) and pid_rate_hz > 0):
        raise ValueError(f'pid_rate must be positive, got {pid_rate_hz!r}')
    return ticks_per_frame * pid_rate_hz * TWO_PI / ticks_per_rev


def pid_frame_s(pid_rate: float) -> float:
    """
    Return the ROSArduinoBridge firmware's PID frame [s] for its ``PID_RATE``.

    The firmware computes ``PID_INTERVAL = 1000 / PID_RATE`` in integer milliseconds, so
    ``PID_RATE`` 30 gives 33 ms frames (30.30 frames per second), not 1/30 s.
    """
    if not (isinstance(pid_rate, (int, float)) and math.isfinite(pid_rate)
            and 0 < pid_rate <= 1000):
        raise ValueError(f'pid_rate (PID_RATE) must be in (0, 1000], got {pid_rate!r}')
    return math.floor(1000.0 / pid_rate + 1e-9) / 1000.0


def wheel_speed_to_counts_per_pid_frame(
        wheel_speed_rad_s: float, ticks_per_rev: float, pid_rate: float) -> float:
    """Convert a wheel speed [rad/s] to counts per firmware PID frame (unrounded)."""
    return wheel_speed_to_ticks_per_frame(
        wheel_speed_rad_s, ticks_per_rev, 1.0 / pid_frame_s(pid_rate))


def counts_per_pid_frame_to_wheel_speed(
        counts_per_frame: float, ticks_per_rev: float, pid_rate: float) -> float:
    """Convert counts per firmware PID frame (``m`` units) to wheel speed [rad/s]."""
    return ticks_per_frame_to_wheel_speed(
        counts_per_frame, ticks_per_rev, 1.0 / pid_frame_s(pid_rate))


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """
    Return the yaw [rad] of a quaternion (z rotation of the ZYX Euler angles), normalised first.

    Raises
    ------
    ValueError
        A component is not finite, or the quaternion is (nearly) zero.

    """
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        raise ValueError('orientation is not finite')
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm < 1e-6:
        raise ValueError('orientation quaternion cannot be normalised (zero length)')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
