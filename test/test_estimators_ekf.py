"""The EKF: it learns the gyro's bias and scale factor, gates outliers, keeps P healthy."""

import math

from navkf_ros.core.estimators import EstimatorConfig, make_estimator
from navkf_ros.core.kinematics import inverse_kinematics, ticks_to_angle
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
from navkf_ros.sim.sensor_feed import SensorFeed
from navkf_ros.sim.simulator import OdometryErrorModel, RobotGeometry, RobotSimulator
import numpy as np
import pytest

GEOMETRY = RobotGeometry()
BIAS = math.radians(0.1)       # 360 deg/h
SCALE = 0.02
# The gyro of these tests is ten times worse than the data sheet's (BIAS): the filter is
# told so, as a user of such a gyro would set gyro_bias_std.
WIDE_BIAS_PRIOR = math.radians(0.5)
# A calibrated robot: the wheelbase is known to 0.1 %, so a turn tells the gyro's scale
# (and the base turns as it was calibrated: no skid-steer slip in its turns).
CALIBRATED = EstimatorConfig(wheelbase_scale_std=0.001, radius_scale_std=0.001,
                             gyro_scale_std=0.03, gyro_bias_std_rad_s=WIDE_BIAS_PRIOR,
                             ekf_turn_slip_std=0.001, ekf_wheelbase_walk_per_sqrt_rad=0.0)


def run(est, segments, gyro_errors, odometry=OdometryErrorModel.ideal(), seed=3,
        gyro_input='angle', disturb=None):
    """Drive ``segments`` of (seconds, v, w) through the simulator; 50/100 Hz inputs."""
    sim = RobotSimulator(GEOMETRY, errors=odometry, seed=seed)
    sensor = GyroSensorModel(gyro_errors, seed=seed + 1)
    # Wheel stamps 3 ms late: a misalignment of the two sensors the filter must live with.
    feed = SensorFeed(sim, [est], sensor, gyro_input, wheel_offset_s=0.02,
                      wheel_stamp_delay_s=0.003, wheel_disturbance=disturb)
    r, sep = GEOMETRY.wheel_radius_m, GEOMETRY.wheel_separation_m
    t_ms = 0
    for seconds, v, w in segments:
        sim.set_wheel_targets(*inverse_kinematics(v, w, r, sep))
        t_ms += 10 * int(round(seconds * 100))
        feed.run_until(t_ms / 1000.0)
    return sim


@pytest.mark.parametrize('gyro_input', ['angle', 'rate'])
def test_bias_is_learned_while_standing_still(gyro_input):
    """20 s at rest: the bias estimate lands within 3 sigma of the truth, sigma shrinks."""
    errors = GyroErrorModel(bias_rad_s=BIAS, bias_drift_rad_s_per_sqrt_s=0.0,
                            rate_noise_std_rad_s=math.radians(0.05), scale_factor_error=0.0)
    est = make_estimator('ekf', EstimatorConfig(gyro_input=gyro_input,
                                                gyro_bias_std_rad_s=WIDE_BIAS_PRIOR))
    run(est, [(20.0, 0.0, 0.0)], errors, gyro_input=gyro_input)
    stats = est.stats
    assert stats['zupt_updates'] >= 3   # one per ekf_max_window_s standing
    assert stats['gyro_bias_std_rad_s'] < 0.05 * BIAS
    assert abs(stats['gyro_bias_rad_s'] - BIAS) < 3.0 * stats['gyro_bias_std_rad_s']
    # Standing still, the heading did not run away with the bias (0.1 deg/s x 20 s = 2 deg).
    assert abs(est.pose.yaw) < math.radians(0.1)


def test_bias_and_scale_factor_are_learned_on_a_calibrated_robot():
    """Rest, then turns in place both ways: bias and scale factor converge to the truth."""
    errors = GyroErrorModel(bias_rad_s=BIAS, bias_drift_rad_s_per_sqrt_s=0.0,
                            rate_noise_std_rad_s=math.radians(0.05),
                            scale_factor_error=SCALE)
    est = make_estimator('ekf', CALIBRATED)
    turns = [(6.0, 0.0, 1.0), (1.0, 0.0, 0.0), (6.0, 0.0, -1.0), (1.0, 0.0, 0.0)] * 2
    sim = run(est, [(8.0, 0.0, 0.0)] + turns, errors)
    stats = est.stats
    assert abs(stats['gyro_bias_rad_s'] - BIAS) < 0.05 * BIAS
    assert stats['gyro_scale'] == pytest.approx(1.0 + SCALE, abs=0.002)
    assert stats['gyro_scale_std'] < 0.003
    # The heading stayed right through 24 rad of turning (a raw gyro is off by 2 %).
    assert abs(est.pose.yaw - sim.pose.yaw) < math.radians(0.5)


def test_wheel_diameter_ratio_is_learned_driving_straight():
    """With the bias known from a stop, a straight run tells the wheels' diameter ratio."""
    errors = GyroErrorModel.ideal()
    odometry = OdometryErrorModel(e_d=1.004, e_b=1.0, radius_scale=1.0,
                                  slip_variance_m2_per_m=0.0)
    est = make_estimator('ekf')
    sim = run(est, [(3.0, 0.0, 0.0), (20.0, 0.3, 0.0)], errors, odometry)
    assert est.stats['wheel_diameter_ratio'] == pytest.approx(1.004, abs=0.0005)
    # The robot curved (e_d) and the EKF followed it, the encoders alone would not.
    assert abs(est.pose.yaw - sim.pose.yaw) < math.radians(0.05)
    assert abs(sim.pose.yaw) > math.radians(5.0)


def test_a_wheel_slip_is_gated_and_does_not_turn_the_estimate():
    """A 0.5 rad spin of one wheel in one step is rejected by the Mahalanobis gate."""
    errors = GyroErrorModel(bias_rad_s=0.0, bias_drift_rad_s_per_sqrt_s=0.0,
                            rate_noise_std_rad_s=math.radians(0.05), scale_factor_error=0.0)

    def slip(t, left, right):
        return left, right + (0.5 if t > 6.0 else 0.0)

    est = make_estimator('ekf')
    sim = run(est, [(3.0, 0.0, 0.0), (6.0, 0.2, 0.0)], errors, disturb=slip)
    assert est.stats['gated'] >= 1
    assert abs(est.pose.yaw - sim.pose.yaw) < math.radians(0.1)
    enc = make_estimator('encoder')
    run(enc, [(3.0, 0.0, 0.0), (6.0, 0.2, 0.0)], errors, disturb=slip)
    assert abs(enc.pose.yaw - sim.pose.yaw) > math.radians(5.0)


def test_covariance_stays_symmetric_positive_and_consistent():
    """After a long mixed run P is symmetric PSD and the heading error is within 4 sigma."""
    errors = GyroErrorModel()
    odometry = OdometryErrorModel()
    est = make_estimator('ekf')
    segments = [(5.0, 0.0, 0.0)] + [(4.0, 0.25, 0.3), (2.0, 0.0, -0.8), (3.0, 0.3, 0.0)] * 4
    sim = run(est, segments, errors, odometry)
    p = est.covariance
    assert np.allclose(p, p.T, rtol=1e-9, atol=1e-15)
    assert np.linalg.eigvalsh(p).min() > -1e-12
    yaw_sigma = math.sqrt(est.pose_covariance[2][2])
    assert abs(est.pose.yaw - sim.pose.yaw) < 4.0 * yaw_sigma
    pos = np.array(est.pose_covariance)[:2, :2]
    err = np.array([est.pose.x - sim.pose.x, est.pose.y - sim.pose.y])
    assert float(err @ np.linalg.solve(pos, err)) < 16.0   # Mahalanobis, 2 dof


def turn_in_place(est, turn_rad, odometry, gyro_errors, seed):
    """Stand 2 s, turn with a trapezoidal rate (1 rad/s, 2 rad/s^2), stand 1 s."""
    sim = RobotSimulator(GEOMETRY, errors=odometry, seed=seed)
    # Wheels stamped when read: a wheel stamp later than the counts would be a real
    # misalignment of the two sensors, which a turn shows.
    feed = SensorFeed(sim, [est], GyroSensorModel(gyro_errors, seed=seed + 1),
                      wheel_offset_s=0.02)
    r, sep = GEOMETRY.wheel_radius_m, GEOMETRY.wheel_separation_m
    w_max, alpha, t_start = 1.0, 2.0, 2.0
    ramp_s = w_max / alpha
    turn_s = turn_rad / w_max + ramp_s
    for k in range(1, int(round((t_start + turn_s + 1.0) * 100)) + 1):
        t_s = k / 100.0
        tau = t_s - t_start
        w = w_max * min(1.0, tau / ramp_s, (turn_s - tau) / ramp_s) if 0 < tau < turn_s else 0.0
        sim.set_wheel_targets(*inverse_kinematics(0.0, w, r, sep))
        feed.run_until(t_s)
    return sim


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_one_turn_splits_a_scale_disagreement_by_the_priors(seed):
    """
    One 45 deg turn, gyro +2 %, wheelbase +1 %, equal 2 % priors: a split, not a swing.

    Only the ratio of the two scales is observable. The filter must find the ratio and
    share it between the gyro scale and the wheelbase by their priors (about half each),
    so that its heading is better than the raw gyro's. Scale Jacobians that lag the turn
    (linearised at the previous window's rate) put the gyro scale on the wrong side and
    the heading further off than the raw gyro.
    """
    odometry = OdometryErrorModel(e_d=1.0, e_b=1.01, radius_scale=0.998,
                                  slip_variance_m2_per_m=0.0)
    errors = GyroErrorModel(bias_rad_s=0.0, bias_drift_rad_s_per_sqrt_s=0.0,
                            rate_noise_std_rad_s=math.radians(0.05), scale_factor_error=SCALE)
    est = make_estimator('ekf', EstimatorConfig(gyro_scale_std=0.02, ekf_turn_slip_std=0.0,
                                                ekf_wheelbase_walk_per_sqrt_rad=0.0))
    assert est.config.wheelbase_scale_std == pytest.approx(0.02)
    sim = turn_in_place(est, math.pi / 4, odometry, errors, seed)
    stats = est.stats
    scale = stats['gyro_scale'] - 1.0
    true_ratio = (1.0 + SCALE) * odometry.radius_scale / odometry.e_b
    ratio = stats['gyro_scale'] / stats['wheelbase_scale']
    assert ratio == pytest.approx(true_ratio, abs=0.001)
    assert 0.25 * (ratio - 1.0) < scale < 0.75 * (ratio - 1.0)
    raw_gyro_error = SCALE * abs(sim.pose.yaw)
    assert abs(est.pose.yaw - sim.pose.yaw) < 0.85 * raw_gyro_error


def test_one_turn_tells_a_calibrated_robot_the_gyro_scale():
    """
    A spin-calibrated wheelbase (0.05 %): one 45 deg turn tells a 0.5 % gyro scale error.

    The comparison window is held open over the whole turn (one comparison, the
    quantisation of its two ends); the heading ends far better than the raw gyro's.
    """
    odometry = OdometryErrorModel(e_d=1.0, e_b=1.0, radius_scale=1.0,
                                  slip_variance_m2_per_m=0.0)
    errors = GyroErrorModel(bias_rad_s=0.0, bias_drift_rad_s_per_sqrt_s=0.0,
                            rate_noise_std_rad_s=math.radians(0.05), scale_factor_error=0.005)
    raw_gyro_error = 0.005 * math.pi / 4
    for seed in range(4):
        est = make_estimator('ekf', EstimatorConfig(wheelbase_scale_std=0.0005,
                                                    ekf_turn_slip_std=0.0005,
                                                    ekf_wheelbase_walk_per_sqrt_rad=0.0))
        sim = turn_in_place(est, math.pi / 4, odometry, errors, seed)
        assert est.stats['gyro_scale'] == pytest.approx(1.005, abs=0.0015)
        assert abs(est.pose.yaw - sim.pose.yaw) < 0.35 * raw_gyro_error
    # Uncalibrated (2 % wheelbase prior) the same turn is mostly the gyro's word.
    est = make_estimator('ekf')
    sim = turn_in_place(est, math.pi / 4, odometry, errors, 0)
    assert abs(est.pose.yaw - sim.pose.yaw) > 0.7 * raw_gyro_error


def test_max_window_must_not_be_shorter_than_the_window():
    """ekf_max_window_s below ekf_window_s is a configuration error naming both."""
    with pytest.raises(ValueError, match='ekf_max_window_s'):
        EstimatorConfig(ekf_window_s=0.5, ekf_max_window_s=0.25)


def test_a_stop_teaches_the_bias_also_when_the_gyro_comes_up_late():
    """
    Standing 2 s on the wheels alone, then 3 s with the gyro: the bias is learned.

    The window of the steps without the gyro is dropped at once, not held through the
    stop (which would leave the gyro's 3 s waiting for the stop to end).
    """
    errors = GyroErrorModel(bias_rad_s=BIAS, bias_drift_rad_s_per_sqrt_s=0.0,
                            rate_noise_std_rad_s=math.radians(0.05), scale_factor_error=0.0)
    sensor = GyroSensorModel(errors, seed=5)
    tpr = GEOMETRY.ticks_per_rev
    est = make_estimator('ekf', EstimatorConfig(gyro_bias_std_rad_s=WIDE_BIAS_PRIOR))
    for k in range(1, 501):                       # 5 s at 100 Hz, standing
        t_s = k / 100.0
        reading = sensor.sample(0.01, 0.0)
        if t_s > 2.0:
            est.update_gyro(t_s, yaw_rad=-reading.angle_rad)
        if k % 2 == 0:
            est.update_wheels(t_s + 0.003, ticks_to_angle(0, tpr), ticks_to_angle(0, tpr))
    # The stop's window closes when the robot drives off; here the 5 s cap closes it.
    for k in range(501, 800):
        t_s = k / 100.0
        est.update_gyro(t_s, yaw_rad=-sensor.sample(0.01, 0.0).angle_rad)
        if k % 2 == 0:
            est.update_wheels(t_s + 0.003, 0.0, 0.0)
    stats = est.stats
    assert stats['zupt_updates'] >= 1
    assert stats['gyro_bias_std_rad_s'] < 0.1 * BIAS
    assert abs(stats['gyro_bias_rad_s'] - BIAS) < 0.3 * BIAS
