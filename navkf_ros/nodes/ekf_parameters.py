"""
``ekf_node``'s parameters: one table from which the declarations and the config are built.

:data:`CONFIG_TABLE` lists every parameter that sets an :class:`EstimatorConfig` field:
its name, the field, the unit, the range and the description; the default is the field's
default. :data:`SPECS` (what the node declares) and :func:`estimator_config` (the
parameter values to the config) are both built from it, so a parameter and its field
cannot drift apart. Ranges read ``[lo, hi]`` (``(`` excludes ``lo``), ``{a, b}`` lists
the choices, ``-`` is none; rows marked ``(shared)`` are declared alike by every node that
reads them (:mod:`navkf_ros.nodes.shared_parameters`).
"""

from __future__ import annotations

import re
from typing import Any, Dict, List, Mapping, NamedTuple

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS
from navkf_ros.nodes.parameters import ParamSpec
from navkf_ros.nodes.shared_parameters import (
    encoder_specs, frame_specs, geometry_specs, wheel_radius_multiplier_specs)

CONFIG_TABLE = """
parameter                 EstimatorConfig field            unit           range
wheel_radius              wheel_radius_m                   (shared)
wheel_separation          wheel_separation_m               (shared)
left_wheel_radius_multiplier  left_wheel_radius_multiplier (shared)
right_wheel_radius_multiplier right_wheel_radius_multiplier (shared)
ticks_per_rev             ticks_per_rev                    (shared)
wheel_speed_limit         wheel_speed_limit_rad_s          (shared)
gyro_input                gyro_input                       -              {auto, angle, rate}
    Gyro output used: 'angle' = device yaw from imu/data, 'rate' = angular_velocity.z from
    imu/data_raw, 'auto' = imu/data if it has a publisher (else imu/data_raw), its
    orientation when the message has one, else its rate
gyro_timeout              gyro_timeout_s                   s              (0, 10]
    Gyro silent this long (stamp time): fall back to the encoders heading
slip_variance             slip_variance_m2_per_m           m^2/m          [0, 1]
    Wheel slip variance per metre rolled
radius_scale_std          radius_scale_std                 -              [0, 0.5]
    Uncertainty of the mean wheel radius (relative)
wheel_diameter_ratio_std  wheel_diameter_ratio_std         -              [0, 0.5]
    Prior uncertainty of the right/left wheel diameter ratio (UMBmark E_d - 1)
wheelbase_scale_std       wheelbase_scale_std              -              [0, 0.5]
    Prior uncertainty of the wheelbase over the wheel radius (0.02 uncalibrated; 0.0005
    after a 10-turn spin test, see doc/estimators.md "Calibration")
gyro_noise_density        gyro_arw_rad_per_sqrt_s          rad/sqrt(s)    [0, 1]
    Gyro angle random walk (rate noise x sqrt(sample period))
gyro_bias_std             gyro_bias_std_rad_s              rad/s          [0, 1]
    Prior uncertainty of the gyro bias
gyro_bias_walk            gyro_bias_walk_rad_s_per_sqrt_s  rad/s/sqrt(s)  [0, 1]
    Random walk of the gyro bias
gyro_scale_std            gyro_scale_std                   -              [0, 0.5]
    Prior uncertainty of the gyro scale factor
zupt_hold                 zupt_hold_s                      s              [0, 60]
    Wheels still this long: zero-velocity update
compare_window            ekf_window_s                     s              (0, 10]
    EKF compares encoder and gyro heading change over windows this long
compare_window_max        ekf_max_window_s                 s              (0, 60]
    A comparison window due in a turn in place or a stop stays open until it ends, at most
    this long (>= compare_window)
gate_chi2                 gate_chi2                        -              (0, 1e6]
    Mahalanobis gate of the EKF updates (chi-square, 1 dof; 10.83 = 0.1 %)
gyrodometry_threshold     gyrodometry_threshold_rad_s      rad/s          [0, 100]
    Gyrodometry: use the gyro when the two yaw rates differ by more
kf_max_accel              kf_max_accel_m_s2                m/s^2          [0, 100]
    Paper KF: a_max of the process noise G
kf_max_yaw_rate           kf_max_yaw_rate_rad_s            rad/s          [0, 100]
    Paper KF: W_max of the process noise G
kf_heading_noise          kf_heading_noise_rad             rad            (0, 10]
    Paper KF: std of the encoder-minus-gyro heading measurement
turn_slip_std             ekf_turn_slip_std                -              [0, 1]
    EKF: what slip can do to the encoders reading of a turn (fraction of the turn; 0.0005
    after a spin test)
wheelbase_walk            ekf_wheelbase_walk_per_sqrt_rad  1/sqrt(rad)    [0, 1]
    EKF: random walk of the effective wheelbase per radian turned (skid-steer; 0 after a
    spin test)
max_jump                  ekf_max_jump_m                   m              (0, 10]
    EKF: largest position correction applied at once; the rest follows step by step
"""

_RANGE = re.compile(r'^([\[(])\s*([^,\s]+)\s*,\s*([^\]\s]+)\s*\]$')
_CHOICES = re.compile(r'^\{(.*)\}$')


class ConfigParameter(NamedTuple):
    """A row of :data:`CONFIG_TABLE`: the declared parameter and the field it sets."""

    field: str
    spec: ParamSpec


def parse_config_table(text: str) -> List[ConfigParameter]:
    """
    Parse a table in the format of :data:`CONFIG_TABLE` (see the module docstring).

    Raises
    ------
    ValueError
        A malformed row, an unknown field or shared parameter, a row without description.

    """
    defaults = EstimatorConfig()
    shared = {spec.name: spec for spec in
              geometry_specs() + wheel_radius_multiplier_specs() + encoder_specs()}
    rows: List[Dict[str, Any]] = []
    for line in text.strip().splitlines()[1:]:
        if line.startswith(' '):
            if not rows or 'shared' in rows[-1]:
                raise ValueError(f'description without a row: {line.strip()!r}')
            rows[-1]['description'].append(line.strip())
            continue
        cells = line.split(None, 3)
        if not hasattr(defaults, cells[1] if len(cells) > 1 else ''):
            raise ValueError(f'row of no EstimatorConfig field: {line!r}')
        if len(cells) == 3 and cells[2] == '(shared)' and cells[0] in shared:
            rows.append({'name': cells[0], 'field': cells[1], 'shared': shared[cells[0]]})
        elif len(cells) == 4:
            rows.append({'name': cells[0], 'field': cells[1], 'unit': cells[2],
                         'range': cells[3], 'description': []})
        else:
            raise ValueError(f'malformed or unknown row: {line!r}')
    return [ConfigParameter(row['field'], row.get('shared') or _spec(row, defaults))
            for row in rows]


def _spec(row: Dict[str, Any], defaults: EstimatorConfig) -> ParamSpec:
    if not row['description']:
        raise ValueError(f"row {row['name']!r} has no description")
    limits: Dict[str, Any] = {}
    bounds = _RANGE.match(row['range'])
    choices = _CHOICES.match(row['range'])
    if bounds:
        limits = {'min_value': float(bounds.group(2)), 'max_value': float(bounds.group(3)),
                  'exclusive_min': bounds.group(1) == '('}
    elif choices:
        limits = {'choices': [c.strip() for c in choices.group(1).split(',')]}
    elif row['range'] != '-':
        raise ValueError(f"row {row['name']!r}: range {row['range']!r} is not understood")
    return ParamSpec(row['name'], getattr(defaults, row['field']), ' '.join(row['description']),
                     '' if row['unit'] == '-' else row['unit'], **limits)


#: The parsed :data:`CONFIG_TABLE`.
CONFIG_PARAMETERS: List[ConfigParameter] = parse_config_table(CONFIG_TABLE)

#: Every parameter of the node: the frames, the node's own, and the estimator table.
SPECS: List[ParamSpec] = frame_specs() + [
    ParamSpec('mode', 'ekf', 'Estimator published on odom', choices=list(ESTIMATORS)),
    ParamSpec('publish_tf', True, 'Broadcast odom_frame -> base_frame on /tf (needs tf2_msgs)'),
    ParamSpec('publish_comparison', False,
              'Also publish every other estimator on odom/<mode> from the same inputs'),
    ParamSpec('publish_on_gyro', True,
              'Also publish odom at every gyro sample (pose extrapolated from the last '
              'wheel reading to the sample time), not only at every wheel reading'),
    ParamSpec('publish_rate', 50.0,
              'Most odom (and TF) messages a second: the first input of each 1/rate slot '
              '(stamp time) is published, the others only fused; 0: at every input. The '
              "default is 2.5 x the controller's 20 Hz control_rate, so each control step "
              'has odometry at most 20 ms old', 'Hz', min_value=0.0, max_value=1000.0),
    ParamSpec('publish_timing', False,
              'Debug: publish ~/timing (std_msgs/Int64MultiArray) for every imu message '
              'fused: its stamp, published by the driver and received (DDS times; 0 on the '
              'events executor, which gives no message info), callback entered, odom '
              'published (0: none), ns of the system clock; for navkf_bench latency'),
    ParamSpec('time_jump_threshold', 1.0,
              'A stamp this much older than the previous one resets the estimators', 's',
              min_value=0.0, max_value=3600.0, exclusive_min=True),
    ParamSpec('diagnostics_period', 1.0, 'Period of the /diagnostics status', 's',
              min_value=0.0, max_value=60.0, exclusive_min=True),
] + [row.spec for row in CONFIG_PARAMETERS]


def estimator_config(params: Mapping[str, Any]) -> EstimatorConfig:
    """
    Build the estimators' configuration from the node's parameter values.

    Raises
    ------
    ValueError
        A combination of values the configuration rejects; the text names the
        parameters, not the fields.

    """
    try:
        return EstimatorConfig(
            **{row.field: params[row.spec.name] for row in CONFIG_PARAMETERS})
    except ValueError as exc:
        text = str(exc)
        for row in CONFIG_PARAMETERS:
            text = re.sub(rf'\b{row.field}\b', row.spec.name, text)
        raise ValueError(text) from None
