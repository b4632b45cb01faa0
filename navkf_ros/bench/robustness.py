"""
Every estimator through the cases real robots and real logs bring, and the EKF's honesty.

For each case of :mod:`navkf_ros.sim.robustness_scenarios` (a log that starts while
driving, a skid-steer base, a slip in the first second, other rates and a late IMU,
messages out of stamp order, a long stop, wheel-count spikes), ``--seeds`` robots of the
family (errors drawn from the priors the filters are told) drive the same course; every
estimator gets the same messages, in ``--orders`` arrival orders, fused in stamp order
through the core's reorder buffer (``--feed stamp``, as ``ekf_node`` does) or as they
arrive (``--feed arrival``: what a node without the buffer does).

Printed per case: mean final position error [cm] and heading error [deg] of every
estimator, the largest single-update pose jump of the EKF (the change of its pose
between consecutive outputs minus the true motion between them) and the spread of its
end point across the arrival orders (largest distance between two, in % of the distance
driven); then the targets checked: EKF position error at most 1.1 x the best of
``gyro``, ``gyrodometry`` and ``kf``, no jump above 5 cm, spread under 0.5 %.

Then the normalised estimation error squared (NEES) of the EKF's final x, y, yaw (each
alone and the three together) over ``--nees-runs`` nominal runs, with its two-sided 95 %
band (chi-square, Wilson-Hilferty): inside the band, ``odom``'s covariance says what
its error is.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.kinematics import angle_diff
from navkf_ros.sim.robustness_scenarios import SCENARIOS, SCENARIOS_BY_KEY, simulate_world
from navkf_ros.sim.sensor_feed import FEEDS, Output, replay

BASELINES = ('gyro', 'gyrodometry', 'kf')
RATIO_TARGET = 1.1
#: The cases built from real robots' logs (issue 22), and the EKF's target there.
NEW_CASES = ('mems_gyro', 'grass', 'wall_push')
NEW_RATIO_TARGET = 0.8
#: The published 95 % ellipse must hold at least this fraction of the true positions.
COVERAGE_TARGET = 0.9
#: Mahalanobis distance squared of the 95 % ellipse (chi-square, 2 dof).
CHI2_2DOF_95 = 5.991
#: Sampling of the coverage [s] and the floor added to the position covariance [m^2]
#: (1 mm: at the reset the covariance and the error are both zero).
COVERAGE_PERIOD_S = 0.5
COVERAGE_FLOOR_M2 = 1e-6
JUMP_TARGET_M = 0.05
SPREAD_TARGET = 0.005
#: Arrival jitter of the orders after the first (inside the reorder buffer's delay).
ORDER_JITTER_S = 0.03
_NEES_LABELS = ('x', 'y', 'yaw', 'x, y, yaw')


def max_jump_m(outputs: Sequence[Output], truth: Mapping[float, Any]) -> float:
    """Largest ``|estimated - true|`` position change between consecutive outputs [m]."""
    worst = 0.0
    prev: Optional[Output] = None
    for out in outputs:
        if prev is not None:
            q0, q1 = truth[prev.t_s], truth[out.t_s]
            dx = (out.pose.x - prev.pose.x) - (q1.x - q0.x)
            dy = (out.pose.y - prev.pose.y) - (q1.y - q0.y)
            worst = max(worst, math.hypot(dx, dy))
        prev = out
    return worst


def coverage_counts(outputs: Sequence[Output], truth: Mapping[float, Any]
                    ) -> Tuple[int, int]:
    """
    Count the true positions inside the published 95 % ellipse: ``(inside, samples)``.

    One sample per ``COVERAGE_PERIOD_S`` of outputs; the ellipse is the output's x, y
    covariance plus ``COVERAGE_FLOOR_M2`` on the diagonal.
    """
    inside = samples = 0
    next_t = -math.inf
    for out in outputs:
        if out.t_s < next_t or out.covariance is None:
            continue
        next_t = out.t_s + COVERAGE_PERIOD_S
        q = truth[out.t_s]
        ex, ey = out.pose.x - q.x, out.pose.y - q.y
        a = out.covariance[0][0] + COVERAGE_FLOOR_M2
        b = out.covariance[0][1]
        d = out.covariance[1][1] + COVERAGE_FLOOR_M2
        det = a * d - b * b
        d2 = (d * ex * ex - 2.0 * b * ex * ey + a * ey * ey) / det
        samples += 1
        inside += d2 <= CHI2_2DOF_95
    return inside, samples


def run_case(key: str, seed: int, orders: int, how: str,
             config: EstimatorConfig = EstimatorConfig()) -> Dict[str, Any]:
    """
    Run one robot (``seed``) through one case in ``orders`` arrival orders.

    Returns per estimator the final position and heading error and the largest jump
    (the worst over the orders; errors of order 0), the EKF's end points per order, and
    the distance driven.
    """
    world = simulate_world(SCENARIOS_BY_KEY[key], seed)
    pos: Dict[str, float] = {}
    yaw: Dict[str, float] = {}
    jump: Dict[str, float] = dict.fromkeys(ESTIMATORS, 0.0)
    ends: List[Tuple[float, float]] = []
    coverage = (0, 0)
    learned: Dict[str, Any] = {}
    for order in range(orders):
        estimators = {name: make_estimator(name, config) for name in ESTIMATORS}
        for est in estimators.values():
            est.reset(world.start, world.start_t_s)
        jitter = ORDER_JITTER_S if order else 0.0
        outputs = replay(estimators, world.arrivals(order, jitter), how)
        for name, est in estimators.items():
            outs = outputs[name]
            jump[name] = max(jump[name], max_jump_m(outs, world.truth))
            if order == 0:
                truth = world.truth[outs[-1].t_s]
                p = est.pose
                pos[name] = math.hypot(p.x - truth.x, p.y - truth.y)
                yaw[name] = abs(angle_diff(p.yaw, truth.yaw))
        p = estimators['ekf'].pose
        ends.append((p.x, p.y))
        if order == 0:
            coverage = coverage_counts(outputs['ekf'], world.truth)
            learned = learned_figures(estimators['ekf'].stats, world)
    return {'key': key, 'seed': seed, 'position_m': pos, 'heading_rad': yaw, 'jump_m': jump,
            'ends': ends, 'distance_m': world.distance_m, 'coverage': coverage,
            'learned': learned}


#: What the EKF learned, as printed: (stats key, label, scale, truth attribute or None).
_LEARNED = (
    ('gyro_bias_rad_s', 'bias [deg/s]', math.degrees(1.0), 'gyro_bias'),
    ('gyro_scale', 'gyro scale', 1.0, 'gyro_scale'),
    ('wheelbase_scale', 'wheelbase', 1.0, 'wheelbase'),
    ('wheel_diameter_ratio', 'E_d', 1.0, 'e_d'),
    ('bias_prior_widened', 'bias prior widened', 1.0, None),
    ('calibration_widened', 'calibration widened', 1.0, None),
    ('slip_intervals', 'slip intervals', 1.0, None),
    ('comparisons_rejected', 'rejected', 1.0, None),
    ('zupt_updates', 'standstill updates', 1.0, None),
)


def learned_figures(stats: Mapping[str, Any], world: Any) -> Dict[str, Tuple[float, float]]:
    """Return ``{label: (learned, true or nan)}`` of the EKF at the end of a run."""
    odo, gyro = world.odometry, world.gyro
    truth = {'gyro_bias': gyro.bias_rad_s * math.degrees(1.0),
             'gyro_scale': 1.0 + gyro.scale_factor_error,
             # What the encoders' heading is off by: wheelbase over radius, and the turn.
             'wheelbase': odo.e_b / odo.radius_scale / odo.turn_scale,
             'e_d': odo.e_d}
    return {label: (float(stats[k]) * scale, truth[t] if t else math.nan)
            for k, label, scale, t in _LEARNED}


def spread_m(ends: Sequence[Tuple[float, float]]) -> float:
    """Largest distance between two end points [m]."""
    return max((math.hypot(a[0] - b[0], a[1] - b[1]) for a in ends for b in ends),
               default=0.0)


def nees_run(seed: int, config: EstimatorConfig = EstimatorConfig(),
             key: str = 'nominal') -> Tuple[float, float, float, float]:
    """Return the EKF's final NEES of x, y, yaw (alone) and of the three together."""
    import numpy as np
    world = simulate_world(SCENARIOS_BY_KEY[key], seed)
    est = make_estimator('ekf', config)
    est.reset(world.start, world.start_t_s)
    outs = replay({'ekf': est}, world.arrivals(0), 'stamp')['ekf']
    truth = world.truth[outs[-1].t_s]
    p = est.pose
    e = np.array([p.x - truth.x, p.y - truth.y, angle_diff(p.yaw, truth.yaw)])
    cov = np.array(est.pose_covariance)
    alone = [float(e[i] * e[i] / cov[i, i]) for i in range(3)]
    return alone[0], alone[1], alone[2], float(e @ np.linalg.solve(cov, e))


def chi2_band(dof: int, runs: int) -> Tuple[float, float]:
    """
    Two-sided 95 % band of the mean of ``runs`` chi-square(``dof``) values.

    The sum is chi-square with ``dof * runs`` degrees of freedom; its 2.5 % and 97.5 %
    points from the Wilson-Hilferty cube approximation, divided by ``runs``.
    """
    k = dof * runs
    out = []
    for z in (-1.959964, 1.959964):
        c = 1.0 - 2.0 / (9.0 * k) + z * math.sqrt(2.0 / (9.0 * k))
        out.append(k * c ** 3 / runs)
    return out[0], out[1]


def _case_task(job: Tuple[str, int, int, str]) -> Dict[str, Any]:
    return run_case(*job)


def _nees_task(seed: int) -> Tuple[float, float, float, float]:
    return nees_run(seed)


def _map(fn, jobs: Sequence, workers: int) -> List:
    if workers > 1 and len(jobs) > 1:
        with multiprocessing.get_context('spawn').Pool(workers) as pool:
            return list(pool.map(fn, jobs, chunksize=1))
    return [fn(j) for j in jobs]


def summarise(results: Sequence[Mapping[str, Any]]) -> Dict[str, Dict[str, Any]]:
    """Per case: mean errors per estimator, worst jump, worst spread in % of the distance."""
    by_key: Dict[str, List[Mapping[str, Any]]] = {}
    for r in results:
        by_key.setdefault(r['key'], []).append(r)
    out: Dict[str, Dict[str, Any]] = {}
    for key, runs in by_key.items():
        n = len(runs)
        out[key] = {
            'position_cm': {c: 100.0 * sum(r['position_m'][c] for r in runs) / n
                            for c in ESTIMATORS},
            'heading_deg': {c: math.degrees(sum(r['heading_rad'][c] for r in runs) / n)
                            for c in ESTIMATORS},
            'jump_cm': {c: 100.0 * max(r['jump_m'][c] for r in runs) for c in ESTIMATORS},
            'spread_pct': max(100.0 * spread_m(r['ends']) / max(r['distance_m'], 1e-9)
                              for r in runs),
            'distance_m': sum(r['distance_m'] for r in runs) / n,
            'runs': n,
            'coverage': (sum(r['coverage'][0] for r in runs)
                         / max(sum(r['coverage'][1] for r in runs), 1)),
            'learned': [(r['seed'], r['learned']) for r in runs],
        }
    return out


def check_targets(summary: Mapping[str, Mapping[str, Any]]) -> List[Tuple[str, bool, str]]:
    """Check the issue's targets per case; return ``(target, ok, detail)`` each."""
    checks = []
    for key, s in summary.items():
        pos = s['position_cm']
        best = min(pos[c] for c in BASELINES)
        ratio = pos['ekf'] / best if best > 0.0 else math.inf
        target = NEW_RATIO_TARGET if key in NEW_CASES else RATIO_TARGET
        checks.append((f'{key}: ekf <= {target} x best of {"/".join(BASELINES)}',
                       ratio <= target, f'{ratio:.2f} x ({pos["ekf"]:.1f} cm)'))
        if key in NEW_CASES:
            cov = s['coverage']
            checks.append((f"{key}: true positions inside the ekf's 95 % ellipse >= "
                           f'{100 * COVERAGE_TARGET:.0f} %', cov >= COVERAGE_TARGET,
                           f'{100 * cov:.1f} %'))
        jump = s['jump_cm']['ekf']
        checks.append((f'{key}: ekf jump <= {100 * JUMP_TARGET_M:.0f} cm',
                       jump <= 100.0 * JUMP_TARGET_M, f'{jump:.2f} cm'))
        spread = s['spread_pct']
        checks.append((f'{key}: ekf spread across orders < {100 * SPREAD_TARGET:.1f} %',
                       spread < 100.0 * SPREAD_TARGET, f'{spread:.3f} %'))
    return checks


def format_table(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """Return a markdown table, one row per case."""
    cols = list(ESTIMATORS)
    head = ('| case | dist [m] | ' + ' | '.join(f'{c} cm / deg' for c in cols)
            + ' | ekf max jump [cm] | ekf order spread [%] | ekf 95 % coverage [%] |')
    lines = [head, '|---|' + '---:|' * (len(cols) + 4)]
    for key, s in summary.items():
        cells = [f'{s["position_cm"][c]:.1f} / {s["heading_deg"][c]:.2f}' for c in cols]
        lines.append(f'| {key} | {s["distance_m"]:.1f} | ' + ' | '.join(cells)
                     + f' | {s["jump_cm"]["ekf"]:.2f} | {s["spread_pct"]:.3f} | '
                     f'{100 * s["coverage"]:.1f} |')
    return '\n'.join(lines)


def format_learned(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """Return a markdown table of what the EKF learned per case and robot (true values)."""
    labels = [label for _, label, _, _ in _LEARNED]
    lines = ['| case | seed | ' + ' | '.join(labels) + ' |',
             '|---|---:|' + '---:|' * len(labels)]
    for key, s in summary.items():
        for seed, fig in s['learned']:
            cells = []
            for label in labels:
                got, true = fig[label]
                if math.isnan(true):
                    cells.append(f'{got:.0f}')
                else:
                    cells.append(f'{got:.4f} ({true:.4f})')
            lines.append(f'| {key} | {seed} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def nees_summary(values: Sequence[Tuple[float, float, float, float]]
                 ) -> List[Tuple[str, float, float, float, bool]]:
    """Per component: ``(label, mean NEES, band low, band high, inside)``."""
    n = len(values)
    out = []
    for i, label in enumerate(_NEES_LABELS):
        dof = 3 if i == 3 else 1
        mean = sum(v[i] for v in values) / n
        lo, hi = chi2_band(dof, n)
        out.append((label, mean, lo, hi, lo <= mean <= hi))
    return out


#: The integer options: (flag, default, help).
_COUNTS = (
    ('--seeds', 5, 'robots (seeds) per case'),
    ('--seed', 1, 'first seed'),
    ('--orders', 3, 'arrival orders per run for the spread'),
    ('--nees-runs', 100, 'nominal runs for the NEES (0 skips it)'),
    ('--workers', 2, 'worker processes'),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the robustness options."""
    for flag, default, text in _COUNTS:
        parser.add_argument(flag, type=int, default=default, help=f'{text} (default {default})')
    parser.add_argument('--cases', nargs='+', default=None, metavar='CASE',
                        choices=[s.key for s in SCENARIOS],
                        help='cases to run (default all: %s)' % ', '.join(
                            s.key for s in SCENARIOS))
    parser.add_argument('--feed', choices=FEEDS, default='stamp',
                        help="'stamp' (default): through the reorder buffer; 'arrival': "
                             'as the messages arrive')


def run(args: argparse.Namespace) -> int:
    """Run the cases and the NEES; print the table and the targets; 0 unless misused."""
    if args.seeds < 1 or args.orders < 1 or args.nees_runs < 0:
        print('robustness: --seeds and --orders must be >= 1, --nees-runs >= 0',
              file=sys.stderr)
        return 2
    keys = args.cases or [s.key for s in SCENARIOS]
    jobs = [(key, args.seed + i, args.orders, args.feed)
            for key in keys for i in range(args.seeds)]
    summary = summarise(_map(_case_task, jobs, max(1, args.workers)))
    summary = {k: summary[k] for k in keys}
    print(f'robustness: {args.seeds} robots per case, {args.orders} arrival orders, '
          f'feed={args.feed}, first seed {args.seed}')
    print('final position error [cm] / heading error [deg], means over the robots')
    print()
    print(format_table(summary))
    print()
    print('What the EKF learned at the end (the truth in brackets):')
    print()
    print(format_learned(summary))
    print()
    print('Targets:')
    for name, ok, detail in check_targets(summary):
        print(f'- [{"x" if ok else " "}] {name}: {detail}')
    if args.nees_runs:
        seeds = list(range(args.seed, args.seed + args.nees_runs))
        values = _map(_nees_task, seeds, max(1, args.workers))
        print()
        print(f'NEES of the EKF at the end of {args.nees_runs} nominal runs '
              f'(mean; two-sided 95 % band):')
        for label, mean, lo, hi, ok in nees_summary(values):
            print(f'- [{"x" if ok else " "}] {label}: {mean:.2f} in [{lo:.2f}, {hi:.2f}]')
    return 0
