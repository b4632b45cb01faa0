"""Every estimator on exact cases (straight line, circle, turn in place) and the interface."""

import math

from navkf_ros.core.estimators import (
    EstimatorConfig, EstimatorInputError, ESTIMATORS, make_estimator, OutOfOrderError)
from navkf_ros.core.kinematics import (
    integrate_midpoint, inverse_kinematics, Pose2D, wheel_travel_to_body, wrap_angle)
import numpy as np
import pytest

CONFIG = EstimatorConfig()
R = CONFIG.wheel_radius_m
L = CONFIG.wheel_separation_m
DT = 0.02
MODES = list(ESTIMATORS)


class Feeder:
    """
    Feed an estimator constant twists: wheels at 50 Hz, a perfect gyro at 100 Hz.

    Exact kinematics, not :class:`navkf_ros.sim.sensor_feed.SensorFeed`: these cases
    compare with the closed-form truth to 1e-6, which the simulator's integer encoder
    counts, motor lag and quantised gyro would not allow.
    """

    def __init__(self, est, gyro='angle', start=Pose2D(0.0, 0.0, 0.0)):
        self.est = est
        self.gyro = gyro
        self.truth = start
        self.t = 0.0
        self.left = self.right = 0.0
        self.yaw_g = start.yaw
        est.reset(start)
        est.update_gyro(0.0, yaw_rad=start.yaw, yaw_rate_rad_s=0.0)
        est.update_wheels(0.0, 0.0, 0.0)

    def drive(self, v, w, seconds, gyro_on=True):
        """Drive at (v, w) for ``seconds``; return the true pose from the kinematics."""
        wl, wr = inverse_kinematics(v, w, R, L)
        for _ in range(int(round(seconds / DT))):
            for _half in range(2):
                self.t += 0.5 * DT
                self.yaw_g += w * 0.5 * DT
                if gyro_on:
                    self.est.update_gyro(self.t, yaw_rad=wrap_angle(self.yaw_g),
                                         yaw_rate_rad_s=w)
            self.left += wl * DT
            self.right += wr * DT
            self.est.update_wheels(self.t, self.left, self.right)
            ds, dyaw = wheel_travel_to_body(R * wl * DT, R * wr * DT, L)
            self.truth = integrate_midpoint(self.truth, ds, dyaw)
        return self.truth


def drive(est, v, w, seconds, gyro='angle', start=Pose2D(0.0, 0.0, 0.0)):
    """Drive a fresh estimator at a constant twist; return the true pose."""
    return Feeder(est, gyro, start).drive(v, w, seconds)


def assert_pose_close(pose, truth, tol_m=1e-6, tol_rad=1e-6):
    assert pose.x == pytest.approx(truth.x, abs=tol_m)
    assert pose.y == pytest.approx(truth.y, abs=tol_m)
    assert pose.yaw == pytest.approx(truth.yaw, abs=tol_rad)


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('gyro', ['angle', 'rate'])
def test_straight_line(mode, gyro):
    """Straight at 0.3 m/s for 10 s: 3 m along x, no yaw, forward speed 0.3 m/s."""
    est = make_estimator(mode, EstimatorConfig(gyro_input=gyro))
    truth = drive(est, 0.3, 0.0, 10.0, gyro)
    assert truth.x == pytest.approx(3.0)
    assert_pose_close(est.pose, truth)
    v, w = est.twist
    assert v == pytest.approx(0.3) and w == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('gyro', ['angle', 'rate'])
def test_circle_matches_the_kinematics(mode, gyro):
    """A full circle (0.2 m/s, radius 0.5 m), the gyro wrapping at +-pi, ends where it began."""
    w = 0.4
    seconds = 2.0 * math.pi / w
    est = make_estimator(mode, EstimatorConfig(gyro_input=gyro))
    truth = drive(est, 0.2, w, seconds, gyro)
    assert_pose_close(est.pose, truth, tol_m=1e-4, tol_rad=1e-4)
    assert math.hypot(est.pose.x, est.pose.y) < 2e-3
    assert est.pose.yaw == pytest.approx(2.0 * math.pi, abs=5e-3)   # continuous, not wrapped
    assert est.twist[1] == pytest.approx(w, rel=1e-3)


@pytest.mark.parametrize('mode', MODES)
def test_turn_in_place(mode):
    """Turning in place by 90 deg leaves x, y alone; the twist is (0, w)."""
    est = make_estimator(mode)
    start = Pose2D(1.0, -2.0, 0.5)
    truth = drive(est, 0.0, -math.pi / 8.0, 4.0, start=start)
    assert truth.yaw == pytest.approx(0.5 - math.pi / 2.0)
    assert_pose_close(est.pose, truth, tol_m=1e-9, tol_rad=1e-6)
    assert est.twist[0] == pytest.approx(0.0, abs=1e-12)
    assert est.twist[1] == pytest.approx(-math.pi / 8.0)


@pytest.mark.parametrize('mode', MODES)
def test_covariances_are_symmetric_psd_and_grow_with_distance(mode):
    """Pose covariance: symmetric, PSD, larger after 4 m than after 1 m."""
    est = make_estimator(mode)
    feeder = Feeder(est)
    feeder.drive(0.3, 0.1, 1.0 / 0.3)
    small = np.array(est.pose_covariance)
    feeder.drive(0.3, 0.1, 3.0 / 0.3)
    big = np.array(est.pose_covariance)
    for cov in (small, big):
        assert cov.shape == (3, 3)
        assert np.allclose(cov, cov.T, atol=1e-15)
        assert np.linalg.eigvalsh(cov).min() > -1e-15
    assert big[0, 0] + big[1, 1] > small[0, 0] + small[1, 1] > 0.0
    twist = np.array(est.twist_covariance)
    assert twist.shape == (2, 2) and twist[0, 0] > 0.0 and twist[1, 1] > 0.0


@pytest.mark.parametrize('mode', MODES)
def test_inputs_are_checked(mode):
    """Reject NaN and out-of-order samples with typed errors, changing nothing."""
    est = make_estimator(mode)
    est.update_gyro(0.0, yaw_rad=0.0)
    est.update_wheels(0.0, 0.0, 0.0)
    est.update_wheels(0.1, 1.0, 1.0)
    before = est.pose
    with pytest.raises(EstimatorInputError):
        est.update_wheels(0.2, float('nan'), 1.0)
    with pytest.raises(EstimatorInputError):
        est.update_gyro(0.2, yaw_rad=float('inf'))
    with pytest.raises(OutOfOrderError):
        est.update_wheels(0.1, 2.0, 2.0)
    with pytest.raises(OutOfOrderError):
        est.update_gyro(0.0, yaw_rad=0.0)
    with pytest.raises(EstimatorInputError):
        est.update_gyro(0.3)   # the configured input (angle) is missing
    assert est.pose == before
    assert est.stats['wheel_updates'] == 1


@pytest.mark.parametrize('mode', MODES)
def test_set_pose_and_reset(mode):
    """set_pose moves the estimate and takes the covariance; reset starts over."""
    est = make_estimator(mode)
    drive(est, 0.3, 0.2, 2.0)
    assert est.stats['wheel_updates'] == 100
    cov = [[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]]
    est.set_pose(Pose2D(5.0, 6.0, 1.0), cov)
    assert est.pose == Pose2D(5.0, 6.0, 1.0)
    assert np.allclose(est.pose_covariance, cov)
    est.reset()
    assert est.pose == Pose2D(0.0, 0.0, 0.0)
    assert np.allclose(est.pose_covariance, 0.0)
    assert est.stats['wheel_updates'] == 0
    with pytest.raises(EstimatorInputError):
        est.set_pose(Pose2D(0.0, float('nan'), 0.0))


@pytest.mark.parametrize('mode', ['gyro', 'gyrodometry', 'kf', 'ekf'])
def test_gyro_gap_falls_back_to_encoders_and_recovers(mode):
    """Without gyro samples the heading comes from the encoders; the gyro is taken back."""
    est = make_estimator(mode)
    feeder = Feeder(est)
    feeder.drive(0.2, 0.3, 2.0)
    assert est.stats['gyro_in_use']
    truth = feeder.drive(0.2, 0.3, 2.0, gyro_on=False)
    # The gap: the encoders alone, which here are exact.
    assert not est.stats['gyro_in_use'] and est.stats['gyro_fallback_steps'] > 50
    assert est.pose.yaw == pytest.approx(truth.yaw, abs=1e-6)
    truth = feeder.drive(0.0, 0.5, 1.0)
    assert est.stats['gyro_in_use']
    assert est.pose.yaw == pytest.approx(truth.yaw, abs=1e-3)


@pytest.mark.parametrize('mode', ['gyro', 'ekf'])
def test_gyro_heading_wins_over_a_wheel_slip(mode):
    """One wheel slips (spins 0.5 rad extra in one step): gyro-based headings ignore it."""
    est = make_estimator(mode)
    est.update_gyro(0.0, yaw_rad=0.0)
    est.update_wheels(0.0, 0.0, 0.0)
    wl, wr = inverse_kinematics(0.2, 0.0, R, L)
    extra = 0.0
    for k in range(1, 200):
        t = k * DT
        est.update_gyro(t - 0.5 * DT, yaw_rad=0.0)
        est.update_gyro(t, yaw_rad=0.0)
        if k == 100:
            extra = 0.5
        est.update_wheels(t, wl * t, wr * t + extra)
    assert abs(est.pose.yaw) < 1e-3
    if mode == 'ekf':
        assert est.stats['gated'] >= 1


def test_gyrodometry_switches_only_when_the_sensors_disagree():
    """Small gyro-odometry differences keep odometry; a bump's large one takes the gyro."""
    est = make_estimator('gyrodometry')
    est.update_gyro(0.0, yaw_rad=0.0)
    est.update_wheels(0.0, 0.0, 0.0)
    wl, wr = inverse_kinematics(0.2, 0.0, R, L)
    for k in range(1, 100):
        t = k * DT
        # The gyro creeps by 0.01 rad/s (a drift below the threshold) ...
        yaw_g = 0.01 * t
        extra = 0.3 if k >= 50 else 0.0   # ... and one wheel jumps at k = 50
        est.update_gyro(t, yaw_rad=yaw_g)
        est.update_wheels(t, wl * t, wr * t + extra)
    assert est.stats['gyro_substitutions'] == 1
    # Odometry heading (0) except the bump step, where the gyro's 0.0002 rad was used.
    assert abs(est.pose.yaw) < 1e-3


def test_kf_splits_a_disagreement_between_the_headings():
    """The paper's filter lands between the encoder's heading and the gyro's."""
    est = make_estimator('kf')
    est.update_gyro(0.0, yaw_rad=0.0)
    est.update_wheels(0.0, 0.0, 0.0)
    w = 0.5
    wl, wr = inverse_kinematics(0.0, w, R, L)
    for k in range(1, 151):
        t = k * DT
        est.update_gyro(t, yaw_rad=0.9 * w * t)    # the gyro reads 10 % short
        est.update_wheels(t, wl * t, wr * t)
    enc_yaw = w * 3.0
    gyro_yaw = 0.9 * w * 3.0
    assert gyro_yaw < est.pose.yaw < enc_yaw
    assert est.pose.yaw == pytest.approx(0.5 * (enc_yaw + gyro_yaw), abs=0.02)


def test_registry_and_config_validation():
    """Unknown modes and bad config values are ValueErrors naming the problem."""
    assert set(ESTIMATORS) == {'encoder', 'gyro', 'gyrodometry', 'kf', 'ekf'}
    for mode, cls in ESTIMATORS.items():
        assert make_estimator(mode).name == mode and isinstance(make_estimator(mode), cls)
    with pytest.raises(ValueError, match='unknown estimator mode'):
        make_estimator('particle')
    with pytest.raises(ValueError, match='gyro_input'):
        EstimatorConfig(gyro_input='both')
    with pytest.raises(ValueError, match='wheel_radius_m'):
        EstimatorConfig(wheel_radius_m=0.0)
    with pytest.raises(ValueError, match='gyro_scale_std'):
        EstimatorConfig(gyro_scale_std=float('nan'))
    with pytest.raises(ValueError, match='unknown estimator parameter'):
        EstimatorConfig.from_mapping({'gyro_noise': 1.0})


@pytest.mark.parametrize('mode', MODES)
def test_a_corrupted_count_is_dropped_and_a_real_jump_relatched(mode):
    """A one-off 1 m wheel jump while turning is dropped; a lasting one is taken over."""
    est = make_estimator(mode)
    feeder = Feeder(est)
    truth = feeder.drive(0.0, 1.0, 1.0)
    assert est.update_wheels(feeder.t + 0.01, feeder.left, feeder.right + 30.0) is False
    truth = feeder.drive(0.0, 1.0, 1.0)
    assert_pose_close(est.pose, truth, tol_m=1e-9, tol_rad=1e-3)
    assert est.stats['wheel_outliers'] == 1
    # The counters jump for good (a board reset): three agreeing readings, then go on.
    feeder.left -= 500.0
    feeder.right -= 500.0
    truth = feeder.drive(0.3, 0.0, 1.0)
    assert est.stats['wheel_relatches'] == 1
    # The three readings that told the jump did not move the estimate: 3 steps short.
    lag = math.hypot(est.pose.x - truth.x, est.pose.y - truth.y)
    assert lag == pytest.approx(0.3 * 3 * DT, abs=1e-3)
    assert est.pose.yaw == pytest.approx(truth.yaw, abs=1e-3)


def test_radius_multipliers_correct_the_encoder_odometry_of_unequal_wheels():
    """
    A robot whose right wheel is 0.3 % larger, driven straight by its wheel angles.

    Equal wheel angles on it drive an arc; the encoder estimator with nominal radii says
    straight, with the calibrated multipliers (UMBmark's 2/(E_d+1), 2 E_d/(E_d+1)) it
    follows the arc exactly.
    """
    e_d = 1.003
    left_k, right_k = 2.0 / (e_d + 1.0), 2.0 * e_d / (e_d + 1.0)
    calibrated = EstimatorConfig(left_wheel_radius_multiplier=left_k,
                                 right_wheel_radius_multiplier=right_k)
    ends = {}
    for name, config in (('nominal', CONFIG), ('calibrated', calibrated)):
        est = make_estimator('encoder', config)
        est.update_wheels(0.0, 0.0, 0.0)
        truth = Pose2D(0.0, 0.0, 0.0)
        wheel = 0.2 / R * DT
        for k in range(1, 501):   # 2 m: equal angle steps on both wheels
            est.update_wheels(k * DT, k * wheel, k * wheel)
            ds, dyaw = wheel_travel_to_body(R * left_k * wheel, R * right_k * wheel, L)
            truth = integrate_midpoint(truth, ds, dyaw)
        ends[name] = est.pose
    assert truth.y > 0.03   # the true robot curved left by centimetres
    assert abs(ends['nominal'].y) < 1e-9 and abs(ends['nominal'].yaw) < 1e-9
    assert ends['calibrated'].x == pytest.approx(truth.x, abs=1e-6)
    assert ends['calibrated'].y == pytest.approx(truth.y, abs=1e-6)
    assert ends['calibrated'].yaw == pytest.approx(truth.yaw, abs=1e-9)


@pytest.mark.parametrize('field', ['left_wheel_radius_multiplier',
                                   'right_wheel_radius_multiplier'])
def test_a_radius_multiplier_must_be_positive(field):
    with pytest.raises(ValueError, match=f'{field} must be > 0'):
        EstimatorConfig(**{field: 0.0})
