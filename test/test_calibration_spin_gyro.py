"""The spin test and the gyro's figures on the simulated robot (pure, no ROS)."""

import math

from calibration_sim import make_sim, relative_error, run_script, TWO_PI
from navkf_ros.core.calibration import spin_test, true_turn_rad
from navkf_ros.core.calibration.gyro import (
    allan_deviation, DEG_PER_H, gyro_scale_from_turn, still_gyro)
from navkf_ros.core.calibration.motion import spin_path
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
from navkf_ros.sim.wiring_faults import FloorOracle
import numpy as np
import pytest

B = 0.16
GYRO = GyroErrorModel(bias_rad_s=5.0 * DEG_PER_H, bias_drift_rad_s_per_sqrt_s=0.0,
                      rate_noise_std_rad_s=math.radians(0.05), scale_factor_error=0.005)


@pytest.mark.parametrize('turns', [10, -10])
def test_the_spin_test_recovers_the_wheelbase_and_the_gyro_scale_to_0_1_percent(turns):
    """Ten turns by the encoders, the mark read to 0.5 deg: both within 0.1 %."""
    sim = make_sim(e_d=1.003, e_b=1.01, radius_scale=0.998, slip=1e-8)
    oracle = FloorOracle(angle_std_rad=math.radians(0.5), seed=7)
    oracle.mark(sim.pose)
    result = run_script(sim, spin_path(turns), gyro_errors=GYRO)
    _, _, past_mark = oracle.measure(result.true_pose)
    spin = spin_test(B, result.odometry_pose.yaw, past_mark * math.copysign(1.0, turns),
                     gyro_turn_rad=result.gyro_turn_rad, gyro_bias_rad_s=GYRO.bias_rad_s,
                     duration_s=result.duration_s)
    # What the encoders' heading needs: the wheelbase over the true mean radius.
    assert relative_error(spin.wheel_separation_m, B * 1.01 / 0.998) < 1e-3
    assert relative_error(spin.gyro_scale, 1.0 / 1.005) < 1e-3
    assert spin.true_turn_rad == pytest.approx(result.true_pose.yaw, abs=math.radians(1.0))


def test_the_true_turn_takes_the_whole_turns_from_the_odometry():
    """An overshoot or a short stop does not change the count of full turns."""
    assert true_turn_rad(10 * TWO_PI + 0.3, math.radians(-2.0)) == \
        pytest.approx(10 * TWO_PI - math.radians(2.0))
    assert true_turn_rad(-10 * TWO_PI, math.radians(3.0)) == \
        pytest.approx(-10 * TWO_PI - math.radians(3.0))
    with pytest.raises(ValueError, match='within 180'):
        true_turn_rad(TWO_PI, 4.0)


def still_rates(seconds, seed=5, errors=GYRO):
    """Return the REP 103 rates a still simulated gyro reports at 100 Hz."""
    gyro = GyroSensorModel(errors, seed=seed)
    return np.array([-gyro.sample(0.01, 0.0).rate_rad_s for _ in range(int(seconds * 100))])


def test_the_bias_of_a_still_gyro_is_recovered_to_1_deg_per_hour():
    """Twenty minutes still at 100 Hz: the bias within 1 deg/h, its uncertainty honest."""
    still = still_gyro(still_rates(1200), 0.01)
    error_deg_h = abs(still.bias_rad_s - GYRO.bias_rad_s) / DEG_PER_H
    assert error_deg_h < 1.0
    assert still.bias_uncertainty_deg_h < 1.0
    assert error_deg_h < 3.0 * still.bias_uncertainty_deg_h
    assert still.noise_std_rad_s == pytest.approx(math.radians(0.05), rel=0.05)


def test_the_allan_deviation_of_white_noise_falls_as_one_over_root_tau():
    """White noise of sigma per 10 ms sample: sigma sqrt(0.01 / tau) at every tau."""
    rng = np.random.default_rng(1)
    sigma = 1e-3
    taus, adev = allan_deviation(rng.normal(0.0, sigma, 200_000), 0.01)
    expected = sigma * np.sqrt(0.01 / taus)
    short = taus <= 10.0
    assert np.all(np.abs(adev[short] / expected[short] - 1.0) < 0.1)
    still = still_gyro(rng.normal(0.0, sigma, 200_000), 0.01)
    assert still.angle_random_walk_rad_sqrt_s == pytest.approx(sigma * 0.1, rel=0.05)


def test_the_allan_deviation_sees_a_constant_rate_as_nothing():
    """A constant bias does not enter the Allan deviation (differences of means)."""
    taus, adev = allan_deviation(np.full(1000, 0.3), 0.01)
    assert np.all(adev < 1e-12)
    assert taus[0] == pytest.approx(0.01)


def test_the_gyro_scale_from_turns_against_a_mark():
    """Five turns by hand read off the mark: the driver's new scale within 0.1 %."""
    sim = make_sim()
    oracle = FloorOracle(angle_std_rad=math.radians(0.5), seed=2)
    oracle.mark(sim.pose)
    result = run_script(sim, spin_path(5), gyro_errors=GYRO)
    _, _, past_mark = oracle.measure(result.true_pose)
    true_turn, scale = gyro_scale_from_turn(result.gyro_turn_rad, past_mark,
                                            GYRO.bias_rad_s, result.duration_s)
    assert relative_error(scale, 1.0 / 1.005) < 1e-3
    assert true_turn == pytest.approx(result.true_pose.yaw, abs=math.radians(1.0))


@pytest.mark.parametrize('call, fragment', [
    (lambda: allan_deviation([0.0] * 5, 0.01), 'at least 10'),
    (lambda: allan_deviation([0.0] * 20, 0.0), 'dt_s'),
    (lambda: allan_deviation([math.nan] * 20, 0.01), 'finite'),
    (lambda: gyro_scale_from_turn(1.0, 0.0), 'full turn'),
    (lambda: spin_test(B, 10 * TWO_PI, 0.0, gyro_turn_rad=-10 * TWO_PI), 'inverted'),
])
def test_bad_gyro_data_is_refused(call, fragment):
    """Too few samples, a bad period, NaN, a short or inverted turn: a clear error."""
    with pytest.raises(ValueError, match=fragment):
        call()
