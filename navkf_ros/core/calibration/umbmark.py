"""
UMBmark (Borenstein and Feng, 1996): E_d and E_b from the square run both ways.

The robot drives a square of side ``L`` by its own odometry, ``n`` times clockwise and
``n`` times counter-clockwise, starting on a floor mark heading along +x. After each run
the end position is measured on the floor in the start frame (x forward, y left, the
mark at the origin); its error is ``measured - odometry's end``. The centres of gravity
of the errors give, by the published formulas (``y`` the error across the first side)::

    beta  = (y_cg,cw + y_cg,ccw) / (-4 L)       R = (L / 2) / sin(beta / 2)
    E_d   = (R + b / 2) / (R - b / 2)           (D_R / D_L)
    alpha = (y_cg,cw - y_cg,ccw) / (-4 L)       E_b = (pi / 2) / (pi / 2 - alpha)

The formulas are first-order in the errors (they treat one error at a time), which
leaves E_b wrong by several 0.01 % when both errors are present; :func:`umbmark` then
refines both by Gauss-Newton on the exact kinematics of the square (each side an arc of
the curvature ``E_d`` gives, each turn ``90 deg / E_b``), fitting all four numbers (x
and y of both directions). The corrections: wheel radius multipliers
``c_L = 2 / (E_d + 1)``, ``c_R = 2 E_d / (E_d + 1)`` (the mean radius kept) and the
wheelbase multiplier ``E_b``, which is what diff_drive_controller calls
``left_wheel_radius_multiplier``, ``right_wheel_radius_multiplier`` and
``wheel_separation_multiplier``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence, Tuple

from navkf_ros.core.kinematics import integrate_arc, Pose2D
import numpy as np

Point = Tuple[float, float]


@dataclass(frozen=True)
class UmbmarkResult:
    """What UMBmark found; ``*_formula`` are the published first-order formulas' values."""

    e_d: float
    e_b: float
    e_d_formula: float
    e_b_formula: float
    cg_cw: Point
    cg_ccw: Point
    e_max_syst_m: float

    @property
    def left_wheel_radius_multiplier(self) -> float:
        """Return ``2 / (E_d + 1)``: the left wheel's radius over the nominal one."""
        return 2.0 / (self.e_d + 1.0)

    @property
    def right_wheel_radius_multiplier(self) -> float:
        """Return ``2 E_d / (E_d + 1)``: the right wheel's radius over the nominal one."""
        return 2.0 * self.e_d / (self.e_d + 1.0)

    @property
    def wheel_separation_multiplier(self) -> float:
        """Return ``E_b``: the effective wheelbase over the nominal one."""
        return self.e_b


def centre_of_gravity(errors: Sequence[Point]) -> Point:
    """Return the mean ``(x, y)`` of the runs' end errors."""
    points = [(float(x), float(y)) for x, y in errors]
    if not points:
        raise ValueError('no runs: at least one end error per direction is needed')
    if not all(math.isfinite(v) for p in points for v in p):
        raise ValueError(f'end errors must be finite, got {points!r}')
    return (sum(p[0] for p in points) / len(points), sum(p[1] for p in points) / len(points))


def borenstein_formulas(cg_cw: Point, cg_ccw: Point, side_m: float,
                        wheel_separation_m: float) -> Tuple[float, float]:
    """Return ``(E_d, E_b)`` by the published first-order formulas (module docstring)."""
    _check_geometry(side_m, wheel_separation_m)
    beta = (cg_cw[1] + cg_ccw[1]) / (-4.0 * side_m)
    alpha = (cg_cw[1] - cg_ccw[1]) / (-4.0 * side_m)
    if abs(beta) > 0.2 or abs(alpha) > 0.2:
        raise ValueError(f'the end errors are far from 1 in E_d or E_b (alpha {alpha:.3f}, '
                         f'beta {beta:.3f} rad): a run miscounted, or x and y swapped?')
    if beta == 0.0:
        e_d = 1.0
    else:
        radius = (0.5 * side_m) / math.sin(0.5 * beta)
        e_d = (radius + 0.5 * wheel_separation_m) / (radius - 0.5 * wheel_separation_m)
    e_b = (0.5 * math.pi) / (0.5 * math.pi - alpha)
    if not (0.5 < e_d < 2.0 and 0.5 < e_b < 2.0):
        raise ValueError(f'E_d {e_d:.4g} or E_b {e_b:.4g} is far from 1: the end errors '
                         'are not a calibration (a run miscounted, or x and y swapped?)')
    return e_d, e_b


def square_end_error(e_d: float, e_b: float, side_m: float, wheel_separation_m: float,
                     clockwise: bool) -> Point:
    """
    Return the true end of a square whose odometry (nominal geometry) closed exactly.

    The robot with wheel diameter ratio ``e_d`` (mean kept) and wheelbase factor ``e_b``
    runs the wheel angles that make a perfect square for the nominal odometry.
    """
    c_left, c_right = 2.0 / (e_d + 1.0), 2.0 * e_d / (e_d + 1.0)
    b_true = wheel_separation_m * e_b
    sign = -1.0 if clockwise else 1.0
    pose = Pose2D(0.0, 0.0, 0.0)
    quarter = sign * 0.5 * math.pi
    for _ in range(4):
        pose = integrate_arc(pose, side_m * 0.5 * (c_left + c_right),
                             side_m * (c_right - c_left) / b_true)
        half_b = 0.5 * wheel_separation_m * quarter   # each wheel's nominal travel
        pose = integrate_arc(pose, 0.5 * half_b * (c_right - c_left),
                             half_b * (c_right + c_left) / b_true)
    return pose.x, pose.y


def umbmark(cw_errors: Sequence[Point], ccw_errors: Sequence[Point], side_m: float,
            wheel_separation_m: float, iterations: int = 20) -> UmbmarkResult:
    """
    Compute E_d and E_b from the runs' end errors (``measured - odometry`` [m]).

    Raises
    ------
    ValueError
        No runs in a direction, a non-finite value, or errors that are no calibration.

    """
    _check_geometry(side_m, wheel_separation_m)
    cg_cw, cg_ccw = centre_of_gravity(cw_errors), centre_of_gravity(ccw_errors)
    e_d0, e_b0 = borenstein_formulas(cg_cw, cg_ccw, side_m, wheel_separation_m)
    measured = np.array([*cg_cw, *cg_ccw])

    def model(p):
        return np.array([*square_end_error(p[0], p[1], side_m, wheel_separation_m, True),
                         *square_end_error(p[0], p[1], side_m, wheel_separation_m, False)])

    params = np.array([e_d0, e_b0])
    for _ in range(iterations):
        base = model(params)
        jac = np.empty((4, 2))
        for k in range(2):
            dp = np.zeros(2)
            dp[k] = 1e-7
            jac[:, k] = (model(params + dp) - base) / 1e-7
        step = np.linalg.lstsq(jac, measured - base, rcond=None)[0]
        params = params + step
        if np.max(np.abs(step)) < 1e-12:
            break
    e_max = max(math.hypot(*cg_cw), math.hypot(*cg_ccw))
    return UmbmarkResult(float(params[0]), float(params[1]), e_d0, e_b0, cg_cw, cg_ccw, e_max)


def _check_geometry(side_m: float, wheel_separation_m: float) -> None:
    for name, value in (('side_m', side_m), ('wheel_separation_m', wheel_separation_m)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be a positive finite number, got {value!r}')
