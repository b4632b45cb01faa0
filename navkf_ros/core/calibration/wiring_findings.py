"""
The self-test's findings from recorded motion: which wire is wrong, which value to set.

Each wheel is driven alone, forward then back (:class:`WheelTrial`), then the robot turns
in place (:class:`TurnTrial`). The physical direction a wheel turned is what the gyro saw:
the left wheel alone forward turns the robot clockwise (negative yaw, REP 103), the right
one counter-clockwise. Against that, the joints' readings tell the faults apart:

=======================================  ===================  ====================
commanded wheel forward, what is seen    joint that moved      gyro's yaw sign
=======================================  ===================  ====================
correct                                  commanded, forward    commanded wheel's
motors swapped                           the other, forward    the other wheel's
encoder cables swapped                   the other, forward    commanded wheel's
motor reversed                           commanded, backward   reversed
encoder reversed                         commanded, backward   commanded wheel's
=======================================  ===================  ====================

Under the firmware's PID a wheel whose encoder counts against its motor runs away to full
PWM: the tool stops it at once and marks the trial ``runaway`` (the two last rows; under
the PID swapped cables run away too, and the other wheel's joint then moves forward
faster than the commanded one: that tells a swap from a reversal). The
turn in place compares the gyro's turn with the encoders': an opposite sign is an
inverted gyro, a ratio away from 1 a wrong ``ticks_per_rev`` (far off, often a factor
of 2 or 4: quadrature) or ``wheel_separation`` (a few per cent: do the spin test).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Sequence

OK = 'ok'
INFO = 'info'
FAULT = 'fault'
WHEELS = ('left', 'right')
QUADRATURE_FACTORS = (0.25, 0.5, 2.0, 4.0)


@dataclass(frozen=True)
class Finding:
    """One row of the findings table; ``params`` maps node -> {parameter: new value}."""

    check: str
    status: str
    message: str
    params: Dict[str, Dict[str, object]] = field(default_factory=dict)


@dataclass(frozen=True)
class WheelTrial:
    """One wheel commanded alone: the joints' and the gyro's changes over the trial."""

    wheel: str
    command_rad_s: float
    duration_s: float
    left_rad: float
    right_rad: float
    gyro_yaw_rad: Optional[float] = None
    runaway: bool = False

    def __post_init__(self) -> None:
        """Validate the wheel's name and the figures."""
        if self.wheel not in WHEELS:
            raise ValueError(f'wheel must be left or right, got {self.wheel!r}')
        if self.command_rad_s == 0.0 or not self.duration_s > 0.0:
            raise ValueError('a trial needs a non-zero command and a positive duration')


@dataclass(frozen=True)
class TurnTrial:
    """A turn in place: the encoders' and the gyro's yaw change [rad] (gyro: None if none)."""

    encoder_yaw_rad: float
    gyro_yaw_rad: Optional[float]


def _physical(trial: WheelTrial, min_yaw_rad: float) -> Optional[str]:
    """Return which wheel the gyro says moved forward ('left'/'right'), or None."""
    if trial.gyro_yaw_rad is None or abs(trial.gyro_yaw_rad) < min_yaw_rad:
        return None
    forward = trial.gyro_yaw_rad * math.copysign(1.0, trial.command_rad_s)
    return 'right' if forward > 0.0 else 'left'


def wheel_findings(trial: WheelTrial, wheel_radius_m: float,
                   wheel_separation_m: float, moved_fraction: float = 0.3) -> Finding:
    """Return the finding of one wheel trial (see the module's table)."""
    name = trial.wheel
    other = 'right' if name == 'left' else 'left'
    sign = math.copysign(1.0, trial.command_rad_s)
    expected = abs(trial.command_rad_s) * trial.duration_s
    threshold = moved_fraction * expected
    moved = {'left': trial.left_rad * sign, 'right': trial.right_rad * sign}
    min_yaw = 0.3 * wheel_radius_m * expected / wheel_separation_m
    physical = _physical(trial, min_yaw)
    direction = 'forward' if sign > 0.0 else 'back'
    check = f'{name} wheel {direction}'
    if moved[other] >= threshold and moved[other] > abs(moved[name]):
        if physical == other:
            cause = 'the MOTORS are swapped (left command drives the right wheel): swap them'
        elif physical == name:
            cause = 'the ENCODER cables are swapped: swap them'
        else:
            cause = 'motors or encoder cables swapped'
        return Finding(check, FAULT, f'{name} command moved the {other} joint: {cause}')
    if trial.runaway or moved[name] < -threshold:
        if physical == name:
            cause = (f'the {name} ENCODER is reversed (the wheel turned {direction}, its '
                     'encoder counted the other way): swap its A and B wires')
        elif physical == other:
            cause = (f'the {name} MOTOR is reversed (the wheel turned the wrong way): swap '
                     'its two motor leads')
        else:
            cause = (f'the {name} encoder and motor disagree: swap the motor leads (if the '
                     'wheel turned the wrong way) or the encoder A/B (if it turned right)')
        what = 'ran away (stopped at once)' if trial.runaway else 'counted backwards'
        return Finding(check, FAULT, f'{name} wheel {what}: {cause}')
    if moved[name] < threshold:
        return Finding(check, FAULT, f'{name} wheel did not move ({moved[name]:.2f} rad of '
                       f'{expected:.2f}): motor unpowered, or the command below the '
                       "board's minimum")
    if abs(moved[other]) >= threshold:
        return Finding(check, FAULT, f'both wheels moved for the {name} command')
    if physical == other:
        return Finding(check, FAULT, f'{name} wheel: the joint counted {direction} but the '
                       'robot turned the other way: motor AND encoder reversed, or the '
                       'gyro inverted (see the turn)')
    return Finding(check, OK, f'{name} joint moved {direction} '
                   f'{moved[name] / expected * 100.0:.0f} % of the command')


def turn_findings(turn: TurnTrial, ticks_per_rev: int, wheel_separation_m: float,
                  gyro_invert: Optional[bool] = None, tolerance: float = 0.03,
                  ticks_tolerance: float = 0.2) -> List[Finding]:
    """Return the findings of the turn in place (gyro sign and gyro/encoder ratio)."""
    if turn.gyro_yaw_rad is None:
        return [Finding('gyro', FAULT, 'no gyro data during the turn (imu/data silent)')]
    if abs(turn.encoder_yaw_rad) < 0.2:
        return [Finding('turn', FAULT, 'the encoders saw no turn: see the wheel checks')]
    ratio = turn.gyro_yaw_rad / turn.encoder_yaw_rad
    findings = []
    if ratio < 0.0:
        params = {}
        if gyro_invert is not None:
            params = {'gyro_driver': {'invert': not gyro_invert}}
        findings.append(Finding('gyro sign', FAULT, 'the gyro turns against the encoders: '
                                'the gyro is inverted (gyro_driver invert)', params))
        ratio = -ratio
    else:
        findings.append(Finding('gyro sign', OK, 'gyro and encoders turn the same way'))
    if abs(ratio - 1.0) <= tolerance:
        findings.append(Finding('turn ratio', OK, f'gyro/encoder turn {ratio:.4f}'))
    elif abs(ratio - 1.0) > ticks_tolerance:
        factor = 1.0 / ratio
        # A quadrature mistake (x1, x2, x4 decoding) is a factor of 2 or 4 exactly; the
        # rest of the ratio is the wheelbase's error (the spin test's business).
        nearest = min(QUADRATURE_FACTORS, key=lambda q: abs(math.log(factor / q)))
        exact = abs(factor / nearest - 1.0) < 0.05
        new_ticks = int(round(ticks_per_rev * (nearest if exact else factor)))
        findings.append(Finding(
            'turn ratio', FAULT, f'gyro/encoder turn {ratio:.3f}: the encoders count '
            f'{factor:.3f} x what ticks_per_rev says: ticks_per_rev {new_ticks}'
            + ('' if exact else ' (about: count the ticks of 10 wheel turns)'),
            {'/**': {'ticks_per_rev': new_ticks}}))
    else:
        findings.append(Finding(
            'turn ratio', FAULT, f'gyro/encoder turn {ratio:.3f}: wheel_separation about '
            f'{wheel_separation_m / ratio:.4f} m (run navkf_setup spin for the exact value)'))
    return findings


def summary(findings: Sequence[Finding]) -> int:
    """Return the exit status: 0 when no finding is a fault, else 1."""
    return 1 if any(f.status == FAULT for f in findings) else 0
