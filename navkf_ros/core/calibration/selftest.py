"""
The self-test's sequence and its analysis (sans I/O: the clock and readings passed in).

:class:`SelfTest` runs the phases one after another, each from rest and followed by a
stop: the robot standing (the gyro's bias and noise, the encoders still), each wheel
alone forward then back, a turn in place, a speed step on each wheel, and a ladder of
small commands on each wheel from rest (the smallest that moves; the ladder of a wheel
ends at the first). Phases run by time, not by the odometry, so a miswired robot still
ends them. Each phase records its samples until the end of its stop (a turn's
coasting counts); the step response only the samples before the stop. A wheel faster
than ``runaway_factor`` times its command (plus a margin) is a runaway: the wheels are
stopped at once and every later phase is skipped.
:func:`analyse` turns the recording into :class:`~.wiring.Finding` rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from navkf_ros.core.calibration.gyro import stamps_period_s, still_gyro
from navkf_ros.core.calibration.step_response import (
    counts_per_frame, smallest_moving_command, step_response)
from navkf_ros.core.calibration.wiring_findings import (
    FAULT, Finding, INFO, OK, turn_findings, TurnTrial, wheel_findings, WheelTrial)
from navkf_ros.core.kinematics import ticks_to_angle


@dataclass(frozen=True)
class SelfTestLimits:
    """Speeds [rad/s of a wheel] and durations [s] of the self-test (printed first)."""

    rest_s: float = 5.0
    wheel_speed_rad_s: float = 3.0
    trial_s: float = 1.5
    turn_s: float = 3.0
    step_speed_rad_s: float = 6.0
    step_s: float = 1.5
    ladder_s: float = 1.0
    settle_s: float = 0.7
    runaway_factor: float = 1.5
    runaway_margin_rad_s: float = 2.0

    def __post_init__(self) -> None:
        """Validate: every figure positive and finite."""
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive finite number, got {value!r}')

    @property
    def top_speed_rad_s(self) -> float:
        """Return the fastest wheel command of the test."""
        return max(self.wheel_speed_rad_s, self.step_speed_rad_s)


@dataclass
class Phase:
    """One phase: its commands, duration, and what was recorded."""

    name: str
    kind: str
    wheel: str
    left_rad_s: float
    right_rad_s: float
    duration_s: float
    joints: List[Tuple[float, float, float]] = field(default_factory=list)
    gyro: List[Tuple[float, float, float]] = field(default_factory=list)
    runaway: bool = False
    skipped: bool = False
    stopped_at_s: Optional[float] = None

    @property
    def command_rad_s(self) -> float:
        """Return the commanded wheel's speed (the left one for the rest and the turn)."""
        return self.right_rad_s if self.wheel == 'right' else self.left_rad_s


def plan(limits: SelfTestLimits, ladder_rad_s: Sequence[float]) -> List[Phase]:
    """Return the phases of the self-test (see the module)."""
    w, s = limits.wheel_speed_rad_s, limits.step_speed_rad_s
    phases = [Phase('rest', 'rest', '', 0.0, 0.0, limits.rest_s)]
    for wheel in ('left', 'right'):
        for sign, word in ((1.0, 'forward'), (-1.0, 'back')):
            left, right = (sign * w, 0.0) if wheel == 'left' else (0.0, sign * w)
            phases.append(Phase(f'{wheel} {word}', 'wheel', wheel, left, right,
                                limits.trial_s))
    phases.append(Phase('turn', 'turn', '', -w, w, limits.turn_s))
    for wheel in ('left', 'right'):
        left, right = (s, 0.0) if wheel == 'left' else (0.0, s)
        phases.append(Phase(f'{wheel} step', 'step', wheel, left, right, limits.step_s))
    for wheel in ('left', 'right'):
        for c in ladder_rad_s:
            left, right = (c, 0.0) if wheel == 'left' else (0.0, c)
            phases.append(Phase(f'{wheel} ladder {c:.3f}', 'ladder', wheel, left, right,
                                limits.ladder_s))
    return phases


class SelfTest:
    """
    Run the phases: ``feed_gyro(t, yaw, rate)`` and ``step(t, left_rad, right_rad)``.

    ``step`` returns the wheel commands [rad/s] (left, right), or None when done.
    """

    def __init__(self, limits: SelfTestLimits = SelfTestLimits(),
                 ladder_rad_s: Sequence[float] = (0.5, 1.0, 1.5, 2.0)) -> None:
        self.limits = limits
        self.phases = plan(limits, ladder_rad_s)
        self.index = 0
        self._start: Optional[float] = None
        self._stop_until: Optional[float] = None

    @property
    def phase(self) -> Optional[Phase]:
        """Return the phase now running (None once done)."""
        return self.phases[self.index] if self.index < len(self.phases) else None

    def feed_gyro(self, t_s: float, yaw_rad: float, rate_rad_s: float) -> None:
        """Record a gyro sample (yaw unwrapped) into the running phase."""
        phase = self.phase
        if phase is not None and self._start is not None:
            phase.gyro.append((max(0.0, t_s - self._start), yaw_rad, rate_rad_s))

    def step(self, t_s: float, left_rad: float,
             right_rad: float) -> Optional[Tuple[float, float]]:
        """Feed the time and the joints; return the wheel commands, or None when done."""
        while self.phase is not None:
            phase = self.phase
            if self._stop_until is not None:
                if t_s < self._stop_until:
                    if t_s - self._start > phase.joints[-1][0]:
                        phase.joints.append((t_s - self._start, left_rad, right_rad))
                    return 0.0, 0.0
                self._stop_until = None
                self._advance()
                continue
            if self._start is None:
                if self._skip(phase):
                    phase.skipped = True
                    self.index += 1
                    continue
                self._start = t_s
            elapsed = t_s - self._start
            if not phase.joints or elapsed > phase.joints[-1][0]:
                phase.joints.append((elapsed, left_rad, right_rad))
            if elapsed >= phase.duration_s or self._ran_away(phase):
                phase.stopped_at_s = elapsed
                self._stop_until = t_s + self.limits.settle_s
                return 0.0, 0.0
            return phase.left_rad_s, phase.right_rad_s
        return None

    def _advance(self) -> None:
        self.index += 1
        self._start = None

    def _skip(self, phase: Phase) -> bool:
        if any(p.runaway for p in self.phases):
            return True
        if phase.kind == 'ladder':
            return any(p.kind == 'ladder' and p.wheel == phase.wheel and not p.skipped
                       and _moved(p) for p in self.phases[:self.index])
        return False

    def _ran_away(self, phase: Phase) -> bool:
        if phase.kind == 'rest' or len(phase.joints) < 2:
            return False
        # The speed over the last 0.15 s or more: one late reading is no runaway.
        t1, l1, r1 = phase.joints[-1]
        earlier = [j for j in phase.joints if j[0] <= t1 - 0.15]
        if not earlier:
            return False
        t0, l0, r0 = earlier[-1]
        limit = (self.limits.runaway_factor * max(abs(phase.left_rad_s),
                                                  abs(phase.right_rad_s))
                 + self.limits.runaway_margin_rad_s)
        if max(abs(l1 - l0), abs(r1 - r0)) / (t1 - t0) > limit:
            phase.runaway = True
        return phase.runaway


def _delta(samples: Sequence[Tuple[float, float, float]], index: int) -> float:
    return samples[-1][index] - samples[0][index] if len(samples) >= 2 else 0.0


def _moved(phase: Phase, moved_rad: float = 0.05) -> bool:
    index = 2 if phase.wheel == 'right' else 1
    return _delta(phase.joints, index) * math.copysign(1.0, phase.command_rad_s) >= moved_rad


def analyse(test: SelfTest, wheel_radius_m: float, wheel_separation_m: float,
            ticks_per_rev: int, pid_rate_hz: float,
            gyro_invert: Optional[bool] = None,
            sent_counts: Optional[Callable[[float], int]] = None,
            bridge_min_counts: int = 0) -> List[Finding]:
    """
    Return the findings of a finished (or stopped) self-test.

    ``sent_counts`` maps a wheel command [rad/s] to the counts per PID frame the motor
    bridge really sends for it (its raise-or-zero rule with ``bridge_min_counts``); by
    default the plain rounding. The board minimum written is what was sent, never the
    command: a bridge that raised 2 counts to its minimum 3 moved the wheel with 3.
    """
    findings: List[Finding] = []
    by_kind: Dict[str, List[Phase]] = {}
    for phase in test.phases:
        if phase.joints and not phase.skipped:
            by_kind.setdefault(phase.kind, []).append(phase)
    count_rad = ticks_to_angle(1.5, ticks_per_rev)
    for rest in by_kind.get('rest', []):
        findings.extend(_rest_findings(rest, count_rad))
    for phase in by_kind.get('wheel', []):
        gyro = _delta(phase.gyro, 1) if len(phase.gyro) >= 2 else None
        trial = WheelTrial(phase.wheel, phase.command_rad_s, phase.stopped_at_s or 1e-3,
                           _delta(phase.joints, 1), _delta(phase.joints, 2), gyro,
                           phase.runaway)
        findings.append(wheel_findings(trial, wheel_radius_m, wheel_separation_m))
    for phase in by_kind.get('turn', []):
        encoder_yaw = wheel_radius_m * (_delta(phase.joints, 2) - _delta(phase.joints, 1)) \
            / wheel_separation_m
        gyro = _delta(phase.gyro, 1) if len(phase.gyro) >= 2 else None
        findings.extend(turn_findings(TurnTrial(encoder_yaw, gyro), ticks_per_rev,
                                      wheel_separation_m, gyro_invert))
    for phase in by_kind.get('step', []):
        findings.append(_step_finding(phase))
    ladders = by_kind.get('ladder', [])
    for wheel in ('left', 'right'):
        trials = [(p.command_rad_s, _delta(p.joints, 2 if wheel == 'right' else 1))
                  for p in ladders if p.wheel == wheel]
        if not trials:
            continue
        smallest = smallest_moving_command(trials)
        if smallest is None:
            findings.append(Finding(f'{wheel} smallest command', FAULT,
                                    f'no command up to {max(c for c, _ in trials):.2f} '
                                    'rad/s moved the wheel from rest'))
            continue
        asked = max(1, counts_per_frame(smallest, ticks_per_rev, pid_rate_hz))
        counts = asked if sent_counts is None else max(1, abs(sent_counts(smallest)))
        fix = {'/**': {'board_min_counts': counts}}   # motor_bridge and the controller
        how = f'{counts} counts per PID frame'
        if counts != asked:
            how = (f'{asked} counts per PID frame, sent as {counts} by motor_bridge with '
                   f'board_min_counts {bridge_min_counts}')
        if bridge_min_counts > 1 and counts == bridge_min_counts:
            how += ('; the board may start lower: run with board_min_counts 1 to '
                    'measure below it')
        findings.append(Finding(
            f'{wheel} smallest command', INFO, f'{smallest:.2f} rad/s ({how}) moves the '
            'wheel from rest', fix))
    return findings


def _rest_findings(rest: Phase, count_rad: float) -> List[Finding]:
    out = []
    moved = max(abs(_delta(rest.joints, 1)), abs(_delta(rest.joints, 2)))
    if moved > count_rad:
        out.append(Finding('encoders at rest', FAULT, f'the encoders counted {moved:.3f} '
                           'rad standing still: electrical noise or a loose wheel'))
    else:
        out.append(Finding('encoders at rest', OK, 'still'))
    stamps = [g[0] for g in rest.gyro]
    period = stamps_period_s(stamps)
    if period is None or len(rest.gyro) < 10:
        out.append(Finding('gyro', FAULT, 'no gyro data standing still (imu/data silent)'))
        return out
    still = still_gyro([g[2] for g in rest.gyro], period)
    out.append(Finding('gyro', OK, f'{1.0 / period:.0f} Hz, bias {still.bias_deg_h:.1f} '
                       f'+- {still.bias_uncertainty_deg_h:.1f} deg/h, noise '
                       f'{math.degrees(still.noise_std_rad_s):.3f} deg/s per sample'))
    return out


def _step_finding(phase: Phase) -> Finding:
    end = phase.stopped_at_s if phase.stopped_at_s is not None else math.inf
    samples = [j for j in phase.joints if j[0] <= end]
    times = [j[0] for j in samples]
    angles = [j[2 if phase.wheel == 'right' else 1] for j in samples]
    try:
        resp = step_response(times, angles, phase.command_rad_s)
    except ValueError as exc:
        return Finding(f'{phase.wheel} step', FAULT, f'no step response: {exc}')
    rise = 'never reached 90 %' if resp.rise_time_s is None else \
        f'rise time {resp.rise_time_s * 1000.0:.0f} ms'
    # Figures of the board's PID, not faults; a wheel that never gets there is one.
    status = INFO if resp.rise_time_s is not None else FAULT
    return Finding(f'{phase.wheel} step', status,
                   f'{resp.command_rad_s:.1f} rad/s: {rise}, steady-state error '
                   f'{resp.steady_state_error * 100.0:+.1f} %, overshoot '
                   f'{resp.overshoot * 100.0:.0f} %')
