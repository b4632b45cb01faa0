"""Estimator.pose_at: the pose carried from the newest wheel reading to a gyro time."""

import math

from navkf_ros.core.estimators import make_estimator
from navkf_ros.core.kinematics import Pose2D
import pytest

R, L = 0.033, 0.16


def drive(est, t_end, w_left, w_right, rate_hz=50.0, gyro_rate=None):
    """Feed wheels (and an ideal gyro yaw track when ``gyro_rate`` is given) to t_end."""
    n = int(round(t_end * rate_hz))
    for i in range(n + 1):
        t = i / rate_hz
        if gyro_rate is not None:
            est.update_gyro(t, yaw_rad=gyro_rate * t)
        est.update_wheels(t, w_left * t, w_right * t)
    return n / rate_hz


@pytest.mark.parametrize('mode', ['encoder', 'gyro', 'gyrodometry', 'kf', 'ekf'])
def test_straight_line_is_extrapolated_with_the_speed(mode):
    """Driving straight at 0.3 m/s, 10 ms after the last wheel reading is 3 mm further."""
    est = make_estimator(mode)
    wheel = 0.3 / R
    t_last = drive(est, 2.0, wheel, wheel, gyro_rate=0.0)
    est.update_gyro(t_last + 0.01, yaw_rad=0.0)
    now = est.pose
    ahead = est.pose_at(t_last + 0.01)
    assert ahead.x - now.x == pytest.approx(0.003, abs=2e-4)
    assert ahead.y == pytest.approx(now.y, abs=1e-6)
    # The state itself did not move.
    assert est.pose == now


def test_heading_comes_from_the_gyro_for_gyro_estimators():
    """A turn seen by the gyro after the last wheel reading shows in pose_at's heading."""
    est = make_estimator('gyro')
    t_last = drive(est, 1.0, 0.0, 0.0, gyro_rate=0.0)
    est.update_gyro(t_last + 0.01, yaw_rad=0.02)
    assert est.pose_at(t_last + 0.01).yaw - est.pose.yaw == pytest.approx(0.02, abs=1e-9)


def test_encoder_extrapolates_with_its_yaw_rate():
    """The encoder estimator has no gyro: it extrapolates with the wheels' yaw rate."""
    est = make_estimator('encoder')
    w_in_place = 1.0 * L / (2 * R)   # wheel speed for 1 rad/s in place
    t_last = drive(est, 1.0, -w_in_place, w_in_place)
    assert est.pose_at(t_last + 0.02).yaw - est.pose.yaw == pytest.approx(0.02, rel=0.05)


def test_out_of_range_times_give_the_pose_unchanged():
    """Before the last wheel reading, or beyond gyro_timeout after it: no extrapolation."""
    est = make_estimator('ekf')
    assert est.pose_at(1.0) == Pose2D(0.0, 0.0, 0.0)
    wheel = 0.3 / R
    t_last = drive(est, 1.0, wheel, wheel, gyro_rate=0.0)
    assert est.pose_at(t_last - 0.01) == est.pose
    assert est.pose_at(t_last + 10.0) == est.pose
    assert math.isfinite(est.pose_at(t_last + 0.005).x)
