"""
The quadratic-curve path-tracking law (the paper's 3.1, after Yoshizawa and Hashimoto 1996).

With the target point in the robot frame at (e_x, e_y), the curve ``y = A x^2`` passes
through the robot, tangent to its heading, and through the target:

    A = e_y / e_x^2,   kappa = 2 A,   v = v_max / (1 + |A|),   w = 2 A v

(``|w| <= 2 v_max`` by construction). Against pure pursuit's ``kappa = 2 e_y / d^2`` it
steers ``1 / cos^2(bearing)`` times harder, so it converges faster from a side offset.
``e_x -> 0`` is singular; :func:`navkf_ros.core.controller.steering.steer` turns the robot
in place toward such a target instead, so no division by a small ``e_x`` happens.
"""

from __future__ import annotations

import math
from typing import Tuple

from navkf_ros.core.controller.steering import steer, SteeringCommand

DEFAULT_MAX_BEARING_RAD = math.radians(60.0)


def quadratic_curve_curvature(e_x_m: float, e_y_m: float) -> Tuple[float, float]:
    """
    Curvature of the quadratic curve to a target ahead (``e_x > 0``).

    Returns
    -------
    (kappa_1_m, A_1_m)
        ``kappa = 2 A`` with ``A = e_y / e_x^2``.

    """
    if not e_x_m > 0.0:
        raise ValueError(f'the quadratic curve needs a target ahead (e_x > 0), got {e_x_m!r}')
    a_coeff = e_y_m / (e_x_m * e_x_m)
    return 2.0 * a_coeff, a_coeff


def quadratic_curve_law(e_x_m: float, e_y_m: float, v_max_m_s: float,
                        allow_reverse: bool = False,
                        max_bearing_rad: float = DEFAULT_MAX_BEARING_RAD) -> SteeringCommand:
    """
    Apply the quadratic-curve law to a target at (e_x, e_y) in the robot frame.

    A target more than ``max_bearing_rad`` to the side (the singular case, ``e_x`` near
    0) or behind the robot gives a turn in place toward it; behind, with
    ``allow_reverse``, the robot drives backwards along the mirrored curve instead
    (``v = sign(e_x) v_max / (1 + |A|)``).
    """
    return steer(e_x_m, e_y_m, v_max_m_s, quadratic_curve_curvature, allow_reverse,
                 max_bearing_rad)
