"""
Named cases of what real robots and real logs do to a dead-reckoning filter.

Each :class:`RobustnessScenario` is one way a real robot or a recorded log departs from
the benchmark's ideal world (a differential-drive robot that stands still before it
drives, both streams at fixed rates with aligned stamps, in order): a log that starts
while the robot drives, a skid-steer base whose effective wheelbase widens in turns, a
slip in the first second, other rates and a late IMU, messages out of stamp order, a long
stop, wheel-count spikes from bumps. :func:`simulate_world` turns a case and a seed into
stamped messages and the ground truth (simulator and gyro model through the one
:class:`~navkf_ros.sim.sensor_feed.SensorFeed`); ``navkf_bench robustness`` runs every
estimator through them.

All cases drive the same course (:data:`COURSE`: straight runs, curves both ways, turns in
place), with the robot's errors drawn per seed from the priors the filters are told (a
robot of the family, not a tuned one).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import random
from typing import Dict, List, Optional, Tuple

from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.core.estimators.reorder import GYRO, WHEELS
from navkf_ros.core.kinematics import (
    inverse_kinematics, Pose2D, ticks_to_angle, wrap_angle)
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel, MemsGyroSensorModel
from navkf_ros.sim.sensor_feed import arrival_order, Message, MessageRecorder, SensorFeed
from navkf_ros.sim.simulator import MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator

#: The robots' family: the priors the robots are drawn from (what a CruizCore and an
#: uncalibrated differential-drive base of the package's geometry are off by).
ROBOT_FAMILY = EstimatorConfig(
    slip_variance_m2_per_m=1e-8, radius_scale_std=0.003, wheel_diameter_ratio_std=0.005,
    wheelbase_scale_std=0.02, gyro_bias_std_rad_s=1.454e-4, gyro_scale_std=0.005)

#: A hobby MEMS gyro's white rate noise: 0.01 deg/s/sqrt(Hz) [rad/sqrt(s)].
_MEMS_NOISE_DENSITY = math.radians(0.01)

#: The drive: ``(seconds, v [m/s], w [rad/s])`` segments, open loop through the motors.
COURSE: Tuple[Tuple[float, float, float], ...] = (
    (8.0, 0.3, 0.0), (5.0, 0.25, 0.6), (6.0, 0.3, 0.0), (2.5, 0.0, 1.0),
    (7.0, 0.3, 0.0), (5.0, 0.25, -0.5), (6.0, 0.3, 0.05), (3.0, 0.0, -1.0),
    (7.0, 0.3, 0.0), (4.0, 0.2, 0.8), (8.0, 0.3, -0.03), (2.0, 0.0, 0.0),
)


@dataclass(frozen=True)
class RobustnessScenario:
    """
    One named case: the robot's base, its streams, and what happens on the course.

    Attributes
    ----------
    key, description
        Name (a table row) and one line of what it reproduces.
    wheel_rate_hz, imu_rate_hz
        Rates of the two streams (periods rounded to whole milliseconds: 30 Hz is
        33 ms). The gyro's white noise is scaled so that its angle random walk stays the
        data sheet's at every rate.
    wheel_offset_s
        Offset of the wheel stamps from the IMU's (they are never aligned).
    imu_latency_s
        Arrival delay of each IMU message after its stamp (a wheel message arrives at
        its stamp plus ``arrival_jitter_s`` at most).
    arrival_jitter_s
        Extra arrival delay of every message of either stream, uniform in [0, this]:
        with a jitter above a stream's period its messages arrive out of stamp order.
    still_start_s
        Standing still before the course (0: the log starts while the robot drives,
        ``moving_start_s`` into the course).
    moving_start_s
        With ``still_start_s`` 0: how far into the course the estimators start [s].
    skid_widening, skid_widening_per_rad_s
        A skid-steer base: in a turn the effective wheelbase is the true one times
        ``1 + skid_widening + skid_widening_per_rad_s |w|`` (at most 1.5); the wheels
        slide sideways, so the encoders over-read every turn by that factor (see
        :class:`~navkf_ros.sim.simulator.OdometryErrorModel`).
    start_slip_rad, start_slip_s
        In the first ``start_slip_s`` the robot yaws by ``start_slip_rad`` while its
        wheels barely roll (pushed, or spinning its wheels on a loose floor).
    stop_s
        A stop of this length in the middle of the course.
    bumps
        Wheel-count spikes: this many times one wheel turns by 10-40 counts within one
        reading without the robot moving (a bump lifts it, the wheel spins free).
    gyro
        ``'cruizcore'``: the CruizCore figures (:class:`GyroSensorModel`); ``'mems'``: a
        hobby MEMS part (:class:`MemsGyroSensorModel`: rate in 1/64 deg/s steps, a turn-on
        bias of 0.02-0.1 deg/s of either sign, white noise 0.01 deg/s/sqrt(Hz), the bias
        walking at 30 deg/h per sqrt(h)).
    gyro_output
        What the IMU messages carry: ``'angle'`` (an orientation) or ``'rate'`` only.
    still_start_max_s
        Above ``still_start_s``: the standstill before the course is drawn per robot,
        uniform between the two.
    distance_read
        The encoders read this fraction of the distance the base really covers, drawn
        per robot uniform in the range (grass: 0.81-0.87).
    turn_scale
        The base turns this many times what its wheels say, drawn per robot uniform in
        the range (grass: the wheels' turning about 50 % short). The robot steers by its
        heading: its turns are commanded through the wheels divided by the factor.
    close_loop
        After the course, the robot turns in place towards its start and drives back to
        it (a lawn robot's run ends at its dock: a distance error common to every
        estimator then cancels, and the final error is the heading's).
    pushes
        The robot pushes against a wall this many times (at most 3): for 3 s its wheels
        turn in place at 0.6 rad/s while the base stands (the first and third) or turns
        the other way at 0.15 rad/s (the second).

    """

    key: str
    description: str
    bumps: int = 0
    wheel_rate_hz: float = 50.0
    imu_rate_hz: float = 100.0
    wheel_offset_s: float = 0.007
    imu_latency_s: float = 0.0
    arrival_jitter_s: float = 0.002
    still_start_s: float = 5.0
    moving_start_s: float = 3.0
    skid_widening: float = 0.0
    skid_widening_per_rad_s: float = 0.0
    start_slip_rad: float = 0.0
    start_slip_s: float = 1.2
    stop_s: float = 0.0
    gyro: str = 'cruizcore'
    gyro_output: str = 'angle'
    still_start_max_s: float = 0.0
    distance_read: Tuple[float, float] = (1.0, 1.0)
    turn_scale: Tuple[float, float] = (1.0, 1.0)
    pushes: int = 0
    close_loop: bool = False

    @property
    def periods_s(self) -> Tuple[float, float]:
        """Return the wheel and IMU periods [s], whole milliseconds (30 Hz is 33 ms)."""
        return _period_s(self.wheel_rate_hz), _period_s(self.imu_rate_hz)

    def __post_init__(self) -> None:
        """Validate the figures; raise ValueError naming the bad one."""
        for name in ('wheel_rate_hz', 'imu_rate_hz', 'start_slip_s'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('imu_latency_s', 'arrival_jitter_s', 'still_start_s', 'moving_start_s',
                     'skid_widening', 'skid_widening_per_rad_s', 'stop_s', 'wheel_offset_s'):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')
        if self.bumps < 0:
            raise ValueError(f'bumps must be >= 0, got {self.bumps!r}')
        if not 0 <= self.pushes <= len(_PUSHES):
            raise ValueError(f'pushes must be in [0, {len(_PUSHES)}], got {self.pushes!r}')
        if self.gyro not in ('cruizcore', 'mems'):
            raise ValueError(f"gyro must be 'cruizcore' or 'mems', got {self.gyro!r}")
        if self.gyro_output not in ('angle', 'rate'):
            raise ValueError(f"gyro_output must be 'angle' or 'rate', got {self.gyro_output!r}")
        for name in ('distance_read', 'turn_scale'):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise ValueError(f'{name} must be a range 0 < low <= high, got {(lo, hi)!r}')


#: The wall pushes: ``(after course segment, wheels' yaw rate, the base's yaw rate)``.
_PUSHES = ((1, -0.6, 0.0), (5, -0.6, 0.15), (8, 0.6, 0.0))
_PUSH_S = 3.0

_NOMINAL = RobustnessScenario('nominal', 'the benchmark world: 5 s still, 50/100 Hz, in order')

#: Every case, in table order.
SCENARIOS: Tuple[RobustnessScenario, ...] = (
    _NOMINAL,
    replace(_NOMINAL, key='moving_start', description='log starts while driving: no stop',
            still_start_s=0.0),
    replace(_NOMINAL, key='skid_steer',
            description='effective wheelbase 5 % wider, + 45 % per rad/s of yaw rate',
            skid_widening=0.05, skid_widening_per_rad_s=0.45),
    replace(_NOMINAL, key='skid_moving_start',
            description='skid-steer log at 10/30 Hz, IMU 25 ms late, starts driving, a stop',
            still_start_s=0.0, skid_widening=0.05, skid_widening_per_rad_s=0.1,
            wheel_rate_hz=10.0, imu_rate_hz=30.0, imu_latency_s=0.025, stop_s=9.5),
    replace(_NOMINAL, key='slip_first_second',
            description='yaws 3 deg in the first 1.2 s, wheels roll 5 mm; 50/50 Hz',
            still_start_s=0.0, moving_start_s=0.0, start_slip_rad=0.052,
            imu_rate_hz=50.0),
    replace(_NOMINAL, key='rates_10_30', description='wheels 10 Hz, IMU 30 Hz 25 ms late',
            wheel_rate_hz=10.0, imu_rate_hz=30.0, imu_latency_s=0.025),
    replace(_NOMINAL, key='rates_100_50', description='wheels 100 Hz, IMU 50 Hz 40 ms late',
            wheel_rate_hz=100.0, imu_rate_hz=50.0, imu_latency_s=0.04),
    replace(_NOMINAL, key='rates_30_10', description='wheels 30 Hz, IMU 10 Hz in time',
            wheel_rate_hz=30.0, imu_rate_hz=10.0),
    replace(_NOMINAL, key='reordered',
            description='arrival jitter 30 ms: both streams out of stamp order',
            arrival_jitter_s=0.03, imu_latency_s=0.01),
    replace(_NOMINAL, key='long_stop', description='starts driving, stops 10 s midway',
            still_start_s=0.0, stop_s=10.0),
    replace(_NOMINAL, key='bumps', description='6 wheel-count spikes of 10-40 counts',
            bumps=6),
    replace(_NOMINAL, key='mems_gyro',
            description='hobby MEMS gyro: bias 0.02-0.1 deg/s, rate in 1/64 deg/s, 10/10 Hz, '
            'rate only, 2-10 s still', gyro='mems', gyro_output='rate', wheel_rate_hz=10.0,
            imu_rate_hz=10.0, still_start_s=2.0, still_start_max_s=10.0),
    replace(_NOMINAL, key='grass',
            description='lawn robot on grass: the MEMS gyro of mems_gyro, wheels read '
            '81-87 % of the distance and 45-55 % of every turn; back to its start',
            gyro='mems',
            gyro_output='rate', wheel_rate_hz=10.0, imu_rate_hz=10.0, still_start_s=2.0,
            still_start_max_s=10.0, distance_read=(0.81, 0.87), turn_scale=(1.8, 2.2),
            close_loop=True),
    replace(_NOMINAL, key='wall_push',
            description='3 wall pushes: wheels turn in place, the base stands or turns the '
            'other way; MEMS gyro with orientation, 20/20 Hz, 2-10 s still', gyro='mems',
            wheel_rate_hz=20.0, imu_rate_hz=20.0, still_start_s=2.0, still_start_max_s=10.0,
            pushes=3),
)

SCENARIOS_BY_KEY: Dict[str, RobustnessScenario] = {s.key: s for s in SCENARIOS}


@dataclass
class World:
    """
    One simulated run of a case: the messages in stamp order and the truth.

    ``truth`` maps every wheel stamp to the true pose then; ``start`` is the first wheel
    stamp's (where the estimators are reset); ``distance_m`` the path driven from there.
    """

    scenario: RobustnessScenario
    seed: int
    messages: List[Message]
    truth: Dict[float, Pose2D]
    start: Pose2D
    start_t_s: float
    distance_m: float
    odometry: OdometryErrorModel
    gyro: GyroErrorModel

    def arrivals(self, order_seed: int, extra_jitter_s: float = 0.0) -> List[Message]:
        """
        Return the messages in the order they arrive at a node.

        Each at its stamp plus the case's IMU latency (gyro) plus a uniform jitter in
        ``[0, arrival_jitter_s + extra_jitter_s]`` drawn with ``order_seed``.
        """
        sc = self.scenario
        return arrival_order(self.messages, {GYRO: sc.imu_latency_s, WHEELS: 0.0},
                             sc.arrival_jitter_s + extra_jitter_s,
                             order_seed * 104729 + self.seed)


def draw_robot(seed: int, config: EstimatorConfig, scenario: RobustnessScenario
               ) -> Tuple[OdometryErrorModel, GyroErrorModel]:
    """
    Draw a robot of the family: its errors from the priors ``config`` tells the filters.

    Wheel diameter ratio, wheelbase scale, radius scale, gyro scale factor are Gaussian
    with the configured standard deviations; slip as configured; the skid-steer widening
    of the case, its distance read and turn scale drawn in their ranges. A CruizCore's
    bias is Gaussian with the configured prior, its drift and noise the CruizCore figures;
    a MEMS part's bias is 0.02-0.1 deg/s of either sign, its noise and drift a hobby
    part's (see :class:`RobustnessScenario`). The noise per sample is scaled to keep the
    angle random walk at the case's IMU rate.
    """
    rng = random.Random(seed * 7907 + 17)
    radius_scale = 1.0 + rng.gauss(0.0, config.radius_scale_std)
    eta = rng.gauss(0.0, config.wheelbase_scale_std)
    e_d = 1.0 + rng.gauss(0.0, config.wheel_diameter_ratio_std)
    gyro_bias = rng.gauss(0.0, config.gyro_bias_std_rad_s)
    gyro_scale = rng.gauss(0.0, config.gyro_scale_std)
    # Draws of the newer cases after the older ones: those cases keep their robots.
    radius_scale /= rng.uniform(*scenario.distance_read)
    turn_scale = rng.uniform(*scenario.turn_scale)
    odometry = OdometryErrorModel(
        e_d=e_d, e_b=(1.0 + eta) * radius_scale, radius_scale=radius_scale,
        slip_variance_m2_per_m=config.slip_variance_m2_per_m,
        skid_widening=scenario.skid_widening,
        skid_widening_per_rad_s=scenario.skid_widening_per_rad_s, turn_scale=turn_scale)
    base = GyroErrorModel()
    per_sample = math.sqrt(0.01 / scenario.periods_s[1])
    if scenario.gyro == 'mems':
        bias = math.radians(rng.uniform(0.02, 0.1)) * rng.choice((-1.0, 1.0))
        gyro = GyroErrorModel(
            bias_rad_s=bias, bias_drift_rad_s_per_sqrt_s=3.0 * base.bias_drift_rad_s_per_sqrt_s,
            rate_noise_std_rad_s=_MEMS_NOISE_DENSITY / math.sqrt(scenario.periods_s[1]),
            scale_factor_error=gyro_scale)
    else:
        gyro = GyroErrorModel(
            bias_rad_s=gyro_bias, bias_drift_rad_s_per_sqrt_s=base.bias_drift_rad_s_per_sqrt_s,
            rate_noise_std_rad_s=base.rate_noise_std_rad_s * per_sample,
            scale_factor_error=gyro_scale)
    return odometry, gyro


def still_start_s(seed: int, scenario: RobustnessScenario) -> float:
    """Return how long the robot of ``seed`` stands before the course [s]."""
    lo, hi = scenario.still_start_s, scenario.still_start_max_s
    if hi <= lo:
        return lo
    return random.Random(seed * 6151 + 3).uniform(lo, hi)


def _period_s(rate_hz: float) -> float:
    """Return a stream's period, whole milliseconds (the simulator's step)."""
    return max(1, round(1000.0 / rate_hz)) / 1000.0


#: One piece of the drive: ``(t_end_s, v, w, the base's own yaw rate, traction)``.
Segment = Tuple[float, float, float, float, float]


def _timeline(sc: RobustnessScenario, still_s: float) -> Tuple[List[Segment], float]:
    """Return the drive's segments and the estimators' start time."""
    segments: List[Segment] = []
    t = 0.0
    if sc.start_slip_rad:
        t += sc.start_slip_s
        segments.append((t, 0.005 / sc.start_slip_s, 0.0,
                         sc.start_slip_rad / sc.start_slip_s, 1.0))
    if still_s > 0.0:
        t += still_s
        segments.append((t, 0.0, 0.0, 0.0, 1.0))
        start = 0.0
    else:
        start = 0.0 if sc.start_slip_rad else sc.moving_start_s
    pushes = {after: (w, base) for after, w, base in _PUSHES[:sc.pushes]}
    for i, (seconds, v, w) in enumerate(COURSE):
        if sc.stop_s and i == len(COURSE) // 2:
            t += sc.stop_s
            segments.append((t, 0.0, 0.0, 0.0, 1.0))
        t += seconds
        segments.append((t, v, w, 0.0, 1.0))
        if i in pushes:
            w_wheels, w_base = pushes[i]
            t += _PUSH_S
            segments.append((t, 0.0, w_wheels, w_base, 0.0))
    return segments, start


def _way_back(pose: Pose2D, home: Pose2D, radius_scale: float
              ) -> List[Tuple[float, float, float]]:
    """
    Return ``(seconds, v, w)`` from the true ``pose`` back to ``home``.

    The robot is guided by the truth (a dock's beacon, a boundary wire): it turns in place
    at 1 rad/s to face home, drives there at 0.3 m/s (the wheels commanded for the true
    distance: ``radius_scale`` is its true wheel radius over the nominal one) and stands.
    """
    turn = wrap_angle(math.atan2(home.y - pose.y, home.x - pose.x) - pose.yaw)
    distance = math.hypot(home.x - pose.x, home.y - pose.y)
    return [(abs(turn), 0.0, math.copysign(1.0, turn)),
            (distance / (0.3 * radius_scale), 0.3, 0.0), (1.0, 0.0, 0.0)]


def simulate_world(scenario: RobustnessScenario, seed: int,
                   config: Optional[EstimatorConfig] = None,
                   geometry: RobotGeometry = RobotGeometry(),
                   motor: MotorModel = MotorModel()) -> World:
    """
    Simulate one run of ``scenario`` (see the module docstring); deterministic in seed.

    The robot is drawn from ``config``'s priors, by default from :data:`ROBOT_FAMILY`
    (not from the filters' defaults: a wider prior told to a filter does not change
    the robots).
    """
    sc = scenario
    odometry, gyro_errors = draw_robot(seed, config or ROBOT_FAMILY, sc)
    sim = RobotSimulator(geometry, motor, odometry, seed=seed)
    sensor_type = MemsGyroSensorModel if sc.gyro == 'mems' else GyroSensorModel
    sensor = sensor_type(gyro_errors, seed=seed + 7919)
    segments, start_s = _timeline(sc, still_start_s(seed, sc))
    rng = random.Random(seed * 31 + 5)
    end_s = segments[-1][0]
    bumps = sorted((rng.uniform(start_s + 2.0, end_s - 2.0), rng.randrange(2),
                    rng.randint(10, 40)) for _ in range(sc.bumps))
    tick = ticks_to_angle(1, geometry.ticks_per_rev)
    offsets = [0.0, 0.0]
    truth: Dict[float, Pose2D] = {}
    travelled: Dict[float, float] = {}

    def bump(t_s: float, left: float, right: float) -> Tuple[float, float]:
        while bumps and bumps[0][0] <= t_s:
            _, wheel, counts = bumps.pop(0)
            offsets[wheel] += counts * tick
        return left + offsets[0], right + offsets[1]

    def record_truth(t_s: float, left: float, right: float) -> None:
        truth[t_s] = sim.pose
        travelled[t_s] = sim.distance_m

    recorder = MessageRecorder()
    wheel_period_s, imu_period_s = sc.periods_s
    feed = SensorFeed(sim, [recorder], sensor, sc.gyro_output, gyro_period_s=imu_period_s,
                      wheel_period_s=wheel_period_s,
                      wheel_offset_s=round(sc.wheel_offset_s * 1000.0) / 1000.0,
                      on_wheels=record_truth, wheel_disturbance=bump)
    r_nom, b_nom = geometry.wheel_radius_m, geometry.wheel_separation_m
    for t_end, v, w, external, traction in segments:
        # The robot steers by its heading: a base that turns more than its wheels say is
        # commanded less turning through them.
        w_wheels = w / odometry.turn_scale if traction else w
        sim.set_wheel_targets(*inverse_kinematics(v, w_wheels, r_nom, b_nom))
        sim.set_external_yaw_rate(external)
        sim.set_traction(traction)
        feed.run_until(t_end)
    if sc.close_loop:
        t_end = segments[-1][0]
        home = truth[next(m.t_s for m in recorder.messages
                          if m.kind == WHEELS and m.t_s >= start_s)]
        for seconds, v, w in _way_back(sim.pose, home, odometry.radius_scale):
            sim.set_wheel_targets(*inverse_kinematics(v, w / odometry.turn_scale, r_nom, b_nom))
            t_end += seconds
            feed.run_until(t_end)
    messages = [m for m in recorder.messages if m.t_s >= start_s]
    first = next(m.t_s for m in messages if m.kind == WHEELS)
    last = max(truth)
    return World(sc, seed, messages, truth, truth[first], first,
                 travelled[last] - travelled[first], odometry, gyro_errors)
