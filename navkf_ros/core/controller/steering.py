"""
What a steering law returns, and the bearing gate the laws share.

A law looks at the target point in the robot frame and answers one of two things: track
(a signed speed and a curvature, ``w = curvature * v``) or turn in place toward the
target, when it lies too far to the side (or behind) for a curve through it to make
sense. The gate is where the singular case of the quadratic curve (target level with the
robot, ``e_x -> 0``) is handled: no law ever divides by an ``e_x`` near zero.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

# e_x, e_y [m] of a target in front of the robot (e_x > 0) -> curvature [1/m] and the
# law's curve coefficient A (what the look-ahead shrinks with).
CurvatureFn = Callable[[float, float], 'tuple[float, float]']


class SteeringCommand(NamedTuple):
    """
    A steering law's answer.

    Attributes
    ----------
    v_m_s
        Signed linear speed the law asks for [m/s] (0 when turning in place).
    curvature_1_m
        Signed curvature of the motion [1/m]: ``w = curvature * v``.
    w_rad_s
        Yaw rate the law asks for [rad/s]: ``curvature * v`` when tracking; when turning
        in place, the direction of the turn (its magnitude is the profile's to choose).
    rotate_in_place
        True when the target is too far to the side: turn toward it first.
    bearing_rad
        Bearing of the target from the direction of travel [rad], in [-pi, pi].
    curve_coefficient
        The law's ``A`` (``kappa / 2`` of the curve it drives), 0 when turning in place.

    """

    v_m_s: float
    curvature_1_m: float
    w_rad_s: float
    rotate_in_place: bool
    bearing_rad: float
    curve_coefficient: float


def steer(e_x_m: float, e_y_m: float, v_max_m_s: float, curvature: CurvatureFn,
          allow_reverse: bool, max_bearing_rad: float) -> SteeringCommand:
    """
    Apply a curvature law to a target at (e_x, e_y) in the robot frame.

    Parameters
    ----------
    e_x_m, e_y_m
        Target in the robot frame [m] (x forward, y left).
    v_max_m_s
        Speed limit [m/s]; the law returns ``v_max / (1 + |A|)``, signed.
    curvature
        The law proper, for a target with ``e_x > 0``: returns ``(kappa, A)``.
    allow_reverse
        A target behind the robot is driven to backwards (the published law's
        ``sign(e_x)``); otherwise the robot turns in place toward it.
    max_bearing_rad
        Beyond this bearing from the direction of travel (in (0, pi/2)) the answer is
        a turn in place; this keeps ``e_x`` at least ``distance * cos(max_bearing)``.

    """
    if not (0.0 < max_bearing_rad < 0.5 * math.pi):
        raise ValueError(f'max_bearing_rad must be in (0, pi/2), got {max_bearing_rad!r}')
    if not (math.isfinite(e_x_m) and math.isfinite(e_y_m)):
        raise ValueError(f'target must be finite, got ({e_x_m!r}, {e_y_m!r})')
    if math.hypot(e_x_m, e_y_m) < 1e-12:
        return SteeringCommand(0.0, 0.0, 0.0, False, 0.0, 0.0)
    sign = 1.0
    if allow_reverse and e_x_m < 0.0:
        # Backwards: the same curve, seen from the robot's back (x -> -x, y -> -y).
        sign = -1.0
    fx, fy = sign * e_x_m, sign * e_y_m
    bearing = math.atan2(fy, fx)
    if abs(bearing) > max_bearing_rad:
        # Turn toward the target: for a backward drive, turn the back toward it. The
        # sense of rotation does not change with the direction of travel.
        return SteeringCommand(0.0, 0.0, math.copysign(1.0, bearing), True, bearing, 0.0)
    kappa_fwd, a_coeff = curvature(fx, fy)
    v_fwd = v_max_m_s / (1.0 + abs(a_coeff))
    # Seen from the back, the curve's curvature flips sign and so does v: w is unchanged.
    v = sign * v_fwd
    kappa = sign * kappa_fwd
    return SteeringCommand(v, kappa, kappa * v, False, bearing, a_coeff)
