"""
The simulated robot's model: nominal geometry, motors, and its odometry errors.

The figures :class:`~navkf_ros.sim.simulator.RobotSimulator` is built from (see its module
for what is simulated): what the robot's software believes (:class:`RobotGeometry`), its
PID-held wheels (:class:`MotorModel`) and how the true robot differs
(:class:`OdometryErrorModel`: UMBmark's systematic errors, random slip, a skid-steer base).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Mapping, Tuple

from navkf_ros.core.kinematics import checked_ticks_per_rev


def require_positive(name: str, value: float, allow_inf: bool = False) -> None:
    """Raise ValueError naming ``name`` unless ``value`` is a positive finite number."""
    ok_inf = allow_inf and value == math.inf
    if isinstance(value, bool) or not (ok_inf or math.isfinite(value)) or not value > 0.0:
        raise ValueError(f'{name} must be a positive finite number, got {value!r}')


def require_non_negative(name: str, value: float) -> None:
    """Raise ValueError naming ``name`` unless ``value`` is a finite number >= 0."""
    if isinstance(value, bool) or not math.isfinite(value) or value < 0.0:
        raise ValueError(f'{name} must be a non-negative finite number, got {value!r}')


@dataclass(frozen=True)
class RobotGeometry:
    """
    Nominal robot geometry: what the robot's software believes.

    Attributes
    ----------
    wheel_radius_m
        Nominal wheel radius [m]; default 0.033 (a 66 mm hobby-robot wheel).
    wheel_separation_m
        Nominal distance between the wheel contact points [m]; default 0.16.
    ticks_per_rev
        Encoder counts per wheel revolution (CPR x quadrature x gear ratio); default 1320
        (a common 11 CPR motor, x4 quadrature, 30:1 gearbox); may be fractional.

    """

    wheel_radius_m: float = 0.033
    wheel_separation_m: float = 0.16
    ticks_per_rev: float = 1320

    def __post_init__(self) -> None:
        """Validate the geometry; raise ValueError naming the bad value."""
        require_positive('wheel_radius_m', self.wheel_radius_m)
        require_positive('wheel_separation_m', self.wheel_separation_m)
        checked_ticks_per_rev(self.ticks_per_rev)


@dataclass(frozen=True)
class MotorModel:
    """
    A PID-held wheel: first-order lag towards the target plus an acceleration limit.

    Attributes
    ----------
    time_constant_s
        Time constant of the speed loop [s]; default 0.05 (a hobby gear motor under a
        30 Hz PID settles in a few frames). 0 means no lag (the acceleration limit only).
    max_accel_rad_s2
        Largest wheel angular acceleration [rad/s^2]; default 60 (0 to 10 rad/s, about
        0.33 m/s with a 33 mm wheel, in 1/6 s). ``math.inf`` disables the limit.

    The lag is discretised exactly (``1 - exp(-dt / tau)`` of the error per step), so an
    unlimited step response reaches 63.2 % of the step after ``tau`` whatever the step.

    """

    time_constant_s: float = 0.05
    max_accel_rad_s2: float = 60.0

    def __post_init__(self) -> None:
        """Validate the model; raise ValueError naming the bad value."""
        require_non_negative('time_constant_s', self.time_constant_s)
        require_positive('max_accel_rad_s2', self.max_accel_rad_s2, allow_inf=True)

    def discrete_coefficients(self, dt_s: float) -> Tuple[float, float]:
        """
        Return ``(alpha, max_change_rad_s)`` of one step of length ``dt_s``.

        One step moves the speed by ``alpha * (target - current)``, clamped to
        ``+-max_change_rad_s``. :meth:`step` and the simulator both use these numbers.
        """
        require_positive('dt_s', dt_s)
        if self.time_constant_s > 0.0:
            alpha = -math.expm1(-dt_s / self.time_constant_s)
        else:
            alpha = 1.0
        return alpha, self.max_accel_rad_s2 * dt_s

    def step(self, current_rad_s: float, target_rad_s: float, dt_s: float) -> float:
        """Advance a wheel speed [rad/s] towards ``target_rad_s`` by ``dt_s`` [s]."""
        alpha, max_change = self.discrete_coefficients(dt_s)
        change = alpha * (target_rad_s - current_rad_s)
        if change > max_change:
            change = max_change
        elif change < -max_change:
            change = -max_change
        return current_rad_s + change


@dataclass(frozen=True)
class OdometryErrorModel:
    """
    UMBmark-style systematic and random odometry errors of the simulated robot.

    Attributes
    ----------
    e_d
        True right/left wheel diameter ratio ``D_R / D_L`` [-]; default 1.003. With the
        mean diameter ``D`` (see ``radius_scale``), ``D_L = 2 D / (e_d + 1)`` and
        ``D_R = 2 D e_d / (e_d + 1)``. ``e_d > 1`` (right wheel larger) makes a robot
        commanded straight curve left, on a circle of radius
        ``R = (b / 2) (e_d + 1) / (e_d - 1)``. UMBmark reports E_d of a few 0.1 % on
        uncalibrated robots; 0.3 % gives R = 53 m with b = 0.16 m, about 0.9 m of lateral
        drift over 10 m of encoder-only dead reckoning.
    e_b
        True/nominal wheelbase ratio ``b_actual / b_nominal`` [-]; default 1.01. A turn the
        software believes to be ``theta`` is really ``theta / e_b``. UMBmark finds the
        wheelbase uncertain by around 1 % (wide or soft tyres touch the floor across a
        band, not at a point).
    radius_scale
        Mean true wheel radius / nominal radius [-]; default 0.998 (tyres compress under
        the robot's weight, so the rolling radius is a little below the nominal one). A
        pure distance scale error: it does not bend the path.
    slip_variance_m2_per_m
        Variance of the zero-mean Gaussian slip noise on each wheel's ground travel, per
        metre that wheel rolls [m^2/m]; default 1e-8. Each internal step adds noise with
        variance ``slip_variance_m2_per_m * |travel|`` to each wheel independently. The
        along-track error is tiny (std ``sqrt(k L / 2)``); what matters is the heading
        random walk it causes, which gives a lateral error of std
        ``sqrt(2 k L^3 / (3 b^2))``: 1.6 cm after a 10 m straight run with b = 0.16 m.
    skid_widening, skid_widening_per_rad_s
        A skid-steer base [-, s/rad]; default 0 (differential drive). Its wheels slide
        sideways in a turn, so it turns as if its wheelbase were wider by the factor
        ``1 + skid_widening + skid_widening_per_rad_s |w|`` (``w`` the wheels' yaw rate,
        the factor at most 1.5): the encoders over-read every turn by it.
    turn_scale
        The base turns this many times what its wheels' travel says [-]; default 1. Above
        1: the wheels' turning reads short (a base on grass whose wheels skid sideways in
        every turn: a real lawn robot's wheels gave 165 deg where its gyro gave 354 deg).

    """

    e_d: float = 1.003
    e_b: float = 1.01
    radius_scale: float = 0.998
    slip_variance_m2_per_m: float = 1e-8
    skid_widening: float = 0.0
    skid_widening_per_rad_s: float = 0.0
    turn_scale: float = 1.0

    def __post_init__(self) -> None:
        """Validate the model; raise ValueError naming the bad value."""
        require_positive('e_d', self.e_d)
        require_positive('e_b', self.e_b)
        require_positive('radius_scale', self.radius_scale)
        require_non_negative('slip_variance_m2_per_m', self.slip_variance_m2_per_m)
        require_non_negative('skid_widening', self.skid_widening)
        require_non_negative('skid_widening_per_rad_s', self.skid_widening_per_rad_s)
        require_positive('turn_scale', self.turn_scale)

    @classmethod
    def ideal(cls) -> 'OdometryErrorModel':
        """No systematic and no random odometry error: true geometry = nominal."""
        return cls(e_d=1.0, e_b=1.0, radius_scale=1.0, slip_variance_m2_per_m=0.0)

    @classmethod
    def from_mapping(cls, d: Mapping[str, float]) -> 'OdometryErrorModel':
        """
        Build from a mapping of field names to values; missing fields keep the defaults.

        Raises
        ------
        ValueError
            On an unknown key or a value that is not a valid number for its field.

        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(
                f'unknown odometry error parameter(s) {unknown}; known: {sorted(names)}')
        values = {}
        for key, value in d.items():
            try:
                values[key] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f'{key} must be a number, got {value!r}') from None
        return cls(**values)

    def true_wheel_radii_m(self, nominal_radius_m: float) -> Tuple[float, float]:
        """Return the true ``(left, right)`` wheel radii [m] for a nominal radius."""
        mean = nominal_radius_m * self.radius_scale
        return 2.0 * mean / (self.e_d + 1.0), 2.0 * mean * self.e_d / (self.e_d + 1.0)
