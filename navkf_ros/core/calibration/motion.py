"""
The calibration runs' motions, driven by the robot's own wheel odometry (sans I/O).

A calibration moves the robot by its encoders (the spin test's turns, UMBmark's square):
:class:`WheelOdometry` integrates the wheel angles with the nominal geometry and
:class:`MotionScript` turns a list of segments (:class:`Straight`, :class:`Turn`,
:class:`Pause`) into wheel speed commands, ``step(t_s, left_rad, right_rad)``. The same
script drives the simulator in the tests and the real robot in ``navkf_setup``; the clock
and the wheel angles are passed in.

Targets are absolute in the odometry frame of the run's start (a square's corners are at
0, -90, -180, -270 deg whatever the previous turn's overshoot), each segment slows down
as it nears its end (``sqrt(2 a d)``, down to a floor speed), and a straight holds the
heading of its segment.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple, Union

from navkf_ros.core.kinematics import (
    angle_diff, integrate_arc, inverse_kinematics, Pose2D, wheel_travel_to_body)


class WheelOdometry:
    """Dead reckoning from the two wheel angles [rad] with the nominal geometry."""

    def __init__(self, wheel_radius_m: float, wheel_separation_m: float) -> None:
        if not (math.isfinite(wheel_radius_m) and wheel_radius_m > 0.0):
            raise ValueError(f'wheel_radius_m must be > 0, got {wheel_radius_m!r}')
        if not (math.isfinite(wheel_separation_m) and wheel_separation_m > 0.0):
            raise ValueError(f'wheel_separation_m must be > 0, got {wheel_separation_m!r}')
        self.wheel_radius_m = float(wheel_radius_m)
        self.wheel_separation_m = float(wheel_separation_m)
        self.pose = Pose2D(0.0, 0.0, 0.0)
        self._last: Optional[Tuple[float, float]] = None

    def reset(self) -> None:
        """Pose back to zero; the next reading is the new reference."""
        self.pose = Pose2D(0.0, 0.0, 0.0)
        self._last = None

    def update(self, left_rad: float, right_rad: float) -> Pose2D:
        """Feed the cumulative wheel angles, return the pose (yaw continuous)."""
        if not (math.isfinite(left_rad) and math.isfinite(right_rad)):
            raise ValueError(f'wheel angles must be finite, got {left_rad!r}, {right_rad!r}')
        if self._last is not None:
            r = self.wheel_radius_m
            ds, dyaw = wheel_travel_to_body(r * (left_rad - self._last[0]),
                                            r * (right_rad - self._last[1]),
                                            self.wheel_separation_m)
            self.pose = integrate_arc(self.pose, ds, dyaw)
        self._last = (float(left_rad), float(right_rad))
        return self.pose


@dataclass(frozen=True)
class Straight:
    """Drive ``distance_m`` along the heading ``heading_rad`` (of the run's frame)."""

    distance_m: float
    heading_rad: float = 0.0


@dataclass(frozen=True)
class Turn:
    """Turn in place until the odometry's heading is ``heading_rad`` (continuous)."""

    heading_rad: float


@dataclass(frozen=True)
class Pause:
    """Stand still for ``duration_s``."""

    duration_s: float


Segment = Union[Straight, Turn, Pause]


@dataclass(frozen=True)
class MotionLimits:
    """
    Speeds and accelerations of a calibration run (what ``navkf_setup`` prints first).

    ``settle_s`` is the stop after every segment, so a turn's overshoot is over before
    the next segment reads the odometry.
    """

    speed_m_s: float = 0.1
    yaw_rate_rad_s: float = 0.8
    accel_m_s2: float = 0.2
    yaw_accel_rad_s2: float = 1.5
    min_speed_m_s: float = 0.01
    min_yaw_rate_rad_s: float = 0.05
    heading_gain: float = 2.0
    settle_s: float = 0.5

    def __post_init__(self) -> None:
        """Validate: every figure positive and finite."""
        for name in ('speed_m_s', 'yaw_rate_rad_s', 'accel_m_s2', 'yaw_accel_rad_s2',
                     'min_speed_m_s', 'min_yaw_rate_rad_s', 'heading_gain', 'settle_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive finite number, got {value!r}')


def square_path(side_m: float, clockwise: bool) -> List[Segment]:
    """Return UMBmark's square: four sides of ``side_m``, turning right when clockwise."""
    if not (math.isfinite(side_m) and side_m > 0.0):
        raise ValueError(f'side_m must be > 0, got {side_m!r}')
    sign = -1.0 if clockwise else 1.0
    segments: List[Segment] = []
    for corner in range(4):
        heading = sign * corner * 0.5 * math.pi
        segments.append(Straight(side_m, heading))
        segments.append(Turn(heading + sign * 0.5 * math.pi))
    return segments


def spin_path(turns: float) -> List[Segment]:
    """Return ``turns`` full turns in place (negative: clockwise)."""
    if not math.isfinite(turns) or turns == 0.0:
        raise ValueError(f'turns must be a non-zero finite number, got {turns!r}')
    return [Turn(turns * 2.0 * math.pi)]


class MotionScript:
    """
    Run segments by the wheel odometry: ``step(t_s, left_rad, right_rad) -> (wl, wr)``.

    Returns wheel speed commands [rad/s] (left, right) until the last segment and its
    settle are over, then None. :attr:`odometry` holds the odometry pose of the run.
    """

    def __init__(self, segments: Sequence[Segment], wheel_radius_m: float,
                 wheel_separation_m: float, limits: MotionLimits = MotionLimits()) -> None:
        self.segments = list(segments)
        for seg in self.segments:
            if not isinstance(seg, (Straight, Turn, Pause)):
                raise TypeError(f'not a segment: {seg!r}')
        self.limits = limits
        self.odometry = WheelOdometry(wheel_radius_m, wheel_separation_m)
        self.index = 0
        self._segment_start: Optional[Pose2D] = None
        self._settle_until: Optional[float] = None
        self._pause_until: Optional[float] = None

    @property
    def done(self) -> bool:
        """Return True once every segment has run."""
        return self.index >= len(self.segments)

    def step(self, t_s: float, left_rad: float,
             right_rad: float) -> Optional[Tuple[float, float]]:
        """Feed the time and wheel angles; return the wheel commands or None when done."""
        pose = self.odometry.update(left_rad, right_rad)
        while not self.done:
            if self._settle_until is not None:
                if t_s < self._settle_until:
                    return 0.0, 0.0
                self._settle_until = None
                self.index += 1
                self._segment_start = None
                continue
            command = self._command(self.segments[self.index], t_s, pose)
            if command is not None:
                return self._wheels(*command)
            self._settle_until = t_s + self.limits.settle_s
        return None

    def _command(self, seg: Segment, t_s: float,
                 pose: Pose2D) -> Optional[Tuple[float, float]]:
        lim = self.limits
        if self._segment_start is None:
            self._segment_start = pose
            self._pause_until = t_s + seg.duration_s if isinstance(seg, Pause) else None
        if isinstance(seg, Pause):
            return (0.0, 0.0) if t_s < self._pause_until else None
        if isinstance(seg, Turn):
            remaining = seg.heading_rad - pose.yaw
            direction = math.copysign(1.0, seg.heading_rad - self._segment_start.yaw)
            if remaining * direction <= 0.0:
                return None
            w = min(lim.yaw_rate_rad_s,
                    max(lim.min_yaw_rate_rad_s,
                        math.sqrt(2.0 * lim.yaw_accel_rad_s2 * abs(remaining))))
            return 0.0, direction * w
        start = self._segment_start
        along = ((pose.x - start.x) * math.cos(seg.heading_rad)
                 + (pose.y - start.y) * math.sin(seg.heading_rad))
        remaining = seg.distance_m - along
        if remaining <= 0.0:
            return None
        v = min(lim.speed_m_s, max(lim.min_speed_m_s,
                                   math.sqrt(2.0 * lim.accel_m_s2 * remaining)))
        w = lim.heading_gain * angle_diff(seg.heading_rad, pose.yaw)
        w = max(-lim.yaw_rate_rad_s, min(lim.yaw_rate_rad_s, w))
        return v, w

    def _wheels(self, v: float, w: float) -> Tuple[float, float]:
        return inverse_kinematics(v, w, self.odometry.wheel_radius_m,
                                  self.odometry.wheel_separation_m)
