"""
``navkf_replay``: the paper's Table 3 for a recorded run, from anyone's robot.

::

    navkf_replay BAG [--params FILE] [--truth X Y YAW_DEG] [--plot FILE.png]
                 [--json FILE [--json-tracks]] [--joint-states TOPIC] [--imu TOPIC]
                 [-r FROM:=TO ...] [--reference FILE.csv|TOPIC [--align-s S|all]]
                 [--tracks FILE.csv]

Reads a rosbag2 (MCAP or sqlite3) or a ROS 1 bag (:mod:`navkf_ros.tools.bag_io`), runs
every estimator over its ``joint_states`` and IMU in stamp order as fast as the CPU
allows (:mod:`navkf_ros.tools.replay_run`), with the robot's parameters from the params
file (ekf_node's section and ``/**``), and prints each estimator's final pose, its error
against the measured end pose (``--truth``, else ``ground_truth/odom``), its path length,
the live estimate ekf_node recorded on ``odom`` / ``odom/<mode>`` (a foreign ``odom`` is
named and left out), and the replay speed.

Another robot's bag: ``--joint-states`` / ``--imu`` (or ``-r /imu:=imu/data``) name its
topics; without a name the bag's only JointState / Imu topic is taken. Joint names the
params file does not give are found from the bag (``/robot_description``'s continuous
wheel joints, or the message's names), and so are ``wheel_radius`` and
``wheel_separation`` (the URDF's wheel cylinders and joint origins); a note says what was
taken from where. ``--reference`` scores every estimator against a position track
(:mod:`navkf_ros.core.track_score`); ``--tracks`` writes every track as CSV.

Exit codes: 0 done, 2 bad arguments or params file, a topic named that the bag does not
have, or a choice the bag leaves open (the candidates listed), 3 a bag that cannot be
replayed, 4 replayed, but a stream was unusable (every sample of it rejected: a warning
line says which).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS
from navkf_ros.core.estimators.ekf import LEARNED_STATS
from navkf_ros.core.kinematics import angle_diff, Pose2D
from navkf_ros.core.params_file import read_parameters
from navkf_ros.core.track_score import loop_closure, read_reference_csv
from navkf_ros.tools.bag_io import BagError, BagTopicError, read_run, RecordedRun
from navkf_ros.tools.replay_run import (
    order_streams, own_odometry, replay, ReplayResult, score_reference, write_tracks_csv)

TITLES = {'encoder': 'encoder', 'gyro': 'encoder + gyro', 'gyrodometry': 'gyrodometry',
          'kf': 'paper KF', 'ekf': 'EKF'}
EXIT_BAD_ARGUMENT = 2
EXIT_BAD_BAG = 3
EXIT_STREAM_UNUSABLE = 4
#: What ``-r FROM:=TO`` may map a bag's topic to.
REMAP_ROLES = ('joint_states', 'imu/data', 'imu/data_raw')
#: Reference CSV stamps below this [s] are seconds from the first wheel stamp.
RELATIVE_STAMPS_BELOW_S = 1e8


def ekf_parameters(path: Optional[str], fill: Optional[Dict[str, Any]] = None
                   ) -> Tuple[EstimatorConfig, Dict[str, Any]]:
    """
    Read ekf_node's parameters from a ROS params file, as the node would take them.

    The sections that apply to ``ekf_node`` in any namespace
    (:mod:`navkf_ros.core.params_file`'s rule: ``/**``, ``/**/ekf_node``, ``ekf_node``,
    ``/<ns>/ekf_node``, in the file's order) are applied over the node's defaults and
    validated with its parameter specs; ``fill`` gives values for parameters the file
    does not set (found in the bag). Returns the estimators' configuration and every
    parameter value. Raises ValueError naming the problem.
    """
    # The node's own parameter table: one source of truth (it needs rclpy's messages).
    from navkf_ros.nodes.ekf_parameters import estimator_config, SPECS
    from navkf_ros.nodes.parameters import validate_value

    given = given_parameters(path)
    fill = fill or {}
    values: Dict[str, Any] = {}
    for spec in SPECS:
        values[spec.name] = validate_value(
            spec, given.get(spec.name, fill.get(spec.name, spec.default)))
    return estimator_config(values), values


def given_parameters(path: Optional[str]) -> Dict[str, Any]:
    """Return the ekf_node parameters a params file sets (empty without a file)."""
    return read_parameters([path], 'ekf_node', namespace=None) if path else {}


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
    parser.add_argument('--json-tracks', action='store_true',
                        help="put every estimator's track in the --json file too")
    parser.add_argument('--joint-states', metavar='TOPIC',
                        help="the wheels' sensor_msgs/JointState topic (default: "
                             "joint_states, else the bag's only JointState topic)")
    parser.add_argument('--imu', metavar='TOPIC',
                        help='the sensor_msgs/Imu topic (default: imu/data, imu/data_raw, '
                             "else the bag's only Imu topic)")
    parser.add_argument('-r', '--remap', action='append', default=[], metavar='FROM:=TO',
                        help="ROS remap syntax: the bag's topic FROM plays TO, one of "
                             + ', '.join(REMAP_ROLES) + ' (e.g. -r /imu:=imu/data)')
    parser.add_argument('--reference', metavar='FILE.csv|TOPIC',
                        help='a position reference: CSV t,x,y[,yaw] or a bag topic '
                             '(Odometry, PoseStamped, PoseWithCovarianceStamped, '
                             'PointStamped, NavSatFix); every estimator is scored on it')
    parser.add_argument('--align-s', default='20', metavar='S|all',
                        help='align the tracks to the reference over the first S seconds '
                             'of motion (default 20), or the whole run (all)')
    parser.add_argument('--tracks', metavar='FILE.csv',
                        help="write every estimator's track at the wheel stamps as CSV")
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
    lines += format_scores(result)
    lines.append('')
    lines.append(f'replay speed: {len(result.estimates)} estimators over '
                 f'{result.duration_s:.1f} s of stamps ({result.wheel_updates} wheel, '
                 f'{result.gyro_updates} gyro samples) in {result.estimator_wall_s:.3f} s: '
                 f'{result.speed_x:.0f}x real time')
    if result.notes:
        lines.append('notes:')
        lines += [f'- {n}' for n in result.notes]
    return '\n'.join(lines)


def format_scores(result: ReplayResult) -> List[str]:
    """Return the table of the estimators against the reference track (empty without)."""
    if not result.scores:
        return []
    window = next(iter(result.scores.values())).window
    pairs = next(iter(result.scores.values())).pairs
    lines = ['', f'against the reference {result.reference_source} ({len(result.reference)} '
             f'points, {pairs} within the run; its own loop closure '
             f'{100.0 * loop_closure(result.reference):.1f} cm), aligned over the {window}:',
             '', '| estimator | RMS [cm] | final [cm] | max [cm] | loop closure [cm] |',
             '|---|---|---|---|---|']
    for name, sc in result.scores.items():
        lines.append(f'| {TITLES.get(name, name)} | {100.0 * sc.rms_m:.1f} | '
                     f'{100.0 * sc.final_m:.1f} | {100.0 * sc.max_m:.1f} | '
                     f'{100.0 * sc.loop_closure_m:.1f} |')
    return lines


def _figure(value: Any) -> str:
    """Return a stats value for the table (floats to 4 significant digits)."""
    return f'{value:.4g}' if isinstance(value, float) else str(value)


def as_json(result: ReplayResult, bag: str, read_s: float, tracks: bool = False
            ) -> Dict[str, Any]:
    """
    Return the figures of a replay as a JSON-ready dict (``estimators.<name>....``).

    With a reference, ``reference`` and each estimator's ``reference`` hold the scores;
    with ``tracks``, each estimator's ``track`` is its ``[t, x, y, yaw]`` rows.
    """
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
        sc = result.scores.get(name)
        if sc is not None:
            out['estimators'][name]['reference'] = {
                'rms_m': sc.rms_m, 'final_m': sc.final_m, 'max_m': sc.max_m,
                'loop_closure_m': sc.loop_closure_m, 'pairs': sc.pairs,
                'aligned_pairs': sc.aligned_pairs, 'window': sc.window,
                'alignment': dataclasses.asdict(sc.alignment)}
        if tracks:
            out['estimators'][name]['track'] = [list(p) for p in e.track]
    if result.reference:
        out['reference'] = {'source': result.reference_source,
                            'points': len(result.reference),
                            'loop_closure_m': loop_closure(result.reference)}
    out['unusable'] = result.unusable()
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
    primary = result.scores.get('ekf') or next(iter(result.scores.values()), None)
    if primary is not None:
        a = primary.alignment   # the reference drawn in the start frame, as the ekf aligns
        c, s_ = math.cos(a.theta_rad), math.sin(a.theta_rad)
        ref = [(c * (x - a.tx_m) + s_ * (y - a.ty_m), -s_ * (x - a.tx_m) + c * (y - a.ty_m))
               for _, x, y in result.reference]
        ax.plot([p[0] for p in ref], [p[1] for p in ref], 'k.', ms=3,
                label=f'reference {result.reference_source}')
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


def _topics(args: argparse.Namespace) -> Tuple[Optional[str], Optional[str], bool]:
    """Return the wheel topic, the IMU topic and whether it is a rate topic (-r, options)."""
    wheels, imu, raw = args.joint_states, args.imu, False
    for rule in args.remap:
        src, sep, dst = rule.partition(':=')
        dst = dst.strip().lstrip('/')
        if not sep or not src.strip() or dst not in REMAP_ROLES:
            raise ValueError(f'-r {rule}: expected FROM:=TO with TO one of '
                             f'{", ".join(REMAP_ROLES)}')
        if dst == 'joint_states':
            if wheels and wheels != src:
                raise ValueError(f'-r {rule}: the wheel topic is already {wheels}')
            wheels = src.strip()
        else:
            if imu and imu != src:
                raise ValueError(f'-r {rule}: the IMU topic is already {imu}')
            imu, raw = src.strip(), dst == 'imu/data_raw'
    return wheels, imu, raw


def _geometry_from_urdf(run: RecordedRun, given: Dict[str, Any]) -> Dict[str, Any]:
    """Return the wheel radius and separation the URDF gives and the params do not."""
    fill: Dict[str, Any] = {}
    urdf = run.urdf
    if urdf is None:
        return fill
    for name, value in (('wheel_radius', urdf.radius_m),
                        ('wheel_separation', urdf.separation_m)):
        if name in given:
            if value is not None and abs(value - given[name]) > 1e-4:
                run.notes.append(f"{name} {given[name]} m from --params (the bag's "
                                 f'/robot_description says {value:.4f} m)')
        elif value is not None:
            fill[name] = value
            run.notes.append(f"{name} {value:.4f} m taken from the bag's /robot_description "
                             '(not in --params)')
    if urdf.problems and not fill:
        run.notes.append('/robot_description: ' + '; '.join(urdf.problems))
    return fill


def _reference(args: argparse.Namespace, run: RecordedRun
               ) -> Tuple[List[Tuple[float, float, float]], str]:
    """Return the reference track and its name (a CSV file, or the bag's topic)."""
    if run.reference_topic:
        return run.reference, run.reference_topic
    with open(args.reference) as fh:
        track = read_reference_csv(fh.read())
    t0 = min(w.t_s for w in run.wheels)
    if track[-1][0] < RELATIVE_STAMPS_BELOW_S <= t0:
        run.notes.append(f'{args.reference}: stamps below {RELATIVE_STAMPS_BELOW_S:g} s taken '
                         'as seconds from the first joint_states stamp')
        track = [(t + t0, x, y) for t, x, y in track]
    return track, os.path.basename(args.reference)


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``navkf_replay`` (console script); return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        align_s = None if args.align_s == 'all' else float(args.align_s)
        if align_s is not None and not (math.isfinite(align_s) and align_s > 0):
            raise ValueError(f'--align-s must be > 0 or all, got {args.align_s}')
        wheel_topic, imu_topic, imu_raw = _topics(args)
        given = given_parameters(args.params)
        config, params = ekf_parameters(args.params)
    except ValueError as exc:
        print(f'navkf_replay: {exc}', file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    reference_file = args.reference and os.path.isfile(args.reference)
    started = time.perf_counter()
    try:
        run = read_run(args.bag, params['left_wheel_joint'], params['right_wheel_joint'],
                       params['gyro_input'], wheel_topic=wheel_topic, imu_topic=imu_topic,
                       find_joints=not ({'left_wheel_joint', 'right_wheel_joint'} & set(given)),
                       reference_topic=args.reference if args.reference
                       and not reference_file else None)
        fill = _geometry_from_urdf(run, given)
        if fill:
            config, params = ekf_parameters(args.params, fill)
        if run.gyro_topic and (run.gyro_topic.endswith('data_raw') or imu_raw) \
                and params['gyro_input'] == 'angle':
            config = dataclasses.replace(config, gyro_input='rate')
        streams = order_streams(run, params['time_jump_threshold'])
        foreign = own_odometry(run, params['odom_frame'], params['base_frame'])
        if foreign:
            streams.odometry = {}
            run.notes.append(foreign)
        reference = _reference(args, run) if args.reference else None
    except BagTopicError as exc:
        print(f'navkf_replay: {exc}', file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    except (BagError, ValueError, OSError) as exc:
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
    warnings = result.unusable()
    if reference is not None:
        track, source = reference
        if run.reference_rejected and not track:
            warnings.append(f'every reference message on {source} '
                            f'({run.reference_rejected}) gave no position: the reference '
                            'was unusable')
        else:
            if run.reference_rejected:
                result.notes.append(f'{source}: {run.reference_rejected} message(s) without '
                                    'a position (no fix, NaN): skipped')
            try:
                score_reference(result, track, source, align_s)
            except ValueError as exc:
                warnings.append(f'the reference {source} was unusable: {exc}')
    print(format_table(result, args.bag))
    print(f'bag read and decoded in {read_s:.3f} s')
    if args.json:
        with open(args.json, 'w') as fh:
            json.dump(as_json(result, args.bag, read_s, args.json_tracks), fh, indent=2)
        print(f'figures written to {args.json}')
    if args.tracks:
        write_tracks_csv(result, args.tracks)
        print(f'tracks written to {args.tracks}')
    if args.plot:
        plot_tracks(result, args.plot, f'navkf_replay {args.bag}')
        print(f'plot written to {args.plot}')
    for w in warnings:
        print(f'navkf_replay: warning: {w}', file=sys.stderr)
    return EXIT_STREAM_UNUSABLE if warnings else 0


if __name__ == '__main__':
    sys.exit(main())
