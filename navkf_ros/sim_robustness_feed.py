"""
A robustness case as stamped message streams: the simulated world, its arrival orders.

:func:`simulate_world` drives the robot of a :class:`~navkf_ros.sim_robustness_scenarios.
RobustnessScenario` through the simulator core (motors, integer encoder counts) and the
CruizCore sensor model, at the case's rates, and returns every wheel and IMU message with
its stamp plus the true pose at each wheel stamp. The ground motion is integrated here
from the wheels' true rotation (true radii, slip noise), because a skid-steer base's
effective wheelbase changes with the yaw rate and a pushed robot yaws without its wheels;
the simulator's own pose knows neither.

:func:`arrival_order` gives the order the messages reach a node in (each stamp plus the
case's latency and a seeded jitter), and :func:`feed` hands them to estimators, either
as they arrive (dropping a message older than the last of its stream, as a node's stamp
guard does) or through the :class:`~navkf_ros.core.estimators.reorder.StampOrderBuffer`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import random
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

from navkf_ros.core.estimators import Estimator, EstimatorConfig
from navkf_ros.core.estimators.reorder import GYRO, Released, StampOrderBuffer, WHEELS
from navkf_ros.core.kinematics import integrate_arc, inverse_kinematics, Pose2D, ticks_to_angle
from navkf_ros.core.simulator import MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator
from navkf_ros.devices.cruizcore_emulator import GyroErrorModel, GyroSensorModel
from navkf_ros.sim_robustness_scenarios import COURSE, RobustnessScenario

FEEDS = ('stamp', 'arrival')
_MAX_WIDENING = 0.5


class Message(NamedTuple):
    """One stamped message: ``kind`` and ``a``, ``b`` as in :class:`Released`."""

    kind: str
    t_s: float
    a: Optional[float]
    b: Optional[float]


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
    latency_s: List[float]
    truth: Dict[float, Pose2D]
    start: Pose2D
    distance_m: float
    odometry: OdometryErrorModel
    gyro: GyroErrorModel


def draw_robot(seed: int, config: EstimatorConfig, imu_rate_hz: float = 100.0
               ) -> Tuple[OdometryErrorModel, GyroErrorModel]:
    """
    Draw a robot of the family: its errors from the priors ``config`` tells the filters.

    Wheel diameter ratio, wheelbase scale, radius scale, gyro bias and scale factor are
    Gaussian with the configured standard deviations; slip as configured; the gyro's
    drift and noise are the CruizCore figures, the noise per sample scaled to keep the
    angle random walk at ``imu_rate_hz``.
    """
    rng = random.Random(seed * 7907 + 17)
    radius_scale = 1.0 + rng.gauss(0.0, config.radius_scale_std)
    eta = rng.gauss(0.0, config.wheelbase_scale_std)
    odometry = OdometryErrorModel(
        e_d=1.0 + rng.gauss(0.0, config.wheel_diameter_ratio_std),
        e_b=(1.0 + eta) * radius_scale, radius_scale=radius_scale,
        slip_variance_m2_per_m=config.slip_variance_m2_per_m)
    base = GyroErrorModel()
    gyro = GyroErrorModel(
        bias_rad_s=rng.gauss(0.0, config.gyro_bias_std_rad_s),
        bias_drift_rad_s_per_sqrt_s=base.bias_drift_rad_s_per_sqrt_s,
        rate_noise_std_rad_s=base.rate_noise_std_rad_s * math.sqrt(imu_rate_hz / 100.0),
        scale_factor_error=rng.gauss(0.0, config.gyro_scale_std))
    return odometry, gyro


def _timeline(sc: RobustnessScenario) -> Tuple[List[Tuple[float, float, float, float]], float]:
    """Return ``[(t_end_s, v, w, extra_yaw_rate)]`` and the estimators' start time."""
    segments: List[Tuple[float, float, float, float]] = []
    t = 0.0
    if sc.start_slip_rad:
        t += sc.start_slip_s
        segments.append((t, 0.005 / sc.start_slip_s, 0.0, sc.start_slip_rad / sc.start_slip_s))
    if sc.still_start_s > 0.0:
        t += sc.still_start_s
        segments.append((t, 0.0, 0.0, 0.0))
        start = 0.0
    else:
        start = 0.0 if sc.start_slip_rad else sc.moving_start_s
    for i, (seconds, v, w) in enumerate(COURSE):
        if sc.stop_s and i == len(COURSE) // 2:
            t += sc.stop_s
            segments.append((t, 0.0, 0.0, 0.0))
        t += seconds
        segments.append((t, v, w, 0.0))
    return segments, start


def simulate_world(scenario: RobustnessScenario, seed: int,
                   config: EstimatorConfig = EstimatorConfig(),
                   geometry: RobotGeometry = RobotGeometry(),
                   motor: MotorModel = MotorModel()) -> World:
    """Simulate one run of ``scenario`` (see the module docstring); deterministic in seed."""
    sc = scenario
    odometry, gyro_errors = draw_robot(seed, config, sc.imu_rate_hz)
    sim = RobotSimulator(geometry, motor, OdometryErrorModel.ideal(), seed=seed)
    sensor = GyroSensorModel(gyro_errors, seed=seed + 7919)
    rng = random.Random(seed * 31 + 5)
    r_nom, b_nom = geometry.wheel_radius_m, geometry.wheel_separation_m
    tpr = geometry.ticks_per_rev
    r_left, r_right = odometry.true_wheel_radii_m(r_nom)
    b_true = b_nom * odometry.e_b
    slip_k = odometry.slip_variance_m2_per_m
    segments, start_s = _timeline(sc)
    end_s = segments[-1][0]
    bumps = sorted((rng.uniform(start_s + 2.0, end_s - 2.0), rng.randrange(2),
                    rng.randint(10, 40)) for _ in range(sc.bumps))
    offsets = [0, 0]
    imu_ms = 1000.0 / sc.imu_rate_hz
    wheel_ms = 1000.0 / sc.wheel_rate_hz
    start_ms = int(round(start_s * 1000.0))
    next_imu = 0
    next_wheel = 0
    t_imu = _grid(start_ms, 0.0, imu_ms, 0)
    t_wheel = _grid(start_ms, sc.wheel_offset_s * 1000.0, wheel_ms, 0)
    pose = Pose2D(0.0, 0.0, 0.0)
    prev_left, prev_right = sim.wheel_angles_rad
    yaw_at_imu = 0.0
    last_imu_ms: Optional[int] = None
    messages: List[Message] = []
    latency: List[float] = []
    truth: Dict[float, Pose2D] = {}
    start_pose: Optional[Pose2D] = None
    distance = 0.0
    seg = 0
    extra_rate = 0.0
    end_ms = int(round(end_s * 1000.0))
    for t_ms in range(1, end_ms + 1):
        t_s = t_ms / 1000.0
        while seg < len(segments) and t_s > segments[seg][0] + 1e-9:
            seg += 1
        if seg < len(segments):
            _, v, w, extra_rate = segments[seg]
            sim.set_wheel_targets(*inverse_kinematics(v, w, r_nom, b_nom))
        sim.advance_steps(1)
        left, right = sim.wheel_angles_rad
        travel_l = r_left * (left - prev_left)
        travel_r = r_right * (right - prev_right)
        prev_left, prev_right = left, right
        if slip_k > 0.0:
            travel_l += math.sqrt(slip_k * abs(travel_l)) * rng.gauss(0.0, 1.0)
            travel_r += math.sqrt(slip_k * abs(travel_r)) * rng.gauss(0.0, 1.0)
        dyaw = (travel_r - travel_l) / b_true
        if sc.skid_widening or sc.skid_widening_per_rad_s:
            widen = sc.skid_widening + sc.skid_widening_per_rad_s * abs(dyaw) * 1000.0
            dyaw /= 1.0 + min(_MAX_WIDENING, widen)
        dyaw += extra_rate * 0.001
        ds = 0.5 * (travel_l + travel_r)
        pose = integrate_arc(pose, ds, dyaw)
        if start_pose is not None:
            distance += abs(ds)
        while bumps and bumps[0][0] <= t_s:
            _, wheel, counts = bumps.pop(0)
            offsets[wheel] += counts
        if t_ms == t_imu:
            if last_imu_ms is not None:
                dt = (t_ms - last_imu_ms) / 1000.0
                reading = sensor.sample(dt, (pose.yaw - yaw_at_imu) / dt)
                # The device is clockwise positive; the driver negates (invert=true).
                messages.append(Message(GYRO, t_s, -reading.angle_rad, -reading.rate_rad_s))
                latency.append(sc.imu_latency_s)
            last_imu_ms = t_ms
            yaw_at_imu = pose.yaw
            next_imu += 1
            t_imu = _grid(start_ms, 0.0, imu_ms, next_imu)
        if t_ms == t_wheel:
            counts = sim.encoder_counts
            messages.append(Message(WHEELS, t_s, ticks_to_angle(counts[0] + offsets[0], tpr),
                                    ticks_to_angle(counts[1] + offsets[1], tpr)))
            latency.append(0.0)
            truth[t_s] = pose
            if start_pose is None:
                start_pose = pose
            next_wheel += 1
            t_wheel = _grid(start_ms, sc.wheel_offset_s * 1000.0, wheel_ms, next_wheel)
    assert start_pose is not None
    return World(sc, seed, messages, latency, truth, start_pose, distance, odometry,
                 gyro_errors)


def _grid(start_ms: int, offset_ms: float, period_ms: float, k: int) -> int:
    """Return the k-th sample time of a stream on the 1 ms grid (never before 1 ms)."""
    return max(1, start_ms + int(round(offset_ms + k * period_ms)))


def arrival_order(world: World, order_seed: int,
                  extra_jitter_s: float = 0.0) -> List[Message]:
    """
    Return the messages in the order they arrive at a node.

    Arrival = stamp + the case's latency of the stream + uniform jitter in
    ``[0, arrival_jitter_s + extra_jitter_s]`` drawn with ``order_seed``.
    """
    rng = random.Random(order_seed * 104729 + world.seed)
    jitter = world.scenario.arrival_jitter_s + extra_jitter_s
    keyed = [(m.t_s + lat + rng.uniform(0.0, jitter), i)
             for i, (m, lat) in enumerate(zip(world.messages, world.latency_s))]
    keyed.sort()
    return [world.messages[i] for _, i in keyed]


class Output(NamedTuple):
    """An estimator's pose right after a wheel update that advanced it."""

    t_s: float
    pose: Pose2D


def feed(estimators: Dict[str, Estimator], messages: Sequence[Message], how: str = 'stamp',
         buffer: Optional[StampOrderBuffer] = None, record: bool = True
         ) -> Dict[str, List[Output]]:
    """
    Hand ``messages`` (in arrival order) to every estimator; return their outputs.

    ``how='stamp'``: through a :class:`StampOrderBuffer` (``buffer``, or a default one);
    ``'arrival'``: as they arrive, a message not newer than the last of its stream
    dropped. ``record`` keeps each estimator's pose after every wheel update.
    """
    if how not in FEEDS:
        raise ValueError(f'how must be one of {FEEDS}, got {how!r}')
    outputs: Dict[str, List[Output]] = {name: [] for name in estimators}
    items = list(estimators.items())

    def deliver(m: Released) -> None:
        if m.kind == GYRO:
            for _, est in items:
                est.update_gyro(m.t_s, yaw_rad=m.a, yaw_rate_rad_s=m.b)
            return
        for name, est in items:
            if est.update_wheels(m.t_s, m.a, m.b) and record:
                outputs[name].append(Output(m.t_s, est.pose))

    if how == 'stamp':
        buf = buffer if buffer is not None else StampOrderBuffer()
        for m in messages:
            push = buf.push_gyro if m.kind == GYRO else buf.push_wheels
            for r in push(m.t_s, m.a, m.b):
                deliver(r)
        for r in buf.flush():
            deliver(r)
        return outputs
    last: Dict[str, float] = {}
    for m in messages:
        if m.t_s <= last.get(m.kind, -math.inf):
            continue
        last[m.kind] = m.t_s
        deliver(Released(*m))
    return outputs
