"""
``navkf_replay``: the paper's Table 3 for a recorded run.

::

    navkf_replay BAG [--params FILE] [--truth X Y YAW_DEG] [--plot FILE.png]
                 [--json FILE]

Reads a rosbag2 (MCAP or sqlite3) or a ROS 1 bag (:mod:`navkf_ros.tools.bag_io`), runs
every estimator over its ``joint_states`` and IMU in stamp order as fast as the CPU
allows (:mod:`navkf_ros.tools.replay_run`), with the robot's parameters from the params
file (ekf_node's section and ``/**``), and prints each estimator's final pose, its error
against the measured end pose (``--truth``, else ``ground_truth/odom``), its path length,
the live estimate the bag recorded on ``odom`` / ``odom/<mode>``, and the replay speed.
Exit codes: 0 done, 2 bad arguments or params file, 3 a bag that cannot be replayed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS
from navkf_ros.core.estimators.ekf import LEARNED_STATS
from navkf_ros.core.kinematics import angle_diff, Pose2D
from navkf_ros.core.params_file import read_parameters
from navkf_ros.tools.bag_io import BagError, read_run
from navkf_ros.tools.replay_run import order_streams, replay, ReplayResult

TITLES = {'encoder': 'encoder', 'gyro': 'encoder + gyro', 'gyrodometry': 'gyrodometry',
          'kf': 'paper KF', 'ekf': 'EKF'}
EXIT_BAD_ARGUMENT = 2
EXIT_BAD_BAG = 3


def ekf_parameters(path: Optional[str]) -> Tuple[EstimatorConfig, Dict[str, Any]]:
    """
    Read ekf_node's parameters from a ROS params file, as the node would take them.

    The sections that apply to ``ekf_node`` in any namespace
    (:mod:`navkf_ros.core.params_file`'s rule: ``/**``, ``/**/ekf_node``, ``ekf_node``,
    ``/<ns>/ekf_node``, in the file's order) are applied over the node's defaults and
    validated with its parameter specs. Returns the estimators'
    configuration and every parameter value. Raises ValueError naming the problem.
    """
    # The node's own parameter table: one source of truth (it needs rclpy's messages).
    from navkf_ros.nodes.ekf_parameters import estimator_config, SPECS
    from navkf_ros.nodes.parameters import validate_value

    given = read_parameters([path], 'ekf_node', namespace=None) if path else {}
    values: Dict[str, Any] = {}
    for spec in SPECS:
        values[spec.name] = validate_value(spec, given.get(spec.name, spec.default))
    return estimator_config(values), values


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of ``navkf_replay``."""
    parser = argparse.ArgumentParser(
        prog='navkf_replay',
        description='Run every estimator over a recorded run (rosbag2 MCAP/sqlite3 or '
                    "ROS 1 bag) and print the paper's Table 3 for it.")
    parser.add_argument('bag', help='bag directory (rosbag2) or .bag file (ROS 1)')
    parser.add_argument('--params', metavar='FILE',
                        help="ROS params file with ekf_node's parameters (default: the "
                             "node's defaults)")
    parser.add_argument('--truth', nargs=3, type=float, metavar=('X', 'Y', 'YAW_DEG'),
                        help='measured end pose in the frame the robot started in [m, m, '
                             'deg] (default: ground_truth/odom when the bag has it)')
    parser.add_argument('--plot', metavar='FILE.png', help="draw the tracks (paper's fig. 6)")
    parser.add_argument('--json', metavar='FILE', help='write the figures as JSON')
    return parser


def format_table(result: ReplayResult, bag: str) -> str:
    """Return the Table 3 printout of a replay."""
    lines = [f'Table 3 for {bag}: {result.duration_s:.1f} s, '
             + ', '.join(f'{k} {v:.1f} Hz' for k, v in result.rates_hz.items())]
    t = result.truth
    if t is None:
        lines.append('measured end pose: none (give --truth X Y YAW_DEG): no errors')
    else:
        lines.append(f'measured end pose ({result.truth_source}): x {t.x:.4f} m, '
                     f'y {t.y:.4f} m, yaw {math.degrees(t.yaw):.2f} deg')
    lines += ['', '| estimator | x [m] | y [m] | yaw [deg] | error [cm] | heading error '
              '[deg] | path [m] | live - replay |', '|---|---|---|---|---|---|---|---|']
    for name, e in result.estimates.items():
        err = '-' if e.error_m is None else f'{100.0 * e.error_m:.2f}'
        derr = '-' if e.error_deg is None else f'{e.error_deg:.2f}'
        live = '-'
        if e.live is not None and e.replayed is not None:
            _, x, y, yaw = e.replayed
            d_mm = 1000.0 * math.hypot(e.live.x_m - x, e.live.y_m - y)
            d_deg = abs(math.degrees(angle_diff(e.live.yaw_rad, yaw)))
            live = f'{d_mm:.1f} mm, {d_deg:.2f} deg'
        lines.append(f'| {TITLES.get(name, name)} | {e.x_m:.4f} | {e.y_m:.4f} | '
                     f'{math.degrees(e.yaw_rad):.2f} | {err} | {derr} | {e.path_m:.3f} | '
                     f'{live} |')
    ekf = result.estimates.get('ekf')
    if ekf is not None and ekf.stats:
        lines += ['', 'what the ekf learned: ' + ', '.join(
            f'{k} {_figure(ekf.stats[k])}' for k in LEARNED_STATS if k in ekf.stats)]
    lines.append('')
    lines.append(f'replay speed: {len(result.estimates)} estimators over '
                 f'{result.duration_s:.1f} s of stamps ({result.wheel_updates} wheel, '
                 f'{result.gyro_updates} gyro samples) in {result.estimator_wall_s:.3f} s: '
                 f'{result.speed_x:.0f}x real time')
    if result.notes:
        lines.append('notes:')
        lines += [f'- {n}' for n in result.notes]
    return '\n'.join(lines)


def _figure(value: Any) -> str:
    """Return a stats value for the table (floats to 4 significant digits)."""
    return f'{value:.4g}' if isinstance(value, float) else str(value)


def as_json(result: ReplayResult, bag: str, read_s: float) -> Dict[str, Any]:
    """Return the figures of a replay as a JSON-ready dict (``estimators.<name>....``)."""
    t = result.truth
    out: Dict[str, Any] = {
        'bag': bag, 'duration_s': result.duration_s, 'rates_hz': result.rates_hz,
        'truth': None if t is None else {'x': t.x, 'y': t.y, 'yaw': t.yaw,
                                         'source': result.truth_source},
        'estimators': {}, 'notes': result.notes,
        'speed': {'estimators_wall_s': result.estimator_wall_s, 'read_wall_s': read_s,
                  'real_time_factor': result.speed_x}}
    for name, e in result.estimates.items():
        out['estimators'][name] = {
            'x': e.x_m, 'y': e.y_m, 'yaw': e.yaw_rad, 'yaw_deg': math.degrees(e.yaw_rad),
            'error_m': e.error_m, 'error_deg': e.error_deg, 'path_m': e.path_m,
            'learned': {k: v for k, v in e.stats.items() if isinstance(v, (int, float))},
            'live': None if e.live is None or e.replayed is None else {
                't_s': e.live.t_s, 'x': e.live.x_m, 'y': e.live.y_m, 'yaw': e.live.yaw_rad,
                'replayed': {'x': e.replayed[1], 'y': e.replayed[2], 'yaw': e.replayed[3]}}}
    return out


def plot_tracks(result: ReplayResult, path: str, title: str) -> None:
    """Draw every estimator's track and the measured end pose (the paper's figure 6)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6))
    if result.truth_track:
        ax.plot([p[0] for p in result.truth_track], [p[1] for p in result.truth_track],
                'k-', lw=2, label='ground truth')
    for name, e in result.estimates.items():
        step = max(1, len(e.track) // 5000)
        pts = e.track[::step] + [e.track[-1]]
        ax.plot([p[1] for p in pts], [p[2] for p in pts], lw=1, label=TITLES.get(name, name))
    if result.truth is not None:
        t = result.truth
        ax.plot([t.x], [t.y], 'k*', ms=12, label='measured end')
        ax.arrow(t.x, t.y, 0.1 * math.cos(t.yaw), 0.1 * math.sin(t.yaw), color='k')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(title)
    xs = [p[1] for e in result.estimates.values() for p in e.track]
    ys = [p[2] for e in result.estimates.values() for p in e.track]
    if max(ys) - min(ys) > 0.1 * (max(xs) - min(xs)):
        ax.axis('equal')   # else (a straight run) the sideways errors would not show
    ax.grid(True)
    ax.legend(fontsize='small')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``navkf_replay`` (console script); return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        config, params = ekf_parameters(args.params)
    except ValueError as exc:
        print(f'navkf_replay: {exc}', file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    started = time.perf_counter()
    try:
        run = read_run(args.bag, params['left_wheel_joint'], params['right_wheel_joint'],
                       params['gyro_input'])
        if run.gyro_topic and run.gyro_topic.endswith('data_raw') \
                and params['gyro_input'] == 'angle':
            config = dataclasses.replace(config, gyro_input='rate')
        streams = order_streams(run, params['time_jump_threshold'])
    except (BagError, ValueError) as exc:
        print(f'navkf_replay: {exc}', file=sys.stderr)
        return EXIT_BAD_BAG
    read_s = time.perf_counter() - started
    streams.notes[:0] = run.notes
    truth = None
    if args.truth:
        x, y, yaw_deg = args.truth
        truth = Pose2D(x, y, math.radians(yaw_deg))
    result = replay(streams, config, truth, primary_mode=params['mode'],
                    modes=tuple(ESTIMATORS))
    print(format_table(result, args.bag))
    print(f'bag read and decoded in {read_s:.3f} s')
    if args.json:
        with open(args.json, 'w') as fh:
            json.dump(as_json(result, args.bag, read_s), fh, indent=2)
        print(f'figures written to {args.json}')
    if args.plot:
        plot_tracks(result, args.plot, f'navkf_replay {args.bag}')
        print(f'plot written to {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
