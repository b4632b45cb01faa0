"""
The EKF as the controller's pose source, in closed loop on the simulator (no rclpy).

Regression: the tracking benchmark sent the goal with the estimator's first reading. The
EKF never stood still, so its gyro bias was only known to the 0.5 deg/s prior, and on a
straight run at constant speed a bias and the wheels' diameter ratio are one observable:
the filter put part of the encoders' E_d drift into the bias, its heading wandered by
degrees, and jumped back (tens of cm through the lever of the run) when the robot slowed
for the goal; the controller chased the jumps and aborted. On the robot ``ekf_node``
runs from bring-up and the robot stands before its first goal; the benchmark now does
the same.
"""

import math

from navkf_ros.bench.closed_loop import ClosedLoop, EstimatedPose
from navkf_ros.bench.tracking import scenarios
from navkf_ros.core.controller import PathTracker, TrackerConfig, TrackerStatus
from navkf_ros.core.kinematics import angle_diff, inverse_kinematics
from navkf_ros.sim.simulator import RobotGeometry, RobotSimulator
import pytest

DEG = math.pi / 180.0
SENSOR_TICK_S = 0.01


def closed_loop_errors(name):
    """Run ``name`` with the ekf pose; return the status and (dx, dy, dyaw) per period."""
    scenario = scenarios()[name]
    loop = ClosedLoop(PathTracker(TrackerConfig()), scenario.start, 'ekf')
    if scenario.goal is not None:
        loop.tracker.set_goal(scenario.goal, loop.pose, loop.time_s)
    else:
        loop.tracker.set_plan(scenario.waypoints, loop.pose, loop.time_s,
                              scenario.goal_yaw_rad)
    status = loop.run_until_done(150.0)
    errors = [(s.pose.x - s.true_pose.x, s.pose.y - s.true_pose.y,
               angle_diff(s.pose.yaw, s.true_pose.yaw)) for s in loop.samples]
    return status, errors


@pytest.mark.timeout(60)
@pytest.mark.parametrize('name, max_xy_m, max_yaw_rad', [
    ('paper_1', 0.04, 0.25 * DEG),
    # Four quarter turns: the gyro's 0.5 % scale factor (1.8 deg over 360 deg) cannot be
    # told from the wheelbase's 1 %, and the priors trust the gyro; a raw gyro is as far.
    ('square', 0.12, 2.0 * DEG),
])
def test_ekf_estimate_stays_close_to_the_truth_and_smooth(name, max_xy_m, max_yaw_rad):
    """The goal is reached, the estimate stays near the truth and never jumps."""
    status, errors = closed_loop_errors(name)
    assert status is TrackerStatus.SUCCEEDED
    assert max(math.hypot(dx, dy) for dx, dy, _ in errors) < max_xy_m
    assert max(abs(dyaw) for _, _, dyaw in errors) < max_yaw_rad
    # From one control period to the next the estimate's error changes by what the
    # robot moves between the newest wheel reading and the control tick (at most 10 ms:
    # 3 mm, or 0.3 deg turning in place), not by centimetres or degrees.
    steps = [(math.hypot(b[0] - a[0], b[1] - a[1]), abs(b[2] - a[2]))
             for a, b in zip(errors, errors[1:])]
    assert max(s[0] for s in steps) < 0.01
    assert max(s[1] for s in steps) < 0.5 * DEG


def drive_straight(stand_s, drive_s=30.0, speed_m_s=0.3, seed=4):
    """Stand, then drive the wheels straight (open loop); yield (yaw error, yaw std)."""
    geo = RobotGeometry()
    sim = RobotSimulator(geometry=geo, seed=seed, step_s=0.002)
    source = EstimatedPose(sim, seed)
    for _ in range(round(stand_s / SENSOR_TICK_S)):
        sim.advance(SENSOR_TICK_S)
        source.tick()
    sim.set_wheel_targets(*inverse_kinematics(speed_m_s, 0.0, geo.wheel_radius_m,
                                              geo.wheel_separation_m))
    for _ in range(round(drive_s / SENSOR_TICK_S)):
        sim.advance(SENSOR_TICK_S)
        source.tick()
        est = source.estimator
        yield (angle_diff(est.pose.yaw, sim.pose.yaw),
               math.sqrt(est.pose_covariance[2][2]))


@pytest.mark.timeout(60)
def test_a_stop_before_driving_gives_the_bias_and_a_straight_heading():
    """After 2 s standing, 9 m straight: the heading stays within 0.2 deg of the truth."""
    worst = max(abs(err) for err, _ in drive_straight(2.0))
    assert worst < 0.2 * DEG


@pytest.mark.timeout(60)
def test_without_a_stop_the_heading_error_stays_inside_its_covariance():
    """
    Driving off at once the bias is unknown: the heading may be off, but P says so.

    The honest limit behind the regression above: the error is larger than after a stop
    (bias and E_d cannot be told apart at constant speed), and the covariance covers it.
    """
    samples = list(drive_straight(0.0))
    # 0.02 deg: what the encoders' first heading steps carry before the gyro's track
    # covers a wheel interval (the covariance starts at zero).
    assert all(abs(err) <= 3.0 * std + 0.02 * DEG for err, std in samples)
    # It knows that it does not know: the yaw std grows along the run (by tenths of a
    # degree: the bias prior is the data sheet's 30 deg/h, issue 17; it was 0.5 deg/s).
    assert max(std for _, std in samples) > 0.1 * DEG
