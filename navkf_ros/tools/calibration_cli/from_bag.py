"""
``navkf_setup spin`` and ``umbmark`` from recorded runs (``--bag``): no robot needed.

A user who already drove the tests (or any run of the same shape) and recorded
``joint_states`` and the IMU calibrates from the bags (:mod:`navkf_ros.tools.bag_io`;
rosbag2 MCAP / sqlite3 or ROS 1, the topics and joints found as ``navkf_replay`` finds
them); the floor measurements are still typed in (or given as for a live run).

* :func:`recorded_spin`: a spin in place: the odometry's turn from the first to the last
  wheel angles, ``r ((R1 - R0) - (L1 - L0)) / b`` with the params' geometry (as the live
  test's odometry: nominal radius and separation), the gyro's turn over the bag (its
  unwrapped orientation, or its integrated rate without one) and the bias measured while
  the wheels stood still before the motion.
* :func:`recorded_square`: one UMBmark square: the end pose the encoder odometry
  (the package's ``encoder`` estimator, :mod:`navkf_ros.tools.replay_run`) gives, and
  the direction from the sign of its turn (clockwise: negative).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional, Tuple

from navkf_ros.core.calibration.gyro import stamps_period_s, still_gyro, StillGyro
from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.core.kinematics import angle_diff
from navkf_ros.tools.bag_io import read_run, RecordedRun
from navkf_ros.tools.replay_run import motion_start, order_streams, replay, Streams

#: The still window ends this long before the wheels first turn [s].
STILL_MARGIN_S = 0.2
#: Fewer still gyro samples than this give no bias.
STILL_MIN_SAMPLES = 10


@dataclass
class RecordedTurn:
    """What a spin in a bag gives (the gyro's figures None without an IMU)."""

    odometry_turn_rad: float
    gyro_turn_rad: Optional[float]
    bias_rad_s: float
    duration_s: float
    still: Optional[StillGyro]
    source: str


def _streams(path: str, robot: Any) -> Tuple[RecordedRun, Streams]:
    run = read_run(path, robot.left_joint, robot.right_joint, 'auto', find_joints=True)
    streams = order_streams(run)
    return run, streams


def _motion_start(streams: Streams) -> float:
    start = motion_start(streams.wheels)
    if start is None:
        raise ValueError('the wheels never turned in this bag: no run to calibrate from')
    return start


def recorded_spin(path: str, robot: Any) -> RecordedTurn:
    """Return the odometry's and the gyro's turn of a recorded spin (see the module)."""
    run, streams = _streams(path, robot)
    first, last = streams.wheels[0], streams.wheels[-1]
    turn = robot.wheel_radius_m * ((last.right_rad - first.right_rad)
                                   - (last.left_rad - first.left_rad)) \
        / robot.wheel_separation_m
    start = _motion_start(streams)
    gyro = streams.gyro
    if len(gyro) < 2:
        return RecordedTurn(turn, None, 0.0, 0.0, None, path)
    if all(s.yaw_rad is not None for s in gyro):
        gyro_turn = sum(angle_diff(b.yaw_rad, a.yaw_rad) for a, b in zip(gyro, gyro[1:]))
    else:
        gyro_turn = sum(0.5 * (a.rate_rad_s + b.rate_rad_s) * (b.t_s - a.t_s)
                        for a, b in zip(gyro, gyro[1:]))
    still_samples = [s for s in gyro if s.t_s < start - STILL_MARGIN_S]
    still = None
    period = stamps_period_s([s.t_s for s in still_samples])
    if period is not None and len(still_samples) >= STILL_MIN_SAMPLES:
        still = still_gyro([s.rate_rad_s for s in still_samples], period)
    return RecordedTurn(turn, gyro_turn, still.bias_rad_s if still else 0.0,
                        gyro[-1].t_s - gyro[0].t_s, still, path)


def recorded_square(path: str, robot: Any) -> Tuple[bool, float, float]:
    """Return ``(clockwise, x, y)``: a recorded square's direction and odometry end [m]."""
    _, streams = _streams(path, robot)
    _motion_start(streams)
    config = EstimatorConfig(wheel_radius_m=robot.wheel_radius_m,
                             wheel_separation_m=robot.wheel_separation_m)
    result = replay(streams, config, modes=('encoder',))
    track = result.estimates['encoder'].track
    turn = sum(angle_diff(b[3], a[3]) for a, b in zip(track, track[1:]))
    if abs(turn) < 0.5 * math.pi:
        raise ValueError(f'{path}: the robot turned {math.degrees(turn):.0f} deg: not a '
                         'square run (about 360 deg either way)')
    end = track[-1]
    return turn < 0.0, end[1], end[2]
