"""
The ROSArduinoBridge firmware's wheel PID, in its integer arithmetic, driving a plant.

The firmware (``diff_controller.h``) runs, once per PID frame and per wheel::

    input  = Encoder - PrevEnc                      # counts moved in the last frame
    Perror = TargetTicksPerFrame - input
    output = (Kp * Perror - Kd * (input - PrevInput) + ITerm) / Ko    # C: truncates to 0
    output += previous output; clamp to +-MAX_PWM (255), else ITerm += Ki * Perror
    PrevEnc = Encoder; PrevInput = input

with the defaults Kp 20, Kd 12, Ki 0, Ko 50. It is a velocity-form controller: the PWM
changes by ``(Kp * Perror - Kd * dInput) / Ko`` per frame, so an error of 1-2 counts per
frame changes nothing (20 * 2 / 50 = 0): a wheel commanded at 1-2 counts per frame never
starts from rest, a running wheel settles anywhere within about 2 counts per frame of its
target, and the PWM follows a deceleration only as fast as the error drives it down.

:class:`FirmwarePid` is one wheel's controller. :class:`PidWheelDrive` is the firmware's
``updatePID`` for two wheels on top of a plant with ``set_wheel_targets(left, right)``
[rad/s] and ``encoder_counts`` (for example :class:`navkf_ros.sim.simulator.RobotSimulator`):
the PWM is turned into the plant's wheel speed target by a linear motor model
(``pwm / max_pwm * full_pwm_speed_rad_s``, nothing below ``static_pwm``), and the plant's
own motor model (first-order lag, acceleration limit) stands for the motor's mechanics.
The caller runs :meth:`PidWheelDrive.frame` once per PID frame; the frame length is the
caller's business (the firmware's is ``1000 // PID_RATE`` integer milliseconds).
"""

from __future__ import annotations

import math
from typing import Tuple

#: the firmware's default gains, Kp:Kd:Ki:Ko (what ``u`` sets)
DEFAULT_GAINS: Tuple[int, int, int, int] = (20, 12, 0, 50)
#: the firmware's MAX_PWM
MAX_PWM = 255


def c_div(numerator: int, denominator: int) -> int:
    """Integer division as C does it: the quotient truncated towards zero."""
    if denominator == 0:
        raise ZeroDivisionError('c_div by zero')
    quotient = abs(numerator) // abs(denominator)
    return quotient if (numerator >= 0) == (denominator > 0) else -quotient


def _check_gains(gains) -> Tuple[int, int, int, int]:
    values = tuple(gains)
    if len(values) != 4 or not all(isinstance(g, int) and not isinstance(g, bool)
                                   for g in values):
        raise ValueError(f'PID gains must be four integers Kp, Kd, Ki, Ko, got {gains!r}')
    if values[3] == 0:
        raise ValueError(f'PID gain Ko must not be 0 (it divides), got {gains!r}')
    return values  # type: ignore[return-value]


class FirmwarePid:
    """One wheel's PID of the firmware (``SetPointInfo`` plus ``doPID``)."""

    def __init__(self, gains=DEFAULT_GAINS, max_pwm: int = MAX_PWM) -> None:
        if not (isinstance(max_pwm, int) and max_pwm > 0):
            raise ValueError(f'max_pwm must be a positive integer, got {max_pwm!r}')
        self.gains = _check_gains(gains)
        self.max_pwm = max_pwm
        self.target = 0
        self.output = 0
        self._prev_enc = 0
        self._prev_input = 0
        self._iterm = 0

    def set_gains(self, gains) -> None:
        """Set Kp, Kd, Ki, Ko (the ``u`` command); the PID state is kept."""
        self.gains = _check_gains(gains)

    @property
    def prev_input(self) -> int:
        """Return the counts the wheel moved in the last frame (the firmware's ``PrevInput``)."""
        return self._prev_input

    def reset(self, encoder: int) -> None:
        """``resetPID``: target, output and memory to zero, encoder reference to ``encoder``."""
        self.target = 0
        self.output = 0
        self._prev_enc = int(encoder)
        self._prev_input = 0
        self._iterm = 0

    def frame(self, encoder: int) -> int:
        """Run one frame with the encoder count now; return the new PWM output."""
        kp, kd, ki, ko = self.gains
        encoder = int(encoder)
        moved = encoder - self._prev_enc
        error = int(self.target) - moved
        output = c_div(kp * error - kd * (moved - self._prev_input) + self._iterm, ko)
        self._prev_enc = encoder
        output += self.output
        if output >= self.max_pwm:
            output = self.max_pwm
        elif output <= -self.max_pwm:
            output = -self.max_pwm
        else:
            self._iterm += ki * error
        self.output = output
        self._prev_input = moved
        return output


class PidWheelDrive:
    """
    The firmware's two-wheel speed loop (``m`` targets, ``updatePID``) driving a plant.

    Parameters
    ----------
    plant
        Has ``set_wheel_targets(left_rad_s, right_rad_s)`` and ``encoder_counts``.
    full_pwm_speed_rad_s
        Wheel speed the motor model gives at ``max_pwm`` (no-load speed) [rad/s].
    gains
        Kp, Kd, Ki, Ko.
    static_pwm
        PWM magnitudes below this give no speed (static friction of the gear motor).

    """

    def __init__(self, plant, full_pwm_speed_rad_s: float = 20.0, gains=DEFAULT_GAINS,
                 max_pwm: int = MAX_PWM, static_pwm: int = 0) -> None:
        if not (math.isfinite(full_pwm_speed_rad_s) and full_pwm_speed_rad_s > 0.0):
            raise ValueError('full_pwm_speed_rad_s must be positive and finite, '
                             f'got {full_pwm_speed_rad_s!r}')
        if not (isinstance(static_pwm, int) and 0 <= static_pwm <= max_pwm):
            raise ValueError(f'static_pwm must be an integer in [0, max_pwm], got {static_pwm!r}')
        self.plant = plant
        self.full_pwm_speed_rad_s = float(full_pwm_speed_rad_s)
        self.static_pwm = static_pwm
        self.wheels = (FirmwarePid(gains, max_pwm), FirmwarePid(gains, max_pwm))
        self.moving = False
        self.frames = 0
        self.reset()

    @property
    def gains(self) -> Tuple[int, int, int, int]:
        """Return the gains in force (both wheels share them)."""
        return self.wheels[0].gains

    def set_gains(self, gains) -> None:
        """Set new gains for both wheels (the ``u`` command)."""
        for pid in self.wheels:
            pid.set_gains(gains)

    @property
    def targets(self) -> Tuple[int, int]:
        """Return the targets in counts per frame (0, 0 when stopped)."""
        return (int(self.wheels[0].target), int(self.wheels[1].target))

    @property
    def pwm(self) -> Tuple[int, int]:
        """Return the PWM outputs now applied to the motors."""
        return (self.wheels[0].output, self.wheels[1].output)

    def reset(self) -> None:
        """``resetPID`` on both wheels and the motors stopped."""
        counts = self.plant.encoder_counts
        for pid, count in zip(self.wheels, counts):
            pid.reset(count)
        self._apply()

    def set_targets(self, left: int, right: int) -> None:
        """Set the targets (``m L R``): ``m 0 0`` stops and resets the PID, anything else moves."""
        if left == 0 and right == 0:
            self.stop()
            return
        self.wheels[0].target = int(left)
        self.wheels[1].target = int(right)
        self.moving = True

    def stop(self) -> None:
        """Stop the motors and reset the PID (``m 0 0``, the auto-stop, ``r``)."""
        self.moving = False
        self.reset()

    def frame(self) -> None:
        """Run one PID frame, the firmware's ``updatePID``, on the plant's encoder counts now."""
        self.frames += 1
        counts = self.plant.encoder_counts
        if not self.moving:
            if any(pid.prev_input != 0 for pid in self.wheels):
                self.reset()
            return
        for pid, count in zip(self.wheels, counts):
            pid.frame(count)
        self._apply()

    def _speed(self, pwm: int) -> float:
        if abs(pwm) < self.static_pwm or pwm == 0:
            return 0.0
        return pwm / self.wheels[0].max_pwm * self.full_pwm_speed_rad_s

    def _apply(self) -> None:
        self.plant.set_wheel_targets(self._speed(self.wheels[0].output),
                                     self._speed(self.wheels[1].output))
