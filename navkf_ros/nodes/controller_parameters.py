"""
The quadratic_controller node's parameters: their declarations and the tracker's config.

Every parameter that sets a field of :class:`navkf_ros.core.controller.TrackerConfig`
takes its default from that field. The speed floors are checked against what the motor
board executes (:func:`speed_floors`).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Tuple

from navkf_ros.core.controller import MotionLimits, TrackerConfig
from navkf_ros.core.controller.config import board_speed_floors, LAWS
from navkf_ros.nodes.parameters import ParameterError, ParamSpec
from navkf_ros.nodes.shared_parameters import (
    board_min_counts_spec, cmd_vel_stamped_spec, encoder_specs, frame_specs, geometry_specs,
    pid_rate_spec, wheel_radius_multiplier_specs)

#: the one source of the controller's defaults (the bench's closed loop uses them too)
_DEFAULTS = TrackerConfig()
#: parameter -> MotionLimits field it sets (the parameter's default is the field's)
LIMIT_FIELDS = {
    'max_linear_speed': 'max_linear_speed_m_s',
    'max_angular_speed': 'max_angular_speed_rad_s',
    'max_linear_accel': 'max_linear_accel_m_s2',
    'max_angular_accel': 'max_angular_accel_rad_s2',
}
#: parameter -> TrackerConfig field it sets (the parameter's default is the field's)
CONFIG_FIELDS = {
    'lookahead_max': 'lookahead_max_m',
    'lookahead_gain': 'lookahead_gain_m',
    'xy_goal_tolerance': 'xy_goal_tolerance_m',
    'yaw_goal_tolerance': 'yaw_goal_tolerance_rad',
    'allow_reverse': 'allow_reverse',
    'law': 'law',
    'wheel_lag': 'wheel_lag_s',
    'standstill_linear_speed': 'standstill_linear_m_s',
    'standstill_angular_speed': 'standstill_angular_rad_s',
    'standstill_dwell': 'standstill_dwell_s',
}
#: the speed floors: 0 derives them from the board (speed_floors)
FLOOR_FIELDS = {
    'min_linear_speed': 'min_linear_speed_m_s',
    'min_angular_speed': 'min_angular_speed_rad_s',
}


def _default(name: str) -> Any:
    """Return the default of a parameter that sets a field of the tracker's config."""
    if name in LIMIT_FIELDS:
        return getattr(_DEFAULTS.limits, LIMIT_FIELDS[name])
    return getattr(_DEFAULTS, CONFIG_FIELDS[name])


def speed_floors(params: Dict[str, Any]) -> Tuple[float, float]:
    """
    Return the speed floors: derived from the board, or explicit and checked against it.

    The board executes ``board_min_counts`` per PID frame (``1000 // pid_rate`` ms) and
    not less; with ``ticks_per_rev`` and the wheel geometry that is the slowest straight
    drive and turn in place (:func:`navkf_ros.core.controller.config.board_speed_floors`).
    ``min_linear_speed`` / ``min_angular_speed`` 0 take those values; an explicit value
    below them would stall the robot short of its goal: ParameterError naming them all.
    """
    board = board_speed_floors(params['wheel_radius'], params['wheel_separation'],
                               params['ticks_per_rev'], params['pid_rate'],
                               params['board_min_counts'],
                               params['left_wheel_radius_multiplier'],
                               params['right_wheel_radius_multiplier'])
    floors = []
    for (name, _), least, unit in zip(FLOOR_FIELDS.items(), board, ('m/s', 'rad/s')):
        value = params[name]
        if value == 0.0:
            value = least
        elif value < least * (1.0 - 1e-9):
            raise ParameterError(
                f'{name} {value:g} {unit} is below what the motor board executes: '
                f'board_min_counts {params["board_min_counts"]} counts per frame of '
                f'{1000 // int(params["pid_rate"])} ms (pid_rate {params["pid_rate"]:g}) '
                f'with ticks_per_rev {params["ticks_per_rev"]}, wheel_radius '
                f'{params["wheel_radius"]:g} m and wheel_separation '
                f'{params["wheel_separation"]:g} m is {least:.4f} {unit}; a command at '
                f'{name} would stall (set it to at least {least:.4f}, or 0 to derive it)')
        floors.append(value)
    return floors[0], floors[1]


def tracker_config(params: Dict[str, Any]) -> TrackerConfig:
    """Build the tracker's config from the parameters (raises ValueError on bad values)."""
    limits = MotionLimits(**{field: params[name] for name, field in LIMIT_FIELDS.items()})
    v_min, w_min = speed_floors(params)
    return TrackerConfig(
        limits=limits, nominal_dt_s=1.0 / params['control_rate'],
        lookahead_min_m=min(_DEFAULTS.lookahead_min_m, params['lookahead_max']),
        min_linear_speed_m_s=v_min, min_angular_speed_rad_s=w_min,
        **{field: params[name] for name, field in CONFIG_FIELDS.items()})


SPECS = geometry_specs() + wheel_radius_multiplier_specs() + [
    s for s in frame_specs() if s.name in ('odom_frame', 'base_frame', 'frame_prefix')]
SPECS += [s for s in encoder_specs() if s.name == 'ticks_per_rev'] + [pid_rate_spec()]
SPECS += [
    ParamSpec('max_linear_speed', _default('max_linear_speed'), 'Speed limit', 'm/s',
              min_value=0.0, max_value=5.0, exclusive_min=True),
    ParamSpec('max_angular_speed', _default('max_angular_speed'), 'Yaw rate limit', 'rad/s',
              min_value=0.0, max_value=20.0, exclusive_min=True),
    ParamSpec('max_linear_accel', _default('max_linear_accel'),
              'Acceleration and deceleration limit', 'm/s^2',
              min_value=0.0, max_value=20.0, exclusive_min=True),
    ParamSpec('max_angular_accel', _default('max_angular_accel'), 'Yaw acceleration limit',
              'rad/s^2', min_value=0.0, max_value=100.0, exclusive_min=True),
    ParamSpec('lookahead_max', _default('lookahead_max'),
              'Look-ahead distance S_max along the path', 'm',
              min_value=0.0, max_value=10.0, exclusive_min=True),
    ParamSpec('lookahead_gain', _default('lookahead_gain'),
              'rho of S = S_max / (1 + rho |A|): shrinks the look-ahead on sharp curves', 'm',
              min_value=0.0, max_value=100.0),
    ParamSpec('xy_goal_tolerance', _default('xy_goal_tolerance'),
              'Distance to the goal that counts as reached', 'm',
              min_value=0.0, max_value=10.0, exclusive_min=True),
    ParamSpec('yaw_goal_tolerance', _default('yaw_goal_tolerance'),
              'Heading error that counts as reached', 'rad',
              min_value=0.0, max_value=math.pi, exclusive_min=True),
    ParamSpec('control_rate', 1.0 / _DEFAULTS.nominal_dt_s,
              'Rate of wheel_commands while a goal is active', 'Hz',
              min_value=1.0, max_value=200.0),
    ParamSpec('odom_timeout', 0.5, 'Odometry older than this stops the wheels', 's',
              min_value=0.0, max_value=10.0, exclusive_min=True),
    ParamSpec('allow_reverse', _default('allow_reverse'),
              'Drive goal paths backwards when that needs less turning'),
    ParamSpec('publish_cmd_vel', False,
              'Also publish the command on cmd_vel (Twist, or TwistStamped: cmd_vel_stamped)'),
    cmd_vel_stamped_spec(),
    ParamSpec('navigate_to_pose_action', 'navigate_to_pose',
              'Name of the nav2_msgs/action/NavigateToPose server (relative, as '
              "bt_navigator's); empty: no action server"),
    ParamSpec('follow_path_action', 'follow_path',
              'Name of the nav2_msgs/action/FollowPath server (relative, as '
              "controller_server's, so bt_navigator's FollowPath node drives this "
              'controller); empty: no action server'),
    ParamSpec('estop_reaction', 'abort',
              "What an emergency stop does to the goal: abort it ('emergency stop'), or "
              'pause it until ~/resume (never by itself)', choices=['abort', 'pause']),
    ParamSpec('estop_state_topic', 'motor_bridge/estop_state',
              "motor_bridge's latched emergency-stop state (std_msgs/Bool)",
              check=lambda v: None if v else 'must not be empty'),
    ParamSpec('law', _default('law'), 'Steering law (pure_pursuit: the baseline)',
              choices=sorted(LAWS)),
    board_min_counts_spec(),
    ParamSpec('min_linear_speed', 0.0,
              'Speed floor toward a goal not reached yet; 0: board_min_counts on both '
              'wheels (a smaller value exits 2)', 'm/s',
              min_value=0.0, max_value=1.0),
    ParamSpec('min_angular_speed', 0.0,
              'Yaw-rate floor of turns in place; 0: board_min_counts on the wheels, one '
              'each way (a smaller value exits 2)', 'rad/s',
              min_value=0.0, max_value=5.0),
    ParamSpec('wheel_lag', _default('wheel_lag'),
              "How far the wheels lag a decelerating command (the board's PID): braking "
              'plans as if the robot were |measured speed| x wheel_lag further on', 's',
              min_value=0.0, max_value=10.0),
    ParamSpec('standstill_linear_speed', _default('standstill_linear_speed'),
              'Odometry speed below which the robot counts as standing still', 'm/s',
              min_value=0.0, max_value=1.0, exclusive_min=True),
    ParamSpec('standstill_angular_speed', _default('standstill_angular_speed'),
              'Odometry yaw rate below which the robot counts as standing still', 'rad/s',
              min_value=0.0, max_value=5.0, exclusive_min=True),
    ParamSpec('standstill_dwell', _default('standstill_dwell'),
              'SUCCEEDED when standing still this long inside the tolerances', 's',
              min_value=0.0, max_value=10.0),
]
