"""
The closed loop of the tracking benchmarks: controller core, simulator, wheels, estimator.

:class:`ClosedLoop` runs a :class:`~navkf_ros.core.controller.tracker.PathTracker` at the
control rate on the simulator, with the board's wheels
(:class:`navkf_ros.bench.board_wheels.BoardWheels`) and the pose it is given: the truth
or an estimate (:class:`EstimatedPose`) from simulated encoders and gyro. Used by
``navkf_bench tracking`` and its turning grid (:mod:`navkf_ros.bench.turning_grid`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Tuple

from navkf_ros.bench.board_wheels import BoardWheels
from navkf_ros.core.controller.tracker import PathTracker, Phase, TrackerStatus
from navkf_ros.core.estimators import make_estimator
from navkf_ros.core.kinematics import forward_kinematics, inverse_kinematics, Pose2D
from navkf_ros.sim.gyro_model import GyroSensorModel
from navkf_ros.sim.sensor_feed import SensorFeed
from navkf_ros.sim.simulator import RobotGeometry, RobotSimulator

POSE_SOURCES = ('truth', 'ekf', 'kf', 'gyrodometry', 'gyro', 'encoder')
SENSOR_TICK_S = 0.01   # the gyro's 100 Hz; the wheels are read every second tick (50 Hz)
STAND_S = 10.0         # standing still with the estimator running before the goal


class EstimatedPose:
    """
    An estimator (``ekf`` by default) fed with the simulator's encoders and a gyro.

    Call :meth:`tick` after each :data:`SENSOR_TICK_S` of simulation: the gyro is read
    every tick, the encoders every second one (the robot's 100 Hz and 50 Hz).
    """

    def __init__(self, sim: RobotSimulator, seed: int, mode: str = 'ekf') -> None:
        self._sim = sim
        self.estimator = make_estimator(mode)
        self.estimator.reset(sim.pose, sim.time_s)
        self._feed = SensorFeed(sim, [self.estimator], GyroSensorModel(seed=seed + 1),
                                gyro_period_s=SENSOR_TICK_S, wheel_period_s=2 * SENSOR_TICK_S)
        self.tick()

    def tick(self) -> None:
        """Feed the samples due at the simulator's time."""
        self._feed.run_until(self._sim.time_s)

    @property
    def pose(self) -> Pose2D:
        """Return the estimate."""
        return self.estimator.pose

    @property
    def twist(self) -> Tuple[float, float]:
        """Return the estimated (v, w)."""
        return self.estimator.twist


@dataclass
class Sample:
    """One control period of a closed-loop run."""

    t_s: float
    true_pose: Pose2D
    pose: Pose2D
    body_v_m_s: float
    body_w_rad_s: float
    remaining_m: float
    status: TrackerStatus


class ClosedLoop:
    """
    The tracker driving the simulator at the control rate, with a chosen pose source.

    Parameters
    ----------
    tracker
        The controller.
    start
        Initial true pose (the estimator starts there too).
    pose_source
        ``'truth'`` or ``'ekf'``.
    control_rate_hz
        Control rate; 100 Hz must be a whole multiple of it (10, 20, 25, 50 Hz).
    step_s
        Simulator integration step.
    seed
        Seed of the simulator's slip noise and of the gyro.
    stand_s
        With an estimator as the pose source: how long the robot stands still, the
        estimator fed, before :attr:`time_s` is handed to the caller (ignored with the
        true pose). See the module docstring.
    wheels
        ``'pid'`` (default): the commands go through the board's firmware PID
        (:class:`navkf_ros.bench.board_wheels.BoardWheels`); ``'ideal'``: straight to
        the simulator's wheels.

    """

    def __init__(self, tracker: PathTracker, start: Pose2D, pose_source: str = 'truth',
                 control_rate_hz: float = 20.0, step_s: float = 0.002, seed: int = 0,
                 stand_s: float = STAND_S, wheels: str = 'pid') -> None:
        if pose_source not in POSE_SOURCES:
            raise ValueError(f'pose_source must be one of {POSE_SOURCES}, got {pose_source!r}')
        if not (math.isfinite(stand_s) and stand_s >= 0.0):
            raise ValueError(f'stand_s must be >= 0, got {stand_s!r}')
        ticks = round(1.0 / (SENSOR_TICK_S * control_rate_hz))
        if ticks < 1 or abs(ticks * SENSOR_TICK_S * control_rate_hz - 1.0) > 1e-9:
            raise ValueError(f'control_rate_hz must divide 100 Hz, got {control_rate_hz!r}')
        self.tracker = tracker
        self.geometry = RobotGeometry()
        self.sim = RobotSimulator(geometry=self.geometry, seed=seed, step_s=step_s,
                                  initial_pose=start)
        self._ticks_per_control = ticks
        self.wheels = BoardWheels(self.sim, wheels)
        self.control_period_s = ticks * SENSOR_TICK_S
        self._ekf = EstimatedPose(self.sim, seed, pose_source) if pose_source != 'truth' \
            else None
        if self._ekf is not None:
            for _ in range(round(stand_s / SENSOR_TICK_S)):
                self.wheels.advance(SENSOR_TICK_S)
                self._ekf.tick()
        self.samples: List[Sample] = []

    @property
    def time_s(self) -> float:
        """Return the simulated time [s]."""
        return self.sim.time_s

    @property
    def pose(self) -> Pose2D:
        """Return the pose the controller is given."""
        return self._ekf.pose if self._ekf is not None else self.sim.pose

    @property
    def twist(self) -> Tuple[float, float]:
        """Return the twist the controller is given."""
        return self._ekf.twist if self._ekf is not None else self.sim.twist

    def step(self) -> Tuple[float, float]:
        """One control period: compute, command the wheels, advance; return (v, w)."""
        geo = self.geometry
        v, w = self.tracker.compute(self.pose, self.twist, self.time_s)
        left, right = inverse_kinematics(v, w, geo.wheel_radius_m, geo.wheel_separation_m)
        self.wheels.command(left, right)
        for _ in range(self._ticks_per_control):
            self.wheels.advance(SENSOR_TICK_S)
            if self._ekf is not None:
                self._ekf.tick()
        body_v, body_w = forward_kinematics(*self.sim.wheel_speeds_rad_s,
                                            geo.wheel_radius_m, geo.wheel_separation_m)
        debug = self.tracker.debug
        remaining = debug.remaining_m if debug is not None and debug.phase in (
            Phase.TRACK, Phase.ROTATE_TO_PATH) else 0.0
        self.samples.append(Sample(self.time_s, self.sim.pose, self.pose, body_v, body_w,
                                   remaining, self.tracker.status))
        return v, w

    def run_for(self, duration_s: float) -> None:
        """Run for ``duration_s`` whatever the status."""
        end = self.time_s + duration_s - 1e-9
        while self.time_s < end:
            self.step()

    def run_until_done(self, max_time_s: float = 600.0) -> TrackerStatus:
        """Run until the goal is no longer executing (or ``max_time_s`` more passed)."""
        end = self.time_s + max_time_s
        while self.tracker.status is TrackerStatus.EXECUTING and self.time_s < end:
            self.step()
        return self.tracker.status
