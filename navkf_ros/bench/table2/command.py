"""The ``navkf_bench table2`` command: its options and what it prints."""

from __future__ import annotations

import argparse
import math
import sys

from navkf_ros.bench.table2.monte_carlo import run_benchmark
from navkf_ros.bench.table2.report import check_targets, format_tables, plot_runs, summarise
from navkf_ros.bench.table2.runs import calibrate, SPIN_WHEELBASE_STD
from navkf_ros.sim.error_models import ErrorModel
from navkf_ros.sim.simulator import RobotGeometry


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the table2 options."""
    parser.add_argument('--runs', type=int, default=100,
                        help='Monte Carlo runs per scenario (default 100)')
    parser.add_argument('--seed', type=int, default=1, help='base seed (default 1)')
    parser.add_argument('--error-model', metavar='FILE.yaml', default=None,
                        help='error model YAML (sections odometry: and gyro:, keys = the '
                             'fields of OdometryErrorModel and GyroErrorModel); default: '
                             'the built-in defaults, as params/error_model_default.yaml')
    parser.add_argument('--calibration', choices=('spin', 'none'), default='spin',
                        help="'spin' (default): the robot's wheel separation comes from a "
                             'simulated 10-turn spin test first, and the filters are told '
                             'it is good to %g (see navkf_ros.core.calibration); '
                             "'none': the nominal wheel separation and its uncalibrated "
                             'prior' % SPIN_WHEELBASE_STD)
    parser.add_argument('--gyro-input', choices=('angle', 'rate'), default='angle',
                        help="gyro output the estimators use (default 'angle')")
    parser.add_argument('--workers', type=int, default=2,
                        help='worker processes (default 2)')
    parser.add_argument('--plot', metavar='FILE.png', default=None,
                        help='draw trajectories and position error vs distance of one run')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print the tables; 0 on success (targets are reported)."""
    if args.runs < 1:
        print('table2: --runs must be >= 1', file=sys.stderr)
        return 2
    try:
        model = ErrorModel.load(args.error_model) if args.error_model else ErrorModel()
    except (OSError, ValueError) as exc:
        print(f'table2: cannot use error model {args.error_model}: {exc}', file=sys.stderr)
        return 2
    try:
        config = model.estimator_config(gyro_input=args.gyro_input)
    except ValueError as exc:
        print(f'table2: bad estimator section in {args.error_model}: {exc}', file=sys.stderr)
        return 2
    separation_m = None
    spin = None
    if args.calibration == 'spin':
        config, spin = calibrate(model, config, args.seed)
        separation_m = spin.separation_m
    results = run_benchmark(args.runs, args.seed, model, config, max(1, args.workers),
                            progress=not args.no_progress, separation_m=separation_m)
    summary = summarise(results)
    print(f'error model: {args.error_model or "built-in defaults"}; '
          f'gyro_input={args.gyro_input}; runs={args.runs}; seed={args.seed}')
    print(f'  odometry: {model.odometry}')
    print(f'  gyro: {model.gyro}')
    print(f'  estimator overrides: {dict(model.estimator) or "none"}')
    if spin is None:
        print(f'  calibration: none (nominal wheel separation, wheelbase_scale_std='
              f'{config.wheelbase_scale_std:g})')
    else:
        nominal = RobotGeometry().wheel_separation_m
        print(f'  calibration: spin test, odometry turned '
              f'{math.degrees(spin.odometry_turn_rad):.2f} deg, floor mark read '
              f'{math.degrees(spin.measured_turn_rad):.2f} deg: '
              f'wheel_separation {nominal:.5f} -> {spin.separation_m:.5f} m '
              f'(the true one over the radius scale: '
              f'{nominal * model.odometry.e_b / model.odometry.radius_scale:.5f} m), '
              f'wheelbase_scale_std={config.wheelbase_scale_std:g}')
    print()
    print(format_tables(summary, args.runs))
    print('Targets (position error means):')
    for name, ok, detail in check_targets(summary):
        print(f'- [{"x" if ok else " "}] {name}: {detail}')
    if args.plot:
        plot_runs(args.plot, model, config, args.seed, separation_m)
        print(f'plot written to {args.plot}')
    return 0
