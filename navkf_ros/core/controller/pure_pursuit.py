"""
Pure pursuit (Coulter 1992), the baseline the quadratic curve is benchmarked against.

The circle through the robot, tangent to its heading, and through the target at
(e_x, e_y) has curvature ``kappa = 2 e_y / (e_x^2 + e_y^2)``. To compare the laws and
nothing else, it goes through the same bearing gate, the same speed rule
``v = v_max / (1 + |A|)`` with ``A = kappa / 2`` (the coefficient of the parabola with
the same curvature at the robot), and, in the tracker, the same look-ahead and profile.
"""

from __future__ import annotations

from typing import Tuple

from navkf_ros.core.controller.quadratic_curve import DEFAULT_MAX_BEARING_RAD
from navkf_ros.core.controller.steering import steer, SteeringCommand


def pure_pursuit_curvature(e_x_m: float, e_y_m: float) -> Tuple[float, float]:
    """
    Curvature of the pure-pursuit arc to a target (``e_x > 0``).

    Returns
    -------
    (kappa_1_m, A_1_m)
        ``kappa = 2 e_y / (e_x^2 + e_y^2)`` and ``A = kappa / 2``.

    """
    d2 = e_x_m * e_x_m + e_y_m * e_y_m
    if not d2 > 0.0:
        raise ValueError('pure pursuit needs a target away from the robot')
    kappa = 2.0 * e_y_m / d2
    return kappa, 0.5 * kappa


def pure_pursuit_law(e_x_m: float, e_y_m: float, v_max_m_s: float,
                     allow_reverse: bool = False,
                     max_bearing_rad: float = DEFAULT_MAX_BEARING_RAD) -> SteeringCommand:
    """Pure pursuit for a target at (e_x, e_y) in the robot frame (same gate as the QC law)."""
    return steer(e_x_m, e_y_m, v_max_m_s, pure_pursuit_curvature, allow_reverse,
                 max_bearing_rad)
