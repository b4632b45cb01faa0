"""
Ground-truth simulator of a two-wheel differential-drive robot with odometry errors.

What is modelled, and where the numbers come from:

* Motors: each wheel's speed follows its commanded speed through the PID-held wheel of
  :class:`MotorModel` (first-order lag plus an acceleration limit).
* Systematic odometry errors in UMBmark's sense (Borenstein and Feng, 1996, "Measurement
  and correction of systematic odometry errors in mobile robots"): unequal wheel diameters
  ``E_d = D_R / D_L`` and a wheelbase that differs from the nominal one,
  ``E_b = b_actual / b_nominal``, plus a common scale of the mean wheel radius
  (:class:`OdometryErrorModel`).
* Random odometry errors: wheel slip, zero-mean Gaussian noise on each wheel's ground
  travel whose variance grows linearly with the distance that wheel rolls.
* Encoders count the wheels' true *rotation* (integers, ``floor``); the base moves by the
  wheels' true *ground travel* (true radius times rotation, plus slip), so slip and radius
  errors are invisible to the encoders, as on a real robot.
* A gyro truth channel (true yaw rate and continuous yaw). Gyro errors are not modelled
  here; they belong to the gyro emulator.

The state is integrated at a fixed internal step (1 ms by default) with the exact arc of
:func:`navkf_ros.core.kinematics.integrate_arc` and the TRUE geometry. The inner loop uses
plain Python floats and pre-drawn random numbers because Monte Carlo benchmarks run it for
millions of steps.
"""

from __future__ import annotations

import math
from numbers import Integral
from typing import NamedTuple, Optional, Tuple

from navkf_ros.core.kinematics import angle_to_ticks, Pose2D
from navkf_ros.sim.robot_model import (
    MotorModel, OdometryErrorModel, require_positive, RobotGeometry)
import numpy as np

__all__ = ['GyroTruth', 'MotorModel', 'OdometryErrorModel', 'RobotGeometry', 'RobotSimulator']

# Standard normal draws fetched from the generator at once (two per internal step).
_NOISE_BLOCK = 8192


class GyroTruth(NamedTuple):
    """
    True yaw motion for the gyro emulator (REP 103: counter-clockwise positive).

    ``yaw_rate_rad_s`` is the mean yaw rate over the last internal step (slip included, so
    it is jittery at the internal rate); a device emulating a rate output over a longer
    period should use the change of ``yaw_rad`` over that period. ``yaw_rad`` is
    continuous (not wrapped).
    """

    yaw_rate_rad_s: float
    yaw_rad: float


class RobotSimulator:
    """
    True motion of a differential-drive robot from commanded wheel speeds.

    Parameters
    ----------
    geometry
        Nominal geometry (what the robot's software believes); the true one follows from
        it and ``errors``.
    motor
        Wheel speed loop model, the same for both wheels.
    errors
        Odometry error model; :meth:`OdometryErrorModel.ideal` for a perfect robot.
    seed
        Seed of the slip noise (``numpy.random.default_rng``); None draws a fresh one.
        The same seed and the same calls give the same run, however ``advance`` is split.
    step_s
        Fixed internal integration step [s]; default 0.001 (1 kHz).
    initial_pose
        True pose at time 0.

    Raises
    ------
    TypeError, ValueError
        On arguments of the wrong type or with a bad value (the message names it).

    """

    def __init__(self,
                 geometry: RobotGeometry = RobotGeometry(),
                 motor: MotorModel = MotorModel(),
                 errors: OdometryErrorModel = OdometryErrorModel(),
                 seed: Optional[int] = 0,
                 step_s: float = 0.001,
                 initial_pose: Pose2D = Pose2D(0.0, 0.0, 0.0)) -> None:
        for name, value, cls in (('geometry', geometry, RobotGeometry),
                                 ('motor', motor, MotorModel),
                                 ('errors', errors, OdometryErrorModel)):
            if not isinstance(value, cls):
                raise TypeError(f'{name} must be a {cls.__name__}, got {value!r}')
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, Integral)
                                 or seed < 0):
            raise ValueError(f'seed must be None or a non-negative integer, got {seed!r}')
        require_positive('step_s', step_s)
        if step_s > 0.1:
            raise ValueError(f'step_s must be at most 0.1 s, got {step_s!r}')
        try:
            pose = Pose2D(*(float(v) for v in initial_pose))
        except (TypeError, ValueError):
            raise ValueError(f'initial_pose must be (x, y, yaw), got {initial_pose!r}') from None
        if not all(math.isfinite(v) for v in pose):
            raise ValueError(f'initial_pose must be finite, got {initial_pose!r}')

        self._geometry = geometry
        self._motor = motor
        self._errors = errors
        self._step_s = float(step_s)
        self._rng = np.random.default_rng(seed)
        self._radius_left_m, self._radius_right_m = errors.true_wheel_radii_m(
            geometry.wheel_radius_m)
        self._separation_m = geometry.wheel_separation_m * errors.e_b
        self._alpha, self._max_change_rad_s = motor.discrete_coefficients(self._step_s)

        self._x, self._y, self._yaw = pose
        self._steps = 0
        self._pending_s = 0.0
        self._target_left = 0.0
        self._target_right = 0.0
        self._speed_left = 0.0
        self._speed_right = 0.0
        self._angle_left = 0.0
        self._angle_right = 0.0
        self._v = 0.0
        self._w = 0.0
        self._distance_m = 0.0
        self._noise: list = []
        self._noise_index = 0
        self._external_yaw_rate = 0.0
        self._push_left = 0.0
        self._push_right = 0.0
        self._motor_power = True
        self._traction = 1.0

    # ------------------------------------------------------------------ commands

    def set_wheel_targets(self, left_rad_s: float, right_rad_s: float) -> None:
        """Command the wheel speeds [rad/s] (positive drives forward); the motors follow."""
        for name, value in (('left_rad_s', left_rad_s), ('right_rad_s', right_rad_s)):
            if isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number, got {value!r}')
        self._target_left = float(left_rad_s)
        self._target_right = float(right_rad_s)

    def set_external_yaw_rate(self, yaw_rate_rad_s: float) -> None:
        """Turn the base by this rate [rad/s] besides what its wheels do (pushed, slipping)."""
        if isinstance(yaw_rate_rad_s, bool) or not math.isfinite(yaw_rate_rad_s):
            raise ValueError(f'yaw_rate_rad_s must be a finite number, got {yaw_rate_rad_s!r}')
        self._external_yaw_rate = float(yaw_rate_rad_s)

    def set_push(self, left_rad_s: float, right_rad_s: float) -> None:
        """
        Turn the wheels by these speeds [rad/s] on top of the motors (an external push).

        The robot rolls with its wheels (the encoders count it), whatever the motors do;
        (0, 0) ends the push.
        """
        for name, value in (('left_rad_s', left_rad_s), ('right_rad_s', right_rad_s)):
            if isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number, got {value!r}')
        self._push_left, self._push_right = float(left_rad_s), float(right_rad_s)

    def set_motor_power(self, on: bool) -> None:
        """Cut (False) or restore the motors' power: unpowered wheels run down to rest."""
        self._motor_power = bool(on)

    @property
    def motor_power(self) -> bool:
        """Return True while the motors have power."""
        return self._motor_power

    def set_traction(self, traction: float) -> None:
        """
        Move the base by this fraction of its wheels' travel, 0 to 1 (default 1).

        Below 1 the wheels spin: against a wall (0: the base stands while they turn), or
        on a loose floor. The encoders still count the wheels' whole rotation.
        """
        if isinstance(traction, bool) or not (0.0 <= traction <= 1.0):
            raise ValueError(f'traction must be a number in [0, 1], got {traction!r}')
        self._traction = float(traction)

    def advance(self, duration_s: float) -> None:
        """
        Simulate ``duration_s`` [s] more, in whole internal steps.

        The part of ``duration_s`` shorter than a step is kept and added to the next call,
        so many short calls add up to the same time as one long one.
        """
        if isinstance(duration_s, bool) or not math.isfinite(duration_s) or duration_s < 0.0:
            raise ValueError(
                f'duration_s must be a non-negative finite number, got {duration_s!r}')
        pending = self._pending_s + duration_s
        # The tolerance absorbs rounding, so advance(0.001) x 1000 is exactly 1000 steps.
        n = int(math.floor(pending / self._step_s + 1e-6))
        self._pending_s = max(0.0, pending - n * self._step_s)
        self._run(n)

    def advance_steps(self, n: int) -> None:
        """Simulate exactly ``n`` internal steps (does not touch the kept remainder)."""
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 0:
            raise ValueError(f'n must be a non-negative integer, got {n!r}')
        self._run(int(n))

    def _refill_noise(self) -> list:
        self._noise = self._rng.standard_normal(_NOISE_BLOCK).tolist()
        return self._noise

    def _run(self, n: int) -> None:
        # Hot loop: locals only, plain floats, no allocation per step. The pose update is
        # integrate_arc() written out (same formula and threshold; a test checks they agree).
        if n <= 0:
            return
        dt, alpha, max_change = self._step_s, self._alpha, self._max_change_rad_s
        radius_left, radius_right = self._radius_left_m, self._radius_right_m
        inv_separation = 1.0 / self._separation_m
        slip_k = self._errors.slip_variance_m2_per_m
        skid0 = self._errors.skid_widening
        skid1 = self._errors.skid_widening_per_rad_s / dt
        skid = skid0 > 0.0 or skid1 > 0.0
        external = self._external_yaw_rate * dt
        traction = self._traction
        turn_scale = self._errors.turn_scale
        if self._motor_power:
            target_left, target_right = self._target_left, self._target_right
        else:
            # no torque: the gear train's friction brings the wheels to rest (modelled
            # with the speed loop's lag and acceleration limit towards zero)
            target_left = target_right = 0.0
        push_left, push_right = self._push_left * dt, self._push_right * dt
        speed_left, speed_right = self._speed_left, self._speed_right
        angle_left, angle_right = self._angle_left, self._angle_right
        x, y, yaw, distance = self._x, self._y, self._yaw, self._distance_m
        noise, index = self._noise, self._noise_index
        n_noise = len(noise)
        sqrt, sin, cos = math.sqrt, math.sin, math.cos
        ds = 0.0
        dyaw = 0.0
        for _ in range(n):
            change = alpha * (target_left - speed_left)
            if change > max_change:
                change = max_change
            elif change < -max_change:
                change = -max_change
            rot_left = (speed_left + 0.5 * change) * dt
            speed_left += change
            change = alpha * (target_right - speed_right)
            if change > max_change:
                change = max_change
            elif change < -max_change:
                change = -max_change
            rot_right = (speed_right + 0.5 * change) * dt
            speed_right += change
            rot_left += push_left
            rot_right += push_right
            angle_left += rot_left
            angle_right += rot_right
            travel_left = radius_left * rot_left * traction
            travel_right = radius_right * rot_right * traction
            if slip_k > 0.0:
                if index >= n_noise:
                    noise = self._refill_noise()
                    n_noise = len(noise)
                    index = 0
                travel_left += sqrt(slip_k * abs(travel_left)) * noise[index]
                travel_right += sqrt(slip_k * abs(travel_right)) * noise[index + 1]
                index += 2
            ds = 0.5 * (travel_left + travel_right)
            dyaw = (travel_right - travel_left) * inv_separation
            if skid:
                widen = skid0 + skid1 * abs(dyaw)
                dyaw /= 1.0 + (widen if widen < 0.5 else 0.5)
            if turn_scale != 1.0:
                dyaw *= turn_scale
            if external:
                dyaw += external
            half = 0.5 * dyaw
            if -1e-6 < half < 1e-6:
                chord = ds * (1.0 - half * half / 6.0)
            else:
                chord = ds * sin(half) / half
            mid = yaw + half
            x += chord * cos(mid)
            y += chord * sin(mid)
            yaw += dyaw
            distance += abs(ds)
        self._speed_left, self._speed_right = speed_left, speed_right
        self._angle_left, self._angle_right = angle_left, angle_right
        self._x, self._y, self._yaw, self._distance_m = x, y, yaw, distance
        self._noise_index = index
        self._v = ds / dt
        self._w = dyaw / dt
        self._steps += n

    # ------------------------------------------------------------------ state

    @property
    def time_s(self) -> float:
        """Return the simulated time [s] (whole internal steps)."""
        return self._steps * self._step_s

    @property
    def steps(self) -> int:
        """Return the number of internal steps simulated so far."""
        return self._steps

    @property
    def step_s(self) -> float:
        """Return the fixed internal step [s]."""
        return self._step_s

    @property
    def pose(self) -> Pose2D:
        """Return the true pose of the base (yaw continuous, not wrapped)."""
        return Pose2D(self._x, self._y, self._yaw)

    @property
    def twist(self) -> Tuple[float, float]:
        """Return the true ``(v_m_s, w_rad_s)`` of the base, mean over the last internal step."""
        return self._v, self._w

    @property
    def wheel_targets_rad_s(self) -> Tuple[float, float]:
        """Return the commanded ``(left, right)`` wheel speeds [rad/s]."""
        return self._target_left, self._target_right

    @property
    def wheel_speeds_rad_s(self) -> Tuple[float, float]:
        """Return the true ``(left, right)`` wheel speeds [rad/s], the motor output."""
        return self._speed_left, self._speed_right

    @property
    def wheel_angles_rad(self) -> Tuple[float, float]:
        """Return the true cumulative ``(left, right)`` wheel rotation [rad]."""
        return self._angle_left, self._angle_right

    @property
    def encoder_counts(self) -> Tuple[int, int]:
        """
        Return the ``(left, right)`` encoder counts: floor of the true rotation in counts.

        Unbounded Python ints; the board codec wraps them to 32 bit.
        """
        tpr = self._geometry.ticks_per_rev
        return (math.floor(angle_to_ticks(self._angle_left, tpr)),
                math.floor(angle_to_ticks(self._angle_right, tpr)))

    @property
    def gyro_truth(self) -> GyroTruth:
        """Return the true yaw rate (mean over the last internal step) and continuous yaw."""
        return GyroTruth(self._w, self._yaw)

    @property
    def distance_m(self) -> float:
        """Path length travelled by the base [m] (sum of |ds| per step)."""
        return self._distance_m

    @property
    def geometry(self) -> RobotGeometry:
        """Return the nominal geometry."""
        return self._geometry

    @property
    def motor(self) -> MotorModel:
        """Return the motor model."""
        return self._motor

    @property
    def errors(self) -> OdometryErrorModel:
        """Return the odometry error model."""
        return self._errors

    @property
    def true_wheel_radii_m(self) -> Tuple[float, float]:
        """Return the true ``(left, right)`` wheel radii [m]."""
        return self._radius_left_m, self._radius_right_m

    @property
    def true_wheel_separation_m(self) -> float:
        """Return the true wheelbase [m] (nominal times ``e_b``)."""
        return self._separation_m
