"""
Calibration runs on the simulator, for the pure calibration tests (no ROS).

:func:`run_script` drives a :class:`MotionScript` on a :class:`RobotSimulator` (through a
wiring layer if given) by the encoder counts the board would read, at a fixed control
period, and integrates the gyro's readings as ``gyro_driver`` does (sign inverted to
REP 103); it returns the true and odometry end poses and the gyro's turn.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from navkf_ros.core.calibration.motion import MotionScript
from navkf_ros.core.kinematics import Pose2D, ticks_to_angle
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
from navkf_ros.sim.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)

GEOMETRY = RobotGeometry()


@dataclass
class RunResult:
    """The end of a run: true pose, odometry pose, the gyro's turn and the duration."""

    true_pose: Pose2D
    odometry_pose: Pose2D
    gyro_turn_rad: float
    duration_s: float


def make_sim(e_d=1.0, e_b=1.0, radius_scale=1.0, slip=0.0, seed=1):
    """Return a simulator with these odometry errors (default: a perfect robot)."""
    errors = OdometryErrorModel(e_d=e_d, e_b=e_b, radius_scale=radius_scale,
                                slip_variance_m2_per_m=slip)
    return RobotSimulator(GEOMETRY, MotorModel(), errors, seed=seed, step_s=0.001)


def run_script(sim, segments, gyro_errors=GyroErrorModel.ideal(), plant=None,
               period_s=0.01, limits=None, timeout_s=600.0, gyro_seed=3):
    """Run ``segments`` by the encoders; return a :class:`RunResult` (see the module)."""
    plant = plant or sim
    kwargs = {} if limits is None else {'limits': limits}
    script = MotionScript(segments, GEOMETRY.wheel_radius_m, GEOMETRY.wheel_separation_m,
                          **kwargs)
    gyro = GyroSensorModel(gyro_errors, seed=gyro_seed)
    gyro_turn = 0.0
    t = 0.0
    while t < timeout_s:
        left, right = plant.encoder_counts
        command = script.step(t, ticks_to_angle(left, GEOMETRY.ticks_per_rev),
                              ticks_to_angle(right, GEOMETRY.ticks_per_rev))
        if command is None:
            break
        plant.set_wheel_targets(*command)
        yaw0 = sim.pose.yaw
        sim.advance(period_s)
        rate = (sim.pose.yaw - yaw0) / period_s
        gyro_turn += -gyro.sample(period_s, rate).rate_rad_s * period_s
        t += period_s
    else:
        raise AssertionError(f'the script did not end in {timeout_s} s')
    return RunResult(sim.pose, script.odometry.pose, gyro_turn, t)


def relative_error(value, truth):
    """Return ``|value / truth - 1|``."""
    return abs(value / truth - 1.0)


TWO_PI = 2.0 * math.pi
