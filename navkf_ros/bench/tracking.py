"""
Closed-loop path tracking on the simulator: the quadratic curve against pure pursuit.

Each scenario runs the controller core (``PathTracker``, as the quadratic_controller node
uses it) in closed loop on the simulator core at the control rate, for both laws, with the
controller given the true pose ("truth") or the ``ekf`` estimate from simulated encoders
and gyro ("ekf"). Scenarios: the paper's two goals (10 m, 0, 0) and (10 m, 10 m, 45 deg);
an S-shaped waypoint path (one period of y = 1 m sin(pi x / 3 m)); a 4 m square; a start
0.5 m to the side of a straight 6 m path.

Columns: time to goal and the minimum time the limits allow for the reference path (turn
in place onto the path, drive its length with the speed/acceleration limits from rest to
rest, turn to the goal heading; curvature limits ignored, so a lower bound on curves);
final position/heading error in the pose the controller is given (and the true position
error); cross-track RMS / max of that pose against the reference path, sampled at the
control rate; overshoot (how far the robot passed the goal along its arrival direction);
peak linear / angular acceleration of the motors' output (true wheel speeds through the
nominal geometry, differenced over a control period).

Wheels: the board's firmware PID (default) or ideal (``--wheels``); also ``--turning-grid``.

An estimated pose starts the way it does on the robot, where ``ekf_node`` runs from
bring-up and the first goal comes later: the robot stands still for ``--stand`` seconds
(default :data:`STAND_S`) with the estimator fed before the goal is sent. Why that
matters: doc/benchmarks.md.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace
import math
from typing import Dict, List, Optional, Sequence, Tuple

from navkf_ros.bench.board_wheels import WHEEL_MODELS
from navkf_ros.bench.closed_loop import ClosedLoop, POSE_SOURCES, STAND_S
from navkf_ros.bench.turning_grid import format_grid, GRID_DISTANCES_M, run_grid
from navkf_ros.core.controller.path import ReferencePath
from navkf_ros.core.controller.tracker import PathTracker, TrackerConfig
from navkf_ros.core.estimators import make_estimator
from navkf_ros.core.kinematics import angle_diff, Pose2D

LAW_NAMES = ('quadratic_curve', 'pure_pursuit')
SETTLE_AFTER_S = 0.5   # simulated after SUCCEEDED before the final error is taken
PAPER_SCENARIOS = ('paper_1', 'paper_2')
TARGET_XY_M = 0.01
TARGET_YAW_RAD = math.radians(0.5)
TARGET_TIME_RATIO = 1.15
TARGET_OVERSHOOT_M = 0.01


@dataclass(frozen=True)
class Scenario:
    """A start pose and either a goal pose or a waypoint path (with the goal heading)."""

    name: str
    start: Pose2D
    goal: Optional[Pose2D] = None
    waypoints: Optional[Tuple[Tuple[float, float], ...]] = None
    goal_yaw_rad: Optional[float] = None
    description: str = ''


def scenarios(scale: float = 1.0) -> Dict[str, Scenario]:
    """Return the benchmark's scenarios, lengths multiplied by ``scale`` (1 = full size)."""
    k = scale
    sine = tuple((x * k, k * math.sin(math.pi * x / 3.0))
                 for x in (0.1 * i for i in range(61)))
    square = ((0.0, 0.0), (4 * k, 0.0), (4 * k, 4 * k), (0.0, 4 * k), (0.0, 0.0))
    return {
        'paper_1': Scenario('paper_1', Pose2D(0.0, 0.0, 0.0),
                            goal=Pose2D(10 * k, 0.0, 0.0),
                            description='paper run 1: (0,0,0) to (10 m, 0, 0)'),
        'paper_2': Scenario('paper_2', Pose2D(0.0, 0.0, 0.0),
                            goal=Pose2D(10 * k, 10 * k, math.radians(45.0)),
                            description='paper run 2: (0,0,0) to (10 m, 10 m, 45 deg)'),
        's_path': Scenario('s_path', Pose2D(0.0, 0.0, math.atan(math.pi / 3.0)),
                           waypoints=sine,
                           description='S: y = sin(pi x / 3), x in [0, 6] m, 0.1 m waypoints'),
        'square': Scenario('square', Pose2D(0.0, 0.0, 0.0), waypoints=square,
                           description='4 m square, counter-clockwise, corners only'),
        'offset': Scenario('offset', Pose2D(0.0, -0.5 * k, 0.0),
                           waypoints=((0.0, 0.0), (6 * k, 0.0)),
                           description='straight 6 m path, start 0.5 m to its right'),
    }


@dataclass
class RunResult:
    """Figures of one scenario / law / pose-source run."""

    scenario: str
    law: str
    pose_source: str
    status: str
    time_s: float
    t_min_s: float
    err_xy_m: float
    err_yaw_rad: float
    true_err_xy_m: float
    xte_rms_m: float
    xte_max_m: float
    overshoot_m: float
    peak_accel_m_s2: float
    peak_ang_accel_rad_s2: float
    path: ReferencePath = field(repr=False)
    true_xy: List[Tuple[float, float]] = field(repr=False, default_factory=list)

    @property
    def time_ratio(self) -> float:
        """Time to goal over the minimum time."""
        return self.time_s / self.t_min_s if self.t_min_s > 0.0 else math.inf


def run_scenario(scenario: Scenario, law: str = 'quadratic_curve',
                 pose_source: str = 'truth', config: Optional[TrackerConfig] = None,
                 control_rate_hz: float = 20.0, step_s: float = 0.002,
                 seed: int = 0, stand_s: float = STAND_S, wheels: str = 'pid') -> RunResult:
    """Run one scenario in closed loop and measure it (``stand_s``, ``wheels``: ClosedLoop)."""
    cfg = replace(config if config is not None else TrackerConfig(), law=law,
                  nominal_dt_s=1.0 / control_rate_hz)
    tracker = PathTracker(cfg)
    loop = ClosedLoop(tracker, scenario.start, pose_source, control_rate_hz, step_s, seed,
                      stand_s, wheels)
    t0 = loop.time_s
    if scenario.goal is not None:
        path = tracker.set_goal(scenario.goal, loop.pose, t0)
    else:
        assert scenario.waypoints is not None
        path = tracker.set_plan(scenario.waypoints, loop.pose, t0, scenario.goal_yaw_rad)
    t_min = tracker.minimum_time_s
    status = loop.run_until_done(cfg.time_budget_factor * t_min + cfg.time_budget_margin_s
                                 + 5.0)
    t_done = loop.time_s - t0
    run_samples = list(loop.samples)
    loop.run_for(SETTLE_AFTER_S)
    goal = path.goal
    final = loop.pose
    true_final = loop.sim.pose
    xte = [abs(path.cross_track_m(s.pose.x, s.pose.y)) for s in run_samples]
    u = (math.cos(path.end_tangent_rad), math.sin(path.end_tangent_rad))
    overshoot = 0.0
    near_end = False
    for s in loop.samples:
        near_end = near_end or s.remaining_m < 0.5
        if near_end and not path.is_point:
            overshoot = max(overshoot, (s.pose.x - goal.x) * u[0] + (s.pose.y - goal.y) * u[1])
    dt = loop.control_period_s
    speeds = [(0.0, 0.0)] + [(s.body_v_m_s, s.body_w_rad_s) for s in loop.samples]
    peak_a = max(abs(b[0] - a[0]) / dt for a, b in zip(speeds, speeds[1:]))
    peak_alpha = max(abs(b[1] - a[1]) / dt for a, b in zip(speeds, speeds[1:]))
    return RunResult(
        scenario=scenario.name, law=law, pose_source=pose_source, status=status.value,
        time_s=t_done, t_min_s=t_min,
        err_xy_m=math.hypot(final.x - goal.x, final.y - goal.y),
        err_yaw_rad=abs(angle_diff(final.yaw, goal.yaw)),
        true_err_xy_m=math.hypot(true_final.x - goal.x, true_final.y - goal.y),
        xte_rms_m=math.sqrt(sum(e * e for e in xte) / len(xte)) if xte else 0.0,
        xte_max_m=max(xte) if xte else 0.0, overshoot_m=overshoot,
        peak_accel_m_s2=peak_a, peak_ang_accel_rad_s2=peak_alpha, path=path,
        true_xy=[(s.true_pose.x, s.true_pose.y) for s in loop.samples])


def ekf_available() -> bool:
    """Whether ``make_estimator('ekf')`` exists yet."""
    try:
        make_estimator('ekf')
    except (ImportError, ValueError, KeyError):
        return False
    return True


def check_targets(results: Sequence[RunResult], limits_accel: Tuple[float, float]
                  ) -> List[Tuple[str, bool, str]]:
    """Evaluate the issue's targets on ``results``: (name, passed, detail) per target."""
    out: List[Tuple[str, bool, str]] = []
    eps = 1e-6
    for r in results:
        if r.scenario not in PAPER_SCENARIOS:
            continue
        tag = f'{r.scenario}/{r.law}/{r.pose_source}'
        ok = (r.status == 'succeeded' and r.err_xy_m <= TARGET_XY_M
              and r.err_yaw_rad <= TARGET_YAW_RAD)
        out.append((f'{tag}: arrival within 1 cm and 0.5 deg', ok,
                    f'{r.err_xy_m * 100:.2f} cm, {math.degrees(r.err_yaw_rad):.3f} deg'))
        out.append((f'{tag}: time <= 1.15 x minimum', r.time_ratio <= TARGET_TIME_RATIO,
                    f'{r.time_ratio:.3f}'))
        out.append((f'{tag}: overshoot < 1 cm', r.overshoot_m < TARGET_OVERSHOOT_M,
                    f'{r.overshoot_m * 100:.2f} cm'))
        ok = (r.peak_accel_m_s2 <= limits_accel[0] * (1 + eps)
              and r.peak_ang_accel_rad_s2 <= limits_accel[1] * (1 + eps))
        out.append((f'{tag}: accelerations within the limits', ok,
                    f'{r.peak_accel_m_s2:.3f} m/s^2, {r.peak_ang_accel_rad_s2:.3f} rad/s^2'))
    by_key = {(r.scenario, r.law, r.pose_source): r for r in results}
    for name in ('s_path', 'offset'):
        for source in POSE_SOURCES:
            qc = by_key.get((name, 'quadratic_curve', source))
            pp = by_key.get((name, 'pure_pursuit', source))
            if qc is None or pp is None:
                continue
            out.append((f'{name}/{source}: quadratic curve cross-track RMS <= pure pursuit',
                        qc.xte_rms_m <= pp.xte_rms_m,
                        f'{qc.xte_rms_m * 100:.2f} cm vs {pp.xte_rms_m * 100:.2f} cm'))
    return out


def format_table(results: Sequence[RunResult]) -> str:
    """Return the results as a markdown table."""
    head = ('| scenario | law | pose | status | t [s] | t_min [s] | t/t_min | err [cm] | '
            'err [deg] | true err [cm] | xte rms [cm] | xte max [cm] | overshoot [cm] | '
            'peak a [m/s^2] | peak alpha [rad/s^2] |')
    rule = '|' + '---|' * 15
    rows = [head, rule]
    for r in results:
        rows.append(
            f'| {r.scenario} | {r.law} | {r.pose_source} | {r.status} | {r.time_s:.2f} | '
            f'{r.t_min_s:.2f} | {r.time_ratio:.3f} | {r.err_xy_m * 100:.2f} | '
            f'{math.degrees(r.err_yaw_rad):.3f} | {r.true_err_xy_m * 100:.2f} | '
            f'{r.xte_rms_m * 100:.2f} | {r.xte_max_m * 100:.2f} | {r.overshoot_m * 100:.2f} | '
            f'{r.peak_accel_m_s2:.3f} | {r.peak_ang_accel_rad_s2:.3f} |')
    return '\n'.join(rows)


def plot(results: Sequence[RunResult], filename: str) -> None:
    """Draw each scenario's reference path and the true trajectories into a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = list(dict.fromkeys(r.scenario for r in results))
    cols = min(3, len(names))
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 4.5 * rows), squeeze=False)
    styles = {'quadratic_curve': '-', 'pure_pursuit': '--'}
    for ax, name in zip(axes.flat, names):
        runs = [r for r in results if r.scenario == name]
        ref = runs[0].path.resampled(0.02)
        ax.plot(ref[:, 0], ref[:, 1], color='0.6', linewidth=3, label='reference')
        for r in runs:
            xs, ys = zip(*r.true_xy)
            ax.plot(xs, ys, styles.get(r.law, ':'), linewidth=1,
                    label=f'{r.law} ({r.pose_source})')
        ax.set_title(name)
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(filename, dpi=110)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this benchmark's options."""
    parser.add_argument('--scenarios', nargs='+', default=list(scenarios()),
                        choices=list(scenarios()), help='scenarios to run (default: all)')
    parser.add_argument('--laws', nargs='+', default=list(LAW_NAMES), choices=LAW_NAMES,
                        help='steering laws (default: both)')
    parser.add_argument('--poses', nargs='+', default=None, choices=POSE_SOURCES,
                        help='pose given to the controller (default: truth, and ekf when '
                             'the estimator exists)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--scale', type=float, default=1.0,
                        help="multiply the scenarios' lengths (default 1; e.g. 0.1 for a "
                             'quick run)')
    parser.add_argument('--stand', type=float, default=STAND_S,
                        help='seconds the robot stands still, the estimator fed, before '
                             f'the goal (estimated poses only; default {STAND_S:g}, as on '
                             'the robot; 0: the goal with the first reading)')
    parser.add_argument('--control-rate', type=float, default=20.0,
                        help='control rate [Hz], a divisor of 100 (default 20)')
    parser.add_argument('--step', type=float, default=0.002,
                        help='simulator step [s] (default 0.002)')
    parser.add_argument('--plot', metavar='FILE.png', default=None,
                        help='draw the paths into this PNG')
    parser.add_argument('--wheels', default='pid', choices=WHEEL_MODELS,
                        help="the wheels: the board's firmware PID (default) or ideal")
    parser.add_argument('--turning-grid', action='store_true',
                        help='instead of the scenarios: the short-goal turning grid '
                             '(0.2-1.5 m, bearings and headings every 45 deg); exit 1 '
                             'with --check when a goal fails')
    parser.add_argument('--grid-distances', nargs='+', type=float, default=None,
                        help='distances of the turning grid [m] (default 0.2 0.5 1 1.5)')
    parser.add_argument('--grid-step', type=int, default=45,
                        help='bearing and heading step of the turning grid [deg] (default 45)')
    parser.add_argument('--check', action='store_true',
                        help='exit 1 when a target is missed (paper goals and S/offset '
                             'comparison; only meaningful at --scale 1)')


def run(args: argparse.Namespace) -> int:
    """Run the selected scenarios and print the table and the targets."""
    if not (math.isfinite(args.scale) and args.scale > 0.0):
        print(f'--scale must be positive, got {args.scale!r}')
        return 2
    if not (math.isfinite(args.stand) and args.stand >= 0.0):
        print(f'--stand must be >= 0, got {args.stand!r}')
        return 2
    poses = args.poses
    if poses is None:
        poses = ['truth'] + (['ekf'] if ekf_available() else [])
    elif 'ekf' in poses and not ekf_available():
        print("the 'ekf' estimator is not available (navkf_ros.core.estimators)")
        return 2
    cfg = TrackerConfig()
    if args.turning_grid:
        if not 0 < args.grid_step <= 360:
            print(f'--grid-step must be in (0, 360], got {args.grid_step!r}')
            return 2
        grid = run_grid(args.grid_distances or GRID_DISTANCES_M, args.grid_step, cfg,
                        args.wheels, control_rate_hz=args.control_rate, step_s=args.step,
                        seed=args.seed)
        print(f'## tracking --turning-grid: wheels {args.wheels}, control '
              f'{args.control_rate:g} Hz, true pose\n')
        print(format_grid(grid))
        return 1 if (args.check and not all(r.passed for r in grid)) else 0
    table = scenarios(args.scale)
    results = []
    for name in args.scenarios:
        for source in poses:
            for law in args.laws:
                results.append(run_scenario(table[name], law, source, cfg,
                                            args.control_rate, args.step, args.seed,
                                            args.stand, args.wheels))
    lim = cfg.limits
    print(f'## tracking: wheels {args.wheels}, control {args.control_rate:g} Hz, '
          f'sim step {args.step:g} s, '
          f'seed {args.seed}, scale {args.scale:g}, stand {args.stand:g} s; '
          f'limits v {lim.max_linear_speed_m_s} m/s, '
          f'w {lim.max_angular_speed_rad_s} rad/s, a {lim.max_linear_accel_m_s2} m/s^2, '
          f'alpha {lim.max_angular_accel_rad_s2} rad/s^2; tolerances '
          f'{cfg.xy_goal_tolerance_m * 100:g} cm, '
          f'{math.degrees(cfg.yaw_goal_tolerance_rad):.2f} deg; look-ahead '
          f'{cfg.lookahead_max_m} m, gain {cfg.lookahead_gain_m} m')
    print()
    print(format_table(results))
    print()
    targets = check_targets(results, (lim.max_linear_accel_m_s2, lim.max_angular_accel_rad_s2))
    failed = 0
    for text, ok, detail in targets:
        failed += not ok
        print(f'- [{"pass" if ok else "FAIL"}] {text}: {detail}')
    if 'ekf' not in poses:
        print('- note: no ekf rows (estimator not selected or not available)')
    if args.plot:
        plot(results, args.plot)
        print(f'\nplot: {args.plot}')
    return 1 if (args.check and failed) else 0
