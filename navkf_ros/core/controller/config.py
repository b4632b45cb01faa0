"""
The tracker's configuration (:class:`TrackerConfig`), its states, the laws it can use.

The ``quadratic_controller`` node fills it from its parameters; the benchmark uses the
defaults. Everything is in core units (m, rad, s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
from typing import Callable, Dict, Tuple

from navkf_ros.core.controller.pure_pursuit import pure_pursuit_curvature
from navkf_ros.core.controller.quadratic_curve import quadratic_curve_curvature
from navkf_ros.core.controller.velocity_profile import MotionLimits
from navkf_ros.core.kinematics import counts_per_pid_frame_to_wheel_speed, wheel_radii


class TrackerStatus(enum.Enum):
    """Goal status, the subset of action_msgs/GoalStatus the controller uses."""

    IDLE = 'idle'
    EXECUTING = 'executing'
    SUCCEEDED = 'succeeded'
    ABORTED = 'aborted'
    CANCELED = 'canceled'


class Phase(enum.Enum):
    """What the tracker is doing for the current goal."""

    ALIGN = 'align'
    ROTATE_TO_PATH = 'rotate_to_path'
    TRACK = 'track'
    CORRECT = 'correct'
    ROTATE_TO_HEADING = 'rotate_to_heading'
    SETTLE = 'settle'
    DONE = 'done'


def board_speed_floors(wheel_radius_m: float, wheel_separation_m: float, ticks_per_rev: int,
                       pid_rate_hz: float, board_min_counts: int,
                       left_multiplier: float = 1.0,
                       right_multiplier: float = 1.0) -> Tuple[float, float]:
    """
    Return the slowest motions a board executes: ``board_min_counts`` per frame.

    Returns ``(v [m/s], w [rad/s])``: driving straight with both wheels at least at the
    minimum, and turning in place with the wheels at plus and minus at least the
    minimum. The frame is the firmware's (:func:`navkf_ros.core.kinematics.pid_frame_s`),
    so the counts the bridge sends are at least the minimum. With per-wheel radius
    multipliers the larger wheel turns slowest for a given ground speed: it sets the
    floors (:func:`navkf_ros.core.kinematics.wheel_radii`).
    """
    wheel_rad_s = counts_per_pid_frame_to_wheel_speed(board_min_counts, ticks_per_rev,
                                                      pid_rate_hz)
    v = wheel_rad_s * max(wheel_radii(wheel_radius_m, left_multiplier, right_multiplier))
    return v, 2.0 * v / wheel_separation_m


#: the defaults' floors: the default geometry (33 mm wheels 0.16 m apart, 1320 counts per
#: revolution), PID_RATE 30 and 3 counts per frame (the firmware's default gains)
DEFAULT_FLOORS = board_speed_floors(0.033, 0.16, 1320, 30.0, 3)

LAWS: Dict[str, Callable[[float, float], Tuple[float, float]]] = {
    'quadratic_curve': quadratic_curve_curvature,
    'pure_pursuit': pure_pursuit_curvature,
}


def _positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive finite number, got {value!r}')


@dataclass(frozen=True)
class TrackerConfig:
    """
    Everything the tracker is configured with (the node's parameters, in core units).

    Attributes
    ----------
    limits
        Speed and acceleration limits.
    law
        ``'quadratic_curve'`` or ``'pure_pursuit'``.
    lookahead_max_m
        ``S_max`` [m].
    lookahead_gain_m
        ``rho`` of ``S = S_max / (1 + rho |A|)`` [m] (``A`` is in 1/m).
    lookahead_min_m
        Lower bound of ``S`` [m].
    xy_goal_tolerance_m, yaw_goal_tolerance_rad
        Goal tolerances [m], [rad].
    allow_reverse
        Goal paths may be driven backwards when that needs less turning.
    approach_gain_1_s, rotate_gain_1_s
        Linear-approach gains of the profile near the goal [1/s].
    min_linear_speed_m_s, min_angular_speed_rad_s
        Speed floors toward a goal not reached yet [m/s], [rad/s]: at least what the
        motor board executes (:func:`board_speed_floors`; the defaults are its values
        for the default robot, 3 counts per 33 ms frame).
    rotate_enter_bearing_rad, rotate_exit_bearing_rad
        Turn in place when the target's bearing exceeds the first; drive again below the
        second [rad].
    search_window_m
        How far beyond the last projection the next one is searched [m].
    max_replans
        New paths from the current pose when the end is reached off the goal.
    time_budget_factor, time_budget_margin_s
        A goal is aborted after ``factor * minimum_time + margin`` [s].
    nominal_dt_s, max_dt_s
        Period assumed for the first step of a goal, and the largest step used [s].
    lookahead_turn_rad
        The look-ahead is shortened (down to ``lookahead_min_m``) so that the path turns
        by at most this much within it: on a short, tight curve the target stays on the
        curve instead of cutting the corner [rad].
    align_tolerance_rad
        A path starts with a turn in place onto its first direction when the robot's
        heading is further off than this [rad].
    wheel_lag_s
        Time constant of the wheels' lag behind a decelerating command (the motor
        board's PID) [s]: the approach profiles brake as if the robot were
        ``|measured speed| * wheel_lag_s`` further on.
    standstill_linear_m_s, standstill_angular_rad_s, standstill_dwell_s
        The goal has SUCCEEDED only when the odometry's own speed has stayed below
        these for ``standstill_dwell_s`` with the pose inside the tolerances [m/s],
        [rad/s], [s].
    correction_radius_m
        A robot stopped within this of the goal position but outside the tolerance is
        corrected by a straight creep (forwards or backwards along its heading; a
        reverse first, then a short straight path, when it is off to the side), not
        re-planned [m].
    max_corrections
        Corrections (creeps, heading re-turns after a coast) before the goal is ABORTED.
    stall_s
        A command at or above the speed floors while the odometry shows no motion for
        this long aborts the goal (the board cannot execute it) [s].

    """

    limits: MotionLimits = field(default_factory=MotionLimits)
    law: str = 'quadratic_curve'
    lookahead_max_m: float = 0.5
    lookahead_gain_m: float = 0.5
    lookahead_min_m: float = 0.1
    xy_goal_tolerance_m: float = 0.005
    yaw_goal_tolerance_rad: float = 0.005
    allow_reverse: bool = False
    approach_gain_1_s: float = 3.0
    rotate_gain_1_s: float = 3.0
    min_linear_speed_m_s: float = DEFAULT_FLOORS[0]
    min_angular_speed_rad_s: float = DEFAULT_FLOORS[1]
    rotate_enter_bearing_rad: float = math.radians(60.0)
    rotate_exit_bearing_rad: float = math.radians(15.0)
    search_window_m: float = 1.0
    max_replans: int = 3
    time_budget_factor: float = 3.0
    time_budget_margin_s: float = 10.0
    nominal_dt_s: float = 0.05
    max_dt_s: float = 0.5
    lookahead_turn_rad: float = 0.5
    align_tolerance_rad: float = math.radians(1.0)
    wheel_lag_s: float = 0.15
    standstill_linear_m_s: float = 0.005
    standstill_angular_rad_s: float = 0.02
    standstill_dwell_s: float = 0.3
    correction_radius_m: float = 0.1
    max_corrections: int = 6
    stall_s: float = 2.0

    def __post_init__(self) -> None:
        """Validate; raise ValueError naming the bad value."""
        if self.law not in LAWS:
            raise ValueError(f'law must be one of {sorted(LAWS)}, got {self.law!r}')
        for name in ('lookahead_max_m', 'lookahead_min_m', 'xy_goal_tolerance_m',
                     'yaw_goal_tolerance_rad', 'approach_gain_1_s', 'rotate_gain_1_s',
                     'search_window_m', 'time_budget_factor', 'nominal_dt_s', 'max_dt_s',
                     'lookahead_turn_rad', 'align_tolerance_rad', 'standstill_linear_m_s',
                     'standstill_angular_rad_s', 'correction_radius_m', 'stall_s'):
            _positive(name, getattr(self, name))
        if not (math.isfinite(self.lookahead_gain_m) and self.lookahead_gain_m >= 0.0):
            raise ValueError(f'lookahead_gain_m must be >= 0, got {self.lookahead_gain_m!r}')
        if self.lookahead_min_m > self.lookahead_max_m:
            raise ValueError(f'lookahead_min_m ({self.lookahead_min_m!r}) must not exceed '
                             f'lookahead_max_m ({self.lookahead_max_m!r})')
        if not (0.0 < self.rotate_exit_bearing_rad <= self.rotate_enter_bearing_rad
                < 0.5 * math.pi):
            raise ValueError('bearings must satisfy 0 < exit <= enter < pi/2, got '
                             f'exit={self.rotate_exit_bearing_rad!r}, '
                             f'enter={self.rotate_enter_bearing_rad!r}')
        for name in ('wheel_lag_s', 'standstill_dwell_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 10.0):
                raise ValueError(f'{name} must be in [0, 10] s, got {value!r}')
        if self.max_corrections < 0:
            raise ValueError(f'max_corrections must be >= 0, got {self.max_corrections!r}')
        if self.max_replans < 0 or self.time_budget_margin_s < 0.0:
            raise ValueError('max_replans and time_budget_margin_s must be >= 0')
