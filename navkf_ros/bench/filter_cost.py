"""
CPU cost of each estimator: microseconds per cycle (one encoder + one gyro update).

The inputs are precomputed (a robot driving at 0.3 m/s while weaving, encoders at 50 Hz
as integer counts, a gyro angle at the same rate), so only the estimator is timed, with
``time.perf_counter`` around each cycle after a warm-up. Printed: median and 99th
percentile per estimator, and the issue's target (``ekf`` at most 50 us median).
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Dict, List, Sequence, Tuple

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.kinematics import inverse_kinematics, ticks_to_angle

TARGET_EKF_MEDIAN_US = 50.0
_WARMUP = 200


def make_inputs(cycles: int, config: EstimatorConfig = EstimatorConfig()
                ) -> List[Tuple[float, float, float, float]]:
    """``(t_s, left_rad, right_rad, yaw_rad)`` per cycle: a weaving 0.3 m/s drive."""
    dt = 0.02
    r = config.wheel_radius_m
    sep = config.wheel_separation_m
    tick = config.tick_rad
    left = right = yaw = 0.0
    out = []
    for k in range(cycles):
        t = k * dt
        v = 0.3
        w = 0.6 * math.sin(0.5 * t)
        wl, wr = inverse_kinematics(v, w, r, sep)
        left += wl * dt
        right += wr * dt
        yaw += w * dt
        # Integer counts, as the motor board reports them.
        out.append((t, ticks_to_angle(math.floor(left / tick), config.ticks_per_rev),
                    ticks_to_angle(math.floor(right / tick), config.ticks_per_rev),
                    round(yaw / config.gyro_angle_lsb_rad) * config.gyro_angle_lsb_rad))
    return out


def time_estimator(mode: str, inputs: Sequence[Tuple[float, float, float, float]],
                   config: EstimatorConfig = EstimatorConfig()) -> List[float]:
    """Return the per-cycle times [us] of ``mode`` over ``inputs`` (warm-up excluded)."""
    est = make_estimator(mode, config)
    clock = time.perf_counter
    times = []
    rate = config.gyro_input == 'rate'
    prev_yaw = inputs[0][3]
    for i, (t, left, right, yaw) in enumerate(inputs):
        gyro_t = t - 0.005   # the gyro sample lands a little before the encoder's
        if rate:
            value = (yaw - prev_yaw) / 0.02
            prev_yaw = yaw
            start = clock()
            est.update_gyro(gyro_t, yaw_rate_rad_s=value)
            est.update_wheels(t, left, right)
            stop = clock()
        else:
            start = clock()
            est.update_gyro(gyro_t, yaw_rad=yaw)
            est.update_wheels(t, left, right)
            stop = clock()
        if i >= _WARMUP:
            times.append((stop - start) * 1e6)
    return times


def percentile(sorted_values: Sequence[float], q: float) -> float:
    """Return the ``q`` quantile (0..1) of already sorted values (nearest rank)."""
    if not sorted_values:
        return math.nan
    index = min(len(sorted_values) - 1, max(0, int(math.ceil(q * len(sorted_values))) - 1))
    return sorted_values[index]


def measure(cycles: int, modes: Sequence[str] = tuple(ESTIMATORS),
            gyro_input: str = 'angle') -> Dict[str, Tuple[float, float]]:
    """Return ``{mode: (median_us, p99_us)}``."""
    config = EstimatorConfig(gyro_input=gyro_input)
    inputs = make_inputs(cycles + _WARMUP, config)
    out = {}
    for mode in modes:
        times = sorted(time_estimator(mode, inputs, config))
        out[mode] = (percentile(times, 0.5), percentile(times, 0.99))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the filter_cost options."""
    parser.add_argument('--cycles', type=int, default=20000,
                        help='timed cycles per estimator (default 20000)')
    parser.add_argument('--gyro-input', choices=('angle', 'rate'), default='angle',
                        help="gyro output fed to the estimators (default 'angle')")


def run(args: argparse.Namespace) -> int:
    """Measure and print the table; 0 on success (the target is reported)."""
    if args.cycles < 1:
        print('filter_cost: --cycles must be >= 1')
        return 2
    results = measure(args.cycles, gyro_input=args.gyro_input)
    print(f'filter_cost: {args.cycles} cycles per estimator (one encoder update + one '
          f'gyro update), gyro_input={args.gyro_input}')
    print()
    print('| estimator | median [us] | p99 [us] |')
    print('|---|---|---|')
    for mode, (median, p99) in results.items():
        print(f'| {mode} | {median:.1f} | {p99:.1f} |')
    print()
    ekf = results['ekf'][0]
    mark = 'x' if ekf <= TARGET_EKF_MEDIAN_US else ' '
    print(f'- [{mark}] ekf median <= {TARGET_EKF_MEDIAN_US:.0f} us: {ekf:.1f} us')
    return 0
