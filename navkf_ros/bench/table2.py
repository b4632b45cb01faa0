"""
The seed paper's Table 2 as a Monte Carlo benchmark: every estimator, three scenarios.

Scenarios: the paper's two simulated runs, (0, 0, 0) -> (10 m, 0, 0) and (0, 0, 0) ->
(10 m, 10 m, 45 deg), and its 3 m straight experiment. The robot is driven by a scripted
velocity profile along each path (trapezoids: 0.3 m/s at 0.3 m/s^2, turns in place at
1 rad/s at 2 rad/s^2, still for 30 s before the start and 0.5 s between and after
segments; the script holds the robot on the path like an ideal path follower, see
:class:`VelocityProfile`) through the simulator core (1 kHz, motor lag, UMBmark
odometry errors, slip, integer encoder counts) and the CruizCore sensor model (bias,
drift, noise, scale factor, 0.01 deg/s and 0.01 deg quantisation, clockwise-positive
readings negated to REP 103).
The estimators get the encoders at 50 Hz (stamps 7 ms off the gyro's) and the gyro at
100 Hz, through the same interface the node uses. "perfect heading" is the ``gyro``
estimator fed the TRUE heading: encoder distances with a perfect heading, the floor any
heading fusion can reach.

Before the runs the robot's builder calibrates the wheelbase (``--calibration spin``, the
default): a simulated 10-turn spin test (:func:`spin_test`) gives the wheel separation
every estimator then uses, and the filters are told it is good to ``SPIN_WHEELBASE_STD``.
Without it (``--calibration none``) the nominal separation and the uncalibrated prior are
used, and no estimator can tell the gyro's scale error from the wheelbase's (see
:mod:`navkf_ros.core.calibration`). The 30 s standing at the start is the static
alignment of a gyro-aided robot: what the EKF knows of the gyro bias when it starts to
drive is what it saw standing (under the harsh model's 0.1 deg/s noise, 10 s leave the
bias uncertain by 0.003 deg/s, 0.13 deg of heading over a 10 m run, 30 s by a
sqrt(3) less).

Printed: mean and standard deviation of the final position error [cm] and heading error
[deg] over ``--runs`` runs per scenario, and the ratio of the means to encoder-only, as
a markdown table laid out like the paper's Table 2, then the issue's targets checked.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import math
import multiprocessing
import random
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from navkf_ros.core.calibration import spin_test_wheel_separation
from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.gyro import GyroEstimator
from navkf_ros.core.kinematics import angle_diff, inverse_kinematics, Pose2D, ticks_to_angle
from navkf_ros.core.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
from navkf_ros.devices.cruizcore_emulator import GyroErrorModel, GyroSensorModel

PERFECT = 'perfect'
COLUMNS = tuple(ESTIMATORS) + (PERFECT,)
COLUMN_TITLES = {
    'encoder': 'encoder', 'gyro': 'encoder + gyro', 'gyrodometry': 'gyrodometry',
    'kf': 'paper KF', 'ekf': 'EKF', PERFECT: 'perfect heading',
}

GYRO_PERIOD_MS = 10     # 100 Hz
WHEEL_PERIOD_MS = 20    # 50 Hz
WHEEL_OFFSET_MS = 7     # encoder stamps are not aligned with the gyro's
V_MAX_M_S = 0.3
A_MAX_M_S2 = 0.3
W_MAX_RAD_S = 1.0
ALPHA_MAX_RAD_S2 = 2.0
STILL_START_S = 30.0    # static alignment: the filters learn the gyro bias
STILL_BETWEEN_S = 0.5
HEADING_GAIN = 2.0      # [1/s] the script's heading correction
LOOKAHEAD_M = 1.0       # [m] the script's look-ahead to the path
SPIN_TURNS = 10         # the wheelbase spin test (navkf_ros.core.calibration)
SPIN_READ_STD_RAD = math.radians(0.5)   # reading the floor mark after it
SPIN_WHEELBASE_STD = 0.0005             # what the filters are told after the spin test


@dataclass(frozen=True)
class Scenario:
    """A scripted path: ``('line', metres)`` and ``('turn', radians)`` segments."""

    key: str
    label: str
    segments: Tuple[Tuple[str, float], ...]


SCENARIOS: Tuple[Scenario, ...] = (
    Scenario('sim1', '1: (0, 0, 0) -> (1000 cm, 0, 0)', (('line', 10.0),)),
    Scenario('sim2', '2: (0, 0, 0) -> (1000 cm, 1000 cm, 45 deg)',
             (('turn', math.pi / 4.0), ('line', 10.0 * math.sqrt(2.0)))),
    Scenario('exp3m', 'experiment: 3 m straight', (('line', 3.0),)),
)


@dataclass(frozen=True)
class ErrorModel:
    """
    The world the benchmark simulates, and what the filters are told about the sensors.

    ``odometry`` and ``gyro`` are the simulated errors (the truth); ``estimator`` holds
    :class:`EstimatorConfig` overrides: the sensor figures a user would put in the
    node's parameters from the data sheets (noise densities, prior uncertainties), never
    the run's true errors. Geometry always comes from the simulated robot.
    """

    odometry: OdometryErrorModel = OdometryErrorModel()
    gyro: GyroErrorModel = GyroErrorModel()
    estimator: Tuple[Tuple[str, Any], ...] = ()

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> 'ErrorModel':
        """
        Build from ``{'odometry': {...}, 'gyro': {...}, 'estimator': {...}}``.

        Keys are the fields of the dataclasses; every section is optional.

        Raises
        ------
        ValueError
            On an unknown section or key, or a bad value.

        """
        if not isinstance(d, Mapping):
            raise ValueError(f'an error model must be a mapping, got {d!r}')
        unknown = sorted(set(d) - {'odometry', 'gyro', 'estimator'})
        if unknown:
            raise ValueError(
                f'unknown error model section(s) {unknown}; known: estimator, gyro, odometry')
        overrides = dict(d.get('estimator') or {})
        EstimatorConfig.from_mapping(overrides)   # validate now, with a clear message
        return cls(OdometryErrorModel.from_mapping(d.get('odometry') or {}),
                   GyroErrorModel.from_mapping(d.get('gyro') or {}),
                   tuple(sorted(overrides.items())))

    @classmethod
    def load(cls, path: str) -> 'ErrorModel':
        """Read a YAML file (see :meth:`from_mapping`)."""
        import yaml
        with open(path, 'r') as fh:
            return cls.from_mapping(yaml.safe_load(fh) or {})

    def estimator_config(self, **kwargs: Any) -> EstimatorConfig:
        """Return the estimator configuration: defaults, overrides, then ``kwargs``."""
        values = dict(self.estimator)
        values.update(kwargs)
        return EstimatorConfig.from_mapping(values)


class VelocityProfile:
    """
    The scripted drive: trapezoidal ``(v, w)`` along a scenario's segments.

    The feed-forward profile alone would let the robot's true path bend away (a 0.3 %
    wheel diameter difference curves a "straight" 10 m run by 10 deg), so the script
    steers like an ideal path follower: it corrects the heading towards the nominal path
    using the TRUE pose (lateral offset through a look-ahead, gain ``HEADING_GAIN``).
    Every estimator then sees the same motion along the scenario's path.
    """

    def __init__(self, segments: Sequence[Tuple[str, float]]) -> None:
        self._phases: List[Tuple[float, float, str, float, float, float, Pose2D]] = []
        t = STILL_START_S
        pose = Pose2D(0.0, 0.0, 0.0)
        for kind, amount in segments:
            if kind == 'line':
                peak, accel = V_MAX_M_S, A_MAX_M_S2
            elif kind == 'turn':
                peak, accel = W_MAX_RAD_S, ALPHA_MAX_RAD_S2
            else:
                raise ValueError(f'unknown segment kind {kind!r}')
            sign = 1.0 if amount >= 0.0 else -1.0
            dist = abs(amount)
            peak = min(peak, math.sqrt(dist * accel))   # triangular when short
            ramp_s = peak / accel
            cruise_s = dist / peak - ramp_s
            duration = 2.0 * ramp_s + cruise_s
            self._phases.append((t, duration, kind, sign * peak, ramp_s, cruise_s, pose))
            if kind == 'line':
                pose = Pose2D(pose.x + amount * math.cos(pose.yaw),
                              pose.y + amount * math.sin(pose.yaw), pose.yaw)
            else:
                pose = Pose2D(pose.x, pose.y, pose.yaw + amount)
            t += duration + STILL_BETWEEN_S
        self.duration_s = t
        self.goal = pose

    def command(self, t_s: float, true_pose: Pose2D) -> Tuple[float, float]:
        """Return the commanded ``(v_m_s, w_rad_s)`` at ``t_s`` (zero while standing)."""
        for start, duration, kind, peak, ramp_s, cruise_s, origin in self._phases:
            tau = t_s - start
            if not 0.0 <= tau < duration:
                continue
            if tau < ramp_s:
                value = peak * tau / ramp_s
                done = 0.5 * value * tau
            elif tau < ramp_s + cruise_s:
                value = peak
                done = peak * (tau - 0.5 * ramp_s)
            else:
                left_s = max(0.0, duration - tau)
                value = peak * left_s / ramp_s
                done = peak * (duration - ramp_s) - 0.5 * value * left_s
            if kind == 'line':
                c, s = math.cos(origin.yaw), math.sin(origin.yaw)
                lateral = -(true_pose.x - origin.x) * s + (true_pose.y - origin.y) * c
                yaw_ref = origin.yaw - math.atan2(lateral, LOOKAHEAD_M)
                return value, HEADING_GAIN * angle_diff(yaw_ref, true_pose.yaw)
            yaw_ref = origin.yaw + done
            return 0.0, value + HEADING_GAIN * angle_diff(yaw_ref, true_pose.yaw)
        return 0.0, 0.0


@dataclass
class RunResult:
    """Final errors of one run, per column, and (optionally) the recorded trajectories."""

    scenario: str
    seed: int
    position_error_m: Dict[str, float]
    heading_error_rad: Dict[str, float]
    trace: Optional[Dict[str, List[Tuple[float, float, float]]]] = None


def simulate_run(scenario: Scenario, seed: int, model: ErrorModel = ErrorModel(),
                 config: EstimatorConfig = EstimatorConfig(), record: bool = False,
                 geometry: RobotGeometry = RobotGeometry(), motor: MotorModel = MotorModel(),
                 separation_m: Optional[float] = None) -> RunResult:
    """
    Simulate one run of ``scenario`` and return every column's final error.

    The estimators use the robot's nominal wheel radius and ticks per revolution, and
    ``separation_m`` as the wheel separation (the spin test's, see :func:`spin_test`;
    default the nominal one). ``record`` keeps, per column and for the truth
    (``'true'``), the trajectory as ``(x, y, distance)`` at every wheel update, for plots.
    """
    sim = RobotSimulator(geometry, motor, model.odometry, seed=seed)
    sensor = GyroSensorModel(model.gyro, seed=seed + 7919)
    config = replace(config, wheel_radius_m=geometry.wheel_radius_m,
                     wheel_separation_m=separation_m or geometry.wheel_separation_m,
                     ticks_per_rev=geometry.ticks_per_rev)
    estimators = {name: make_estimator(name, config) for name in ESTIMATORS}
    perfect = GyroEstimator(replace(config, gyro_input='angle'))
    profile = VelocityProfile(scenario.segments)
    r_m = geometry.wheel_radius_m
    sep_m = geometry.wheel_separation_m
    tpr = geometry.ticks_per_rev
    use_angle = config.gyro_input == 'angle'
    trace: Optional[Dict[str, List[Tuple[float, float, float]]]] = None
    if record:
        trace = {name: [] for name in ('true',) + COLUMNS}

    end_ms = int(math.ceil(profile.duration_s * 1000.0))
    gyro_dt = GYRO_PERIOD_MS / 1000.0
    updaters = list(estimators.values())
    now_ms = 0
    next_gyro = GYRO_PERIOD_MS
    next_wheel = WHEEL_OFFSET_MS
    yaw_at_gyro = 0.0
    while True:
        t_ms = min(next_gyro, next_wheel)
        if t_ms > end_ms:
            break
        sim.advance_steps(t_ms - now_ms)
        now_ms = t_ms
        t_s = t_ms / 1000.0
        if t_ms == next_gyro:
            next_gyro += GYRO_PERIOD_MS
            yaw = sim.pose.yaw
            reading = sensor.sample(gyro_dt, (yaw - yaw_at_gyro) / gyro_dt)
            yaw_at_gyro = yaw
            # The device is clockwise positive; the driver negates (invert=true).
            if use_angle:
                for est in updaters:
                    est.update_gyro(t_s, yaw_rad=-reading.angle_rad)
            else:
                for est in updaters:
                    est.update_gyro(t_s, yaw_rate_rad_s=-reading.rate_rad_s)
        else:
            next_wheel += WHEEL_PERIOD_MS
            v, w = profile.command(t_s, sim.pose)
            sim.set_wheel_targets(*inverse_kinematics(v, w, r_m, sep_m))
            left_counts, right_counts = sim.encoder_counts
            left = ticks_to_angle(left_counts, tpr)
            right = ticks_to_angle(right_counts, tpr)
            for est in updaters:
                est.update_wheels(t_s, left, right)
            truth = sim.pose
            perfect.update_gyro(t_s, yaw_rad=truth.yaw)
            perfect.update_wheels(t_s, left, right)
            if trace is not None:
                dist = sim.distance_m
                trace['true'].append((truth.x, truth.y, dist))
                for name, est in estimators.items():
                    p = est.pose
                    trace[name].append((p.x, p.y, dist))
                p = perfect.pose
                trace[PERFECT].append((p.x, p.y, dist))

    truth = sim.pose
    pos: Dict[str, float] = {}
    yaw_err: Dict[str, float] = {}
    for name, est in list(estimators.items()) + [(PERFECT, perfect)]:
        p = est.pose
        pos[name] = math.hypot(p.x - truth.x, p.y - truth.y)
        yaw_err[name] = abs(angle_diff(p.yaw, truth.yaw))
    return RunResult(scenario.key, seed, pos, yaw_err, trace)


@dataclass(frozen=True)
class SpinTest:
    """What :func:`spin_test` did: the turns and the wheel separation it gives."""

    odometry_turn_rad: float
    measured_turn_rad: float
    separation_m: float


def spin_test(model: ErrorModel = ErrorModel(), seed: int = 1,
              geometry: RobotGeometry = RobotGeometry(), motor: MotorModel = MotorModel(),
              turns: int = SPIN_TURNS, read_std_rad: float = SPIN_READ_STD_RAD) -> SpinTest:
    """
    Calibrate the simulated robot's wheel separation the way its builder would.

    The robot turns in place ``turns`` full turns by its encoder odometry (the script of
    :class:`VelocityProfile`, steered by the odometry's heading, not the true one); the
    true turn is then read off a floor mark with a Gaussian error of ``read_std_rad``.
    See :mod:`navkf_ros.core.calibration` for the procedure and why it is the wheelbase
    that gets calibrated.
    """
    sim = RobotSimulator(geometry, motor, model.odometry, seed=seed)
    odometry = make_estimator('encoder', EstimatorConfig(
        wheel_radius_m=geometry.wheel_radius_m, wheel_separation_m=geometry.wheel_separation_m,
        ticks_per_rev=geometry.ticks_per_rev))
    profile = VelocityProfile((('turn', turns * 2.0 * math.pi),))
    r_m, sep_m, tpr = geometry.wheel_radius_m, geometry.wheel_separation_m, geometry.ticks_per_rev
    t_ms = 0
    while t_ms <= int(math.ceil(profile.duration_s * 1000.0)):
        sim.advance_steps(WHEEL_PERIOD_MS)
        t_ms += WHEEL_PERIOD_MS
        left_counts, right_counts = sim.encoder_counts
        odometry.update_wheels(t_ms / 1000.0, ticks_to_angle(left_counts, tpr),
                               ticks_to_angle(right_counts, tpr))
        v, w = profile.command(t_ms / 1000.0, odometry.pose)
        sim.set_wheel_targets(*inverse_kinematics(v, w, r_m, sep_m))
    measured = sim.pose.yaw + random.Random(seed).gauss(0.0, read_std_rad)
    turned = odometry.pose.yaw
    return SpinTest(turned, measured, spin_test_wheel_separation(sep_m, turned, measured))


def calibrate(model: ErrorModel, config: EstimatorConfig, seed: int = 1
              ) -> Tuple[EstimatorConfig, SpinTest]:
    """
    Run the spin test; return what the filters are then told, and the test.

    The configuration's ``wheelbase_scale_std`` becomes ``SPIN_WHEELBASE_STD`` unless
    the error model's ``estimator:`` section sets it, and so does ``ekf_turn_slip_std``
    (the spin test showed how this base reads its turns; ``ekf_wheelbase_walk_per_sqrt_rad``
    becomes 0: its wheelbase does not change with the turn); pass the test's
    ``separation_m`` to :func:`run_benchmark` or :func:`simulate_run`.
    """
    spin = spin_test(model, seed)
    told = dict(model.estimator)
    for name, value in (('wheelbase_scale_std', SPIN_WHEELBASE_STD),
                        ('ekf_turn_slip_std', SPIN_WHEELBASE_STD),
                        ('ekf_wheelbase_walk_per_sqrt_rad', 0.0)):
        if name not in told:
            config = replace(config, **{name: value})
    return config, spin


def _task(job: Tuple[int, int, int, ErrorModel, EstimatorConfig, Optional[float]]
          ) -> RunResult:
    index, run, seed0, model, config, separation_m = job
    return simulate_run(SCENARIOS[index], seed0 + 1000 * index + run, model, config,
                        separation_m=separation_m)


def run_benchmark(runs: int, seed: int = 1, model: ErrorModel = ErrorModel(),
                  config: EstimatorConfig = EstimatorConfig(), workers: int = 1,
                  progress: bool = False,
                  scenarios: Sequence[int] = tuple(range(len(SCENARIOS))),
                  separation_m: Optional[float] = None) -> Dict[str, List[RunResult]]:
    """
    Run ``runs`` Monte Carlo runs of each scenario; return the results by scenario key.

    Run ``i`` of scenario ``j`` uses seed ``seed + 1000 j + i`` whatever ``workers`` is,
    so the figures do not depend on the number of processes.
    """
    jobs = [(j, i, seed, model, config, separation_m) for j in scenarios for i in range(runs)]
    results: Dict[str, List[RunResult]] = {SCENARIOS[j].key: [] for j in scenarios}
    bar = _Progress(len(jobs), enabled=progress)
    if workers > 1 and len(jobs) > 1:
        with multiprocessing.get_context('spawn').Pool(workers) as pool:
            for res in pool.imap_unordered(_task, jobs, chunksize=2):
                results[res.scenario].append(res)
                bar.step()
    else:
        for job in jobs:
            res = _task(job)
            results[res.scenario].append(res)
            bar.step()
    bar.close()
    for lst in results.values():
        lst.sort(key=lambda r: r.seed)
    return results


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, enabled: bool) -> None:
        self._total = total
        self._done = 0
        self._enabled = enabled and total > 0
        self._draw()

    def _draw(self) -> None:
        if not self._enabled:
            return
        width = 40
        filled = int(width * self._done / self._total)
        sys.stderr.write(f'\rtable2 [{"#" * filled}{"." * (width - filled)}] '
                         f'{self._done}/{self._total}')
        sys.stderr.flush()

    def step(self) -> None:
        self._done += 1
        self._draw()

    def close(self) -> None:
        if self._enabled:
            sys.stderr.write('\n')
            sys.stderr.flush()


def _mean_std(values: Sequence[float]) -> Tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    var = sum((v - mean) ** 2 for v in values) / (n - 1) if n > 1 else 0.0
    return mean, math.sqrt(var)


def summarise(results: Mapping[str, Sequence[RunResult]]
              ) -> Dict[str, Dict[str, Dict[str, Tuple[float, float]]]]:
    """Return ``{scenario: {'position_cm'|'heading_deg': {column: (mean, std)}}}``."""
    out: Dict[str, Dict[str, Dict[str, Tuple[float, float]]]] = {}
    for key, runs in results.items():
        pos = {c: _mean_std([100.0 * r.position_error_m[c] for r in runs]) for c in COLUMNS}
        yaw = {c: _mean_std([math.degrees(r.heading_error_rad[c]) for r in runs])
               for c in COLUMNS}
        out[key] = {'position_cm': pos, 'heading_deg': yaw}
    return out


def check_targets(summary: Mapping[str, Mapping[str, Mapping[str, Tuple[float, float]]]]
                  ) -> List[Tuple[str, bool, str]]:
    """Check the issue's targets on the position error means; ``(target, ok, detail)``."""
    checks: List[Tuple[str, bool, str]] = []
    for key, tables in summary.items():
        pos = {c: v[0] for c, v in tables['position_cm'].items()}
        ekf = pos['ekf']
        ratio = ekf / pos['encoder'] if pos['encoder'] > 0.0 else math.inf
        checks.append((f'{key}: ekf <= 0.25 x encoder', ratio <= 0.25, f'{ratio:.3f} x'))
        for other in ('kf', 'gyro', 'gyrodometry'):
            checks.append((f'{key}: ekf <= {other}', ekf <= pos[other],
                           f'{ekf:.2f} vs {pos[other]:.2f} cm'))
        floor = pos[PERFECT]
        ratio = ekf / floor if floor > 0.0 else math.inf
        checks.append((f'{key}: ekf <= 1.2 x perfect heading', ratio <= 1.2, f'{ratio:.3f} x'))
    return checks


def format_tables(summary: Mapping[str, Mapping[str, Mapping[str, Tuple[float, float]]]],
                  runs: int) -> str:
    """Markdown tables laid out like the paper's Table 2 (one row per scenario)."""
    labels = {s.key: s.label for s in SCENARIOS}
    lines: List[str] = []
    for table, title, unit in (('position_cm', 'final position error', 'cm'),
                               ('heading_deg', 'final heading error', 'deg')):
        lines.append(f'Table 2 ({title}, {unit}): mean +- std over {runs} runs '
                     f'(ratio of means to encoder-only)')
        lines.append('')
        lines.append('| scenario | ' + ' | '.join(COLUMN_TITLES[c] for c in COLUMNS) + ' |')
        lines.append('|---|' + '---|' * len(COLUMNS))
        for key, tables in summary.items():
            cells = []
            base = tables[table]['encoder'][0]
            for c in COLUMNS:
                mean, std = tables[table][c]
                ratio = mean / base if base > 0.0 else math.nan
                cells.append(f'{mean:.2f} +- {std:.2f} ({ratio:.2f})')
            lines.append(f'| {labels.get(key, key)} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def plot_runs(path: str, model: ErrorModel, config: EstimatorConfig, seed: int,
              separation_m: Optional[float] = None) -> None:
    """Draw, for one run of each scenario, the trajectories and the error vs distance."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(SCENARIOS), figsize=(6 * len(SCENARIOS), 10))
    for j, scenario in enumerate(SCENARIOS):
        res = simulate_run(scenario, seed + 1000 * j, model, config, record=True,
                           separation_m=separation_m)
        trace = res.trace or {}
        top, bottom = axes[0][j], axes[1][j]
        truth = trace['true']
        top.plot([p[0] for p in truth], [p[1] for p in truth], 'k-', lw=2, label='true')
        for name in COLUMNS:
            pts = trace[name]
            top.plot([p[0] for p in pts], [p[1] for p in pts], lw=1, label=COLUMN_TITLES[name])
            err = [100.0 * math.hypot(p[0] - q[0], p[1] - q[1]) for p, q in zip(pts, truth)]
            bottom.plot([q[2] for q in truth], err, lw=1, label=COLUMN_TITLES[name])
        top.set_title(scenario.label)
        top.set_xlabel('x [m]')
        top.set_ylabel('y [m]')
        top.axis('equal')
        top.grid(True)
        bottom.set_xlabel('distance travelled [m]')
        bottom.set_ylabel('position error [cm]')
        bottom.set_yscale('log')
        bottom.grid(True)
    axes[0][0].legend(fontsize='small')
    axes[1][0].legend(fontsize='small')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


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
