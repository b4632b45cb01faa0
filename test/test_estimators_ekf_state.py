"""The EKF's named state layout: the indices cover the state, stats read through them."""

import math

from navkf_ros.core.estimators import ekf, make_estimator
from navkf_ros.core.kinematics import Pose2D
import pytest

INDICES = [name for name in dir(ekf) if name.startswith('STATE_') and name != 'STATE_SIZE']


def test_indices_name_every_state_once():
    """The STATE_* constants are 0 .. STATE_SIZE - 1, each once; the augmented one follows."""
    assert sorted(getattr(ekf, name) for name in INDICES) == list(range(ekf.STATE_SIZE))
    assert ekf.AUGMENTED_STEP_HEADING == ekf.STATE_SIZE


def test_pose_and_stats_are_the_named_states():
    """After a drive, pose and the calibration stats are the state at their indices."""
    est = make_estimator('ekf')
    est.reset(Pose2D(1.0, -2.0, 0.5))
    for k in range(200):
        t = 0.01 * (k + 1)
        est.update_gyro(t, yaw_rad=0.5 + 0.1 * t)
        if k % 2:
            est.update_wheels(t + 0.003, 10.0 * t, 10.5 * t)
    x = est.state
    p = est.covariance
    assert len(x) == ekf.STATE_SIZE and p.shape == (ekf.STATE_SIZE, ekf.STATE_SIZE)
    assert tuple(est.pose) == (x[ekf.STATE_X], x[ekf.STATE_Y], x[ekf.STATE_YAW])
    stats = est.stats
    assert stats['updates'] > 0
    assert stats['gyro_bias_rad_s'] == x[ekf.STATE_GYRO_BIAS]
    assert stats['gyro_scale'] == 1.0 + x[ekf.STATE_GYRO_SCALE]
    assert stats['wheel_diameter_ratio'] == 1.0 + x[ekf.STATE_WHEEL_DIAMETER_RATIO]
    assert stats['wheelbase_scale'] == 1.0 + x[ekf.STATE_WHEELBASE_SCALE]
    assert stats['radius_scale'] == 1.0 + x[ekf.STATE_RADIUS_SCALE]
    assert stats['gyro_scale_std'] == pytest.approx(
        math.sqrt(p[ekf.STATE_GYRO_SCALE, ekf.STATE_GYRO_SCALE]))
    # The encoders and the gyro disagree on this turn: the comparison moved the wheel states.
    assert x[ekf.STATE_WHEELBASE_SCALE] != 0.0 or x[ekf.STATE_WHEEL_DIAMETER_RATIO] != 0.0


@pytest.mark.parametrize('skid_s', [0.3, 1.0])
def test_a_set_pose_inside_a_skid_window_keeps_the_covariance_given(skid_s):
    """The open window's slip variance is the old pose's: none added after set_pose."""
    radius = 0.05
    est = make_estimator('ekf')
    est.reset(Pose2D(0.0, 0.0, 0.0), 0.0)
    clock = {'t': 0.0, 'yaw': 0.0, 'wheel': 0.0}

    def drive(v, rate, seconds):
        for _ in range(int(round(seconds / 0.02))):
            for _half in range(2):
                clock['t'] += 0.01
                clock['yaw'] += rate * 0.01
                est.update_gyro(clock['t'], yaw_rad=clock['yaw'])
            clock['wheel'] += v / radius * 0.02
            est.update_wheels(clock['t'], clock['wheel'], clock['wheel'])

    drive(0.0, 0.0, 1.0)
    drive(0.25, 0.0, 2.0)
    drive(0.25, 0.2, skid_s)          # the gyro turns, the wheels roll straight: a skid
    assert est.stats['slip_intervals'] >= 1
    cov = [[0.04, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.01]]
    est.set_pose(Pose2D(2.0, 3.0, 1.0), cov)
    drive(0.0, 0.0, 0.2)
    p = est.pose_covariance
    assert tuple(est.pose) == (2.0, 3.0, 1.0)
    assert p[0][0] == pytest.approx(0.04, abs=1e-12) and p[1][1] == pytest.approx(0.04, abs=1e-12)
