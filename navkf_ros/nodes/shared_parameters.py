"""
The parameter declarations several nodes share, each declared once with one default.

Geometry (``/**``), wheel radius multipliers, encoder figures, frames and joints, the
board's PID rate and minimum counts, and the stamped command switch: each a
:class:`~navkf_ros.nodes.parameters.ParamSpec` factory the nodes put in their tables.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Sequence

from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.devices.motor_board import FIRMWARE_MIN_COUNTS
from navkf_ros.nodes.parameters import non_empty, ParamSpec

#: the one source of the encoder defaults shared by the nodes (see encoder_specs)
ENCODER_DEFAULTS = EstimatorConfig()


def geometry_specs() -> List[ParamSpec]:
    """Parameters every node that knows the robot's geometry reads, with one meaning."""
    return [
        ParamSpec('wheel_radius', 0.033, 'Nominal wheel radius', 'm',
                  min_value=0.0, max_value=2.0, exclusive_min=True),
        ParamSpec('wheel_separation', 0.16,
                  "Distance between the wheels' contact points", 'm',
                  min_value=0.0, max_value=5.0, exclusive_min=True),
    ]


def wheel_radius_multiplier_specs() -> List[ParamSpec]:
    """
    Each wheel's radius multiplier (diff_drive_controller's names), under ``/**``.

    Read by every node that turns wheel angles into distance or speeds into wheel
    speeds (ekf_node, motor_bridge, quadratic_controller), through
    :func:`navkf_ros.core.kinematics.wheel_radii`. ``navkf_setup umbmark`` writes them.
    """
    return [
        ParamSpec(f'{side}_wheel_radius_multiplier', 1.0,
                  f"The {side} wheel's rolling radius over wheel_radius (UMBmark: "
                  f"{'2 / (E_d + 1)' if side == 'left' else '2 E_d / (E_d + 1)'})",
                  min_value=0.0, max_value=2.0, exclusive_min=True)
        for side in ('left', 'right')
    ]


def encoder_specs() -> List[ParamSpec]:
    """Return the encoder parameters that motor_bridge, ekf_node and fake_hardware read."""
    return [
        ParamSpec('ticks_per_rev', ENCODER_DEFAULTS.ticks_per_rev,
                  'Encoder counts per wheel revolution (CPR x 4 x gear ratio); must match '
                  'the wheels and the firmware; may be fractional (253.3)', 'counts',
                  min_value=0.0, max_value=10_000_000.0, exclusive_min=True),
        ParamSpec('wheel_speed_limit', ENCODER_DEFAULTS.wheel_speed_limit_rad_s,
                  'An encoder reading implying a faster wheel is dropped as damaged '
                  '(must exceed max_wheel_speed)', 'rad/s', min_value=0.0,
                  max_value=10000.0, exclusive_min=True),
    ]


def pid_rate_spec() -> ParamSpec:
    """Return the motor board firmware's PID rate, read by motor_bridge and fake_hardware."""
    return ParamSpec('pid_rate', 30.0,
                     "The firmware's PID_RATE (30 for PID_RATE 30): m arguments are counts "
                     'per frame of 1000 // PID_RATE integer ms (33 ms for 30)', 'Hz',
                     min_value=0.0, max_value=1000.0, exclusive_min=True)


def board_min_counts_spec() -> ParamSpec:
    """``board_min_counts``: the one declaration motor_bridge and quadratic_controller share."""
    return ParamSpec('board_min_counts', FIRMWARE_MIN_COUNTS,
                     'Smallest wheel target the board starts a wheel with from rest (3 with '
                     "the firmware's default gains); the bridge raises a smaller target to it "
                     'when at least half of it, else sets it to 0; the controller keeps its '
                     'speed floors at or above it', 'counts/frame', min_value=1, max_value=1000)


def cmd_vel_stamped_spec() -> ParamSpec:
    """``cmd_vel_stamped``: the one declaration motor_bridge and quadratic_controller share."""
    return ParamSpec('cmd_vel_stamped', False,
                     "cmd_vel is geometry_msgs/TwistStamped (as Jazzy's diff_drive_controller "
                     'takes it) instead of Twist')


def frame_specs() -> List[ParamSpec]:
    """Frame and joint names shared by the nodes (REP 105)."""
    return [
        ParamSpec('left_wheel_joint', 'left_wheel_joint', 'Name of the left wheel joint',
                  check=non_empty),
        ParamSpec('right_wheel_joint', 'right_wheel_joint',
                  'Name of the right wheel joint', check=non_empty),
        ParamSpec('odom_frame', 'odom', 'Odometry frame id', check=non_empty),
        ParamSpec('base_frame', 'base_link', 'Robot base frame id', check=non_empty),
        frame_prefix_spec(),
    ]


#: ``frame_prefix``'s default: the node's namespace and a slash (nothing in the root)
NAMESPACE_PREFIX = '<namespace>/'


def frame_prefix_spec() -> ParamSpec:
    """``frame_prefix``: put before every frame id a node publishes (set it under ``/**``)."""
    return ParamSpec('frame_prefix', NAMESPACE_PREFIX,
                     'Put before the frame ids the node publishes and expects (odom_frame, '
                     "base_frame, gyro_driver's frame_id); '<namespace>' stands for the "
                     "node's namespace without slashes, so the default gives r1/odom in "
                     "/r1 and odom in the root namespace; '' for none")


def frame_prefix(value: str, namespace: str) -> str:
    """Return the prefix ``frame_prefix`` = ``value`` gives in ``namespace``."""
    ns = namespace.strip('/')
    if not ns:
        return value.replace(NAMESPACE_PREFIX, '').replace('<namespace>', '')
    return value.replace('<namespace>', ns)


def prefixed_frames(values: Mapping[str, Any], namespace: str,
                    names: Sequence[str] = ('odom_frame', 'base_frame')) -> Dict[str, Any]:
    """Return ``values`` with the frames ``names`` behind the ``frame_prefix`` of ``namespace``."""
    out = dict(values)
    prefix = frame_prefix(str(values.get('frame_prefix', NAMESPACE_PREFIX)), namespace)
    for name in names:
        out[name] = prefix + str(values[name])
    return out
