"""One table2 run of every estimator, and the wheelbase spin test that precedes the runs."""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import random
from typing import Callable, Dict, List, Optional, Tuple

from navkf_ros.bench.table2.scenarios import Scenario, VelocityProfile
from navkf_ros.core.calibration import spin_test_wheel_separation
from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.gyro import GyroEstimator
from navkf_ros.core.kinematics import angle_diff, inverse_kinematics
from navkf_ros.sim.error_models import ErrorModel
from navkf_ros.sim.gyro_model import GyroSensorModel
from navkf_ros.sim.sensor_feed import SensorFeed
from navkf_ros.sim.simulator import MotorModel, RobotGeometry, RobotSimulator

PERFECT = 'perfect'
COLUMNS = tuple(ESTIMATORS) + (PERFECT,)
COLUMN_TITLES = {
    'encoder': 'encoder', 'gyro': 'encoder + gyro', 'gyrodometry': 'gyrodometry',
    'kf': 'paper KF', 'ekf': 'EKF', PERFECT: 'perfect heading',
}

GYRO_PERIOD_S = 0.01     # 100 Hz
WHEEL_PERIOD_S = 0.02    # 50 Hz
WHEEL_OFFSET_S = 0.007   # encoder stamps are not aligned with the gyro's
SPIN_TURNS = 10          # the wheelbase spin test (navkf_ros.core.calibration)
SPIN_READ_STD_RAD = math.radians(0.5)   # reading the floor mark after it
SPIN_WHEELBASE_STD = 0.0005             # what the filters are told after the spin test


def _clock_ms(sim: RobotSimulator) -> Callable[[], float]:
    """Return the benchmark's clock: whole milliseconds of simulation (1 kHz steps)."""
    return lambda: sim.steps / 1000.0


Trace = Dict[str, List[Tuple[float, float, float]]]


@dataclass
class RunResult:
    """Final errors of one run, per column, and (optionally) the recorded trajectories."""

    scenario: str
    seed: int
    position_error_m: Dict[str, float]
    heading_error_rad: Dict[str, float]
    trace: Optional[Trace] = None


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
    # The gyro estimator fed the TRUE heading: the floor any heading fusion can reach.
    perfect = GyroEstimator(replace(config, gyro_input='angle'))
    profile = VelocityProfile(scenario.segments)
    trace: Optional[Trace] = None
    if record:
        trace = {name: [] for name in ('true',) + COLUMNS}

    def on_wheels(t_s: float, left: float, right: float) -> None:
        v, w = profile.command(t_s, sim.pose)
        sim.set_wheel_targets(*inverse_kinematics(v, w, geometry.wheel_radius_m,
                                                  geometry.wheel_separation_m))
        truth = sim.pose
        perfect.update_gyro(t_s, yaw_rad=truth.yaw)
        perfect.update_wheels(t_s, left, right)
        if trace is not None:
            dist = sim.distance_m
            trace['true'].append((truth.x, truth.y, dist))
            for name, est in list(estimators.items()) + [(PERFECT, perfect)]:
                trace[name].append((est.pose.x, est.pose.y, dist))

    feed = SensorFeed(sim, list(estimators.values()), sensor, config.gyro_input,
                      GYRO_PERIOD_S, WHEEL_PERIOD_S, WHEEL_OFFSET_S, on_wheels=on_wheels,
                      clock=_clock_ms(sim))
    feed.run_until(math.ceil(profile.duration_s * 1000.0) / 1000.0)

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
    r_m, sep_m = geometry.wheel_radius_m, geometry.wheel_separation_m

    def steer(t_s: float, left: float, right: float) -> None:
        v, w = profile.command(t_s, odometry.pose)
        sim.set_wheel_targets(*inverse_kinematics(v, w, r_m, sep_m))

    # Encoders only, from one period after the start to the first sample after the end.
    feed = SensorFeed(sim, [odometry], wheel_period_s=WHEEL_PERIOD_S,
                      wheel_offset_s=WHEEL_PERIOD_S, on_wheels=steer, clock=_clock_ms(sim))
    period_ms = round(WHEEL_PERIOD_S * 1000.0)
    end_ms = (math.ceil(profile.duration_s * 1000.0) // period_ms + 1) * period_ms
    feed.run_until(end_ms / 1000.0)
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
    ``separation_m`` to :func:`navkf_ros.bench.table2.monte_carlo.run_benchmark` or
    :func:`simulate_run`.
    """
    spin = spin_test(model, seed)
    told = dict(model.estimator)
    for name, value in (('wheelbase_scale_std', SPIN_WHEELBASE_STD),
                        ('ekf_turn_slip_std', SPIN_WHEELBASE_STD),
                        ('ekf_wheelbase_walk_per_sqrt_rad', 0.0)):
        if name not in told:
            config = replace(config, **{name: value})
    return config, spin
