"""Tests of navkf_ros.sim.simulator: agreement with kinematics, motors, UMBmark errors, noise."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from navkf_ros.core.kinematics import (
    angle_to_ticks, integrate_arc, inverse_kinematics, Pose2D, ticks_to_angle,
    wheel_travel_to_body)
from navkf_ros.sim.simulator import (
    GyroTruth, MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
import numpy as np
import pytest

GEOMETRY = RobotGeometry()
R = GEOMETRY.wheel_radius_m
L = GEOMETRY.wheel_separation_m
TPR = GEOMETRY.ticks_per_rev
INSTANT = MotorModel(time_constant_s=0.0, max_accel_rad_s2=math.inf)
NO_LIMIT = MotorModel(time_constant_s=0.05, max_accel_rad_s2=math.inf)


def ideal_sim(motor=INSTANT, **kwargs):
    return RobotSimulator(motor=motor, errors=OdometryErrorModel.ideal(), **kwargs)


def nominal_odometry(sim):
    """(distance, yaw) the robot's software computes from the true wheel angles."""
    left, right = sim.wheel_angles_rad
    return wheel_travel_to_body(R * left, R * right, L)


# ---------------------------------------------------------------- zero errors = kinematics

def test_ideal_straight_line():
    sim = ideal_sim(initial_pose=Pose2D(1.0, 2.0, math.pi / 2))
    sim.set_wheel_targets(10.0, 10.0)
    sim.advance(3.0)
    ds, dyaw = nominal_odometry(sim)
    # An instant motor jumps at the start of the first step, integrated as a ramp.
    assert ds == pytest.approx(10.0 * (3.0 - 0.0005) * R, rel=1e-9)
    assert dyaw == 0.0
    assert sim.pose.x == pytest.approx(1.0, abs=1e-12)
    assert sim.pose.y == pytest.approx(2.0 + ds, rel=1e-12)
    assert sim.pose.yaw == math.pi / 2
    assert sim.distance_m == pytest.approx(ds, rel=1e-12)
    assert sim.twist == pytest.approx((10.0 * R, 0.0))
    assert sim.wheel_speeds_rad_s == (10.0, 10.0)


def test_ideal_circle_matches_one_exact_arc_and_stays_on_the_circle():
    # With the same lag on both wheels and no acceleration limit, both speeds are the same
    # fraction of their targets at every instant, so the curvature is constant from t = 0.
    radius_c = 0.8
    left, right = inverse_kinematics(0.25, 0.25 / radius_c, R, L)
    sim = ideal_sim(motor=NO_LIMIT)
    sim.set_wheel_targets(left, right)
    for _ in range(200):
        sim.advance(0.35)
        pose = sim.pose
        assert math.hypot(pose.x, pose.y - radius_c) == pytest.approx(radius_c, abs=1e-9)
        assert pose.yaw == pytest.approx(sim.distance_m / radius_c, rel=1e-9)
    assert sim.pose.yaw > 6 * math.pi  # more than three laps
    ds, dyaw = nominal_odometry(sim)
    expected = integrate_arc(Pose2D(0.0, 0.0, 0.0), ds, dyaw)
    assert sim.pose.x == pytest.approx(expected.x, abs=1e-9)
    assert sim.pose.y == pytest.approx(expected.y, abs=1e-9)
    assert sim.pose.yaw == pytest.approx(expected.yaw, abs=1e-9)
    assert sim.twist == pytest.approx((0.25, 0.25 / radius_c), rel=1e-6)


def test_ideal_turn_in_place():
    sim = ideal_sim(motor=MotorModel())
    left, right = inverse_kinematics(0.0, 1.5, R, L)
    sim.set_wheel_targets(left, right)
    sim.advance(4.0)
    _, dyaw = nominal_odometry(sim)
    assert sim.pose.x == pytest.approx(0.0, abs=1e-12)
    assert sim.pose.y == pytest.approx(0.0, abs=1e-12)
    assert sim.pose.yaw == pytest.approx(dyaw, rel=1e-12)
    assert sim.distance_m == pytest.approx(0.0, abs=1e-12)
    assert sim.gyro_truth == GyroTruth(pytest.approx(1.5), sim.pose.yaw)


@pytest.mark.parametrize('left, right', [(2 * math.pi, 2 * math.pi), (-3.0, 7.5), (0.0, -4.0)])
def test_encoder_counts_match_commanded_rotation(left, right):
    sim = ideal_sim()
    sim.set_wheel_targets(left, right)
    sim.advance(5.0)
    counts = sim.encoder_counts
    assert all(isinstance(c, int) for c in counts)
    # With an instant motor the first step ramps from 0 (trapezoid): half a step is lost.
    for count, speed in zip(counts, (left, right)):
        commanded = angle_to_ticks(speed * (5.0 - 0.0005), TPR)
        assert abs(count - commanded) <= 1.0
        assert count == math.floor(angle_to_ticks(speed * (5.0 - 0.0005), TPR) + 1e-9)


def test_encoder_counts_floor_negative_rotation():
    sim = ideal_sim()
    sim.set_wheel_targets(-1e-3, 1e-3)
    sim.advance(0.01)
    assert sim.encoder_counts == (-1, 0)


def test_wheel_angles_follow_the_lagged_motor():
    tau = 0.05
    sim = ideal_sim(motor=NO_LIMIT)
    sim.set_wheel_targets(4.0, -4.0)
    sim.advance(1.0)
    expected = 4.0 * (1.0 - tau * (1.0 - math.exp(-1.0 / tau)))
    assert sim.wheel_angles_rad[0] == pytest.approx(expected, rel=1e-5)
    assert sim.wheel_angles_rad[1] == pytest.approx(-expected, rel=1e-5)
    assert ticks_to_angle(sim.encoder_counts[0], TPR) == pytest.approx(
        expected, abs=2 * math.pi / TPR)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0)), min_size=1,
                max_size=20))
def test_every_step_is_integrate_arc_with_the_true_geometry(targets):
    sim = RobotSimulator(errors=OdometryErrorModel(e_d=1.05, e_b=0.9, radius_scale=1.1,
                                                   slip_variance_m2_per_m=0.0),
                         initial_pose=Pose2D(0.2, -0.4, 2.5))
    radius_left, radius_right = sim.true_wheel_radii_m
    for left, right in targets:
        sim.set_wheel_targets(left, right)
        for _ in range(3):
            before_pose = sim.pose
            before_left, before_right = sim.wheel_angles_rad
            sim.advance_steps(1)
            after_left, after_right = sim.wheel_angles_rad
            ds, dyaw = wheel_travel_to_body(radius_left * (after_left - before_left),
                                            radius_right * (after_right - before_right),
                                            sim.true_wheel_separation_m)
            expected = integrate_arc(before_pose, ds, dyaw)
            assert sim.pose.x == pytest.approx(expected.x, abs=1e-13)
            assert sim.pose.y == pytest.approx(expected.y, abs=1e-13)
            assert sim.pose.yaw == pytest.approx(expected.yaw, abs=1e-13)
            assert sim.twist == pytest.approx((ds / 0.001, dyaw / 0.001), abs=1e-9)


# ---------------------------------------------------------------- motor model

def test_step_response_reaches_63_percent_at_tau():
    motor = MotorModel(time_constant_s=0.05, max_accel_rad_s2=60.0)
    target = 2.0  # initial demand 2 / 0.05 = 40 rad/s^2 < 60: not accel-limited
    sim = ideal_sim(motor=motor)
    sim.set_wheel_targets(target, target)
    sim.advance(0.05)
    assert sim.wheel_speeds_rad_s[0] / target == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)
    speed = 0.0
    for _ in range(50):
        speed = motor.step(speed, target, 0.001)
    assert speed / target == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)
    sim.advance(1.0)
    assert sim.wheel_speeds_rad_s[0] == pytest.approx(target, rel=1e-6)


def test_acceleration_limit_is_never_exceeded_and_binds_on_big_steps():
    motor = MotorModel(time_constant_s=0.05, max_accel_rad_s2=60.0)
    sim = ideal_sim(motor=motor)
    sim.set_wheel_targets(20.0, -10.0)
    previous = sim.wheel_speeds_rad_s
    for _ in range(1000):
        sim.advance_steps(1)
        speeds = sim.wheel_speeds_rad_s
        for before, after, target in zip(previous, speeds, (20.0, -10.0)):
            assert abs(after - before) <= 60.0 * 0.001 * (1 + 1e-12)
            assert abs(after) <= abs(target)  # no overshoot
        previous = speeds
    sim2 = ideal_sim(motor=motor)
    sim2.set_wheel_targets(20.0, -10.0)
    sim2.advance(0.1)
    # Demand 400 rad/s^2 at first: the limit holds, a straight 60 rad/s^2 ramp.
    assert sim2.wheel_speeds_rad_s[0] == pytest.approx(6.0, rel=1e-9)
    assert sim2.wheel_speeds_rad_s[1] == pytest.approx(-6.0, rel=1e-9)


def test_motor_step_without_lag_is_the_accel_limit_only():
    motor = MotorModel(time_constant_s=0.0, max_accel_rad_s2=100.0)
    assert motor.step(0.0, 5.0, 0.01) == pytest.approx(1.0)
    assert motor.step(4.5, 5.0, 0.01) == 5.0
    assert motor.step(0.0, -5.0, 0.01) == pytest.approx(-1.0)
    assert motor.discrete_coefficients(0.01) == (1.0, pytest.approx(1.0))


# ---------------------------------------------------------------- systematic errors (UMBmark)

def umbmark_radius(e_d, b):
    # UMBmark: E_d = (R + b/2) / (R - b/2)  =>  R = (b/2) (E_d + 1) / (E_d - 1).
    return (b / 2) * (e_d + 1) / (e_d - 1)


def test_true_wheel_radii_follow_umbmark_definitions():
    errors = OdometryErrorModel(e_d=1.004, e_b=1.0, radius_scale=0.99,
                                slip_variance_m2_per_m=0.0)
    left, right = errors.true_wheel_radii_m(R)
    assert right / left == pytest.approx(1.004)
    assert (left + right) / 2 == pytest.approx(0.99 * R)


@pytest.mark.parametrize('e_d', [1.01, 0.99, 1.003])
def test_wheel_diameter_ratio_curves_the_way_umbmark_predicts(e_d):
    errors = OdometryErrorModel(e_d=e_d, e_b=1.0, radius_scale=1.0, slip_variance_m2_per_m=0.0)
    sim = RobotSimulator(errors=errors)  # default motor: lag and accel limit, same per wheel
    sim.set_wheel_targets(9.0, 9.0)
    predicted_r = umbmark_radius(e_d, L)
    for _ in range(10):
        sim.advance(1.5)
        pose = sim.pose
        # e_d > 1 (right wheel larger) curves left (centre at +R), e_d < 1 right (-R).
        assert math.copysign(1.0, pose.yaw) == math.copysign(1.0, e_d - 1.0)
        assert pose.y * (e_d - 1.0) > 0.0
        distance_to_centre = math.hypot(pose.x, pose.y - predicted_r)
        assert distance_to_centre == pytest.approx(abs(predicted_r), rel=1e-9)
    # UMBmark's geometry: a leg of chord length c turns the heading by beta with
    # R = (c / 2) / sin(beta / 2).
    chord = math.hypot(sim.pose.x, sim.pose.y)
    beta = sim.pose.yaw
    assert (chord / 2) / math.sin(beta / 2) == pytest.approx(predicted_r, rel=1e-6)
    # The encoders count equal rotation: the robot's own odometry believes it went straight.
    left, right = sim.encoder_counts
    assert abs(left - right) <= 1


def test_radius_scale_scales_distance_only():
    errors = OdometryErrorModel(e_d=1.0, e_b=1.0, radius_scale=0.98, slip_variance_m2_per_m=0.0)
    sim = RobotSimulator(errors=errors)
    sim.set_wheel_targets(9.0, 9.0)
    sim.advance(5.0)
    ds, _ = nominal_odometry(sim)
    assert sim.distance_m == pytest.approx(0.98 * ds, rel=1e-12)
    assert sim.pose.y == 0.0


@pytest.mark.parametrize('e_b', [1.01, 0.95, 1.2])
def test_wheelbase_error_scales_in_place_turns_by_inverse_e_b(e_b):
    errors = OdometryErrorModel(e_d=1.0, e_b=e_b, radius_scale=1.0, slip_variance_m2_per_m=0.0)
    sim = RobotSimulator(errors=errors)
    left, right = inverse_kinematics(0.0, 2.0, R, L)
    sim.set_wheel_targets(left, right)
    sim.advance(3.0)
    _, believed_yaw = nominal_odometry(sim)
    assert sim.pose.yaw == pytest.approx(believed_yaw / e_b, rel=1e-12)
    assert sim.true_wheel_separation_m == pytest.approx(L * e_b)
    assert math.hypot(sim.pose.x, sim.pose.y) < 1e-12


# ---------------------------------------------------------------- seeds and random slip

def run_default(seed, chunks):
    sim = RobotSimulator(seed=seed)
    sim.set_wheel_targets(8.0, 9.0)
    for chunk in chunks:
        sim.advance(chunk)
    return sim


def test_same_seed_same_run_however_advance_is_split():
    a = run_default(7, [10.0])
    b = run_default(7, [0.01] * 1000)
    c = run_default(7, [0.0004] * 25000)
    assert a.steps == b.steps == c.steps == 10000
    assert a.pose == b.pose == c.pose
    assert a.encoder_counts == b.encoder_counts == c.encoder_counts
    assert a.distance_m == b.distance_m


def test_different_seeds_differ_and_none_works():
    assert run_default(1, [10.0]).pose != run_default(2, [10.0]).pose
    assert run_default(None, [1.0]).steps == 1000


def test_slip_variance_grows_with_distance():
    k = 1e-6  # large, so the effect is well above float noise
    errors = OdometryErrorModel(e_d=1.0, e_b=1.0, radius_scale=1.0, slip_variance_m2_per_m=k)
    checkpoints_m = (0.5, 2.0)
    heading_errors = {c: [] for c in checkpoints_m}
    distance_errors = {c: [] for c in checkpoints_m}
    speed = 20.0
    for seed in range(300):
        sim = RobotSimulator(motor=INSTANT, errors=errors, seed=seed)
        sim.set_wheel_targets(speed, speed)
        for c in checkpoints_m:
            sim.advance(c / (speed * R) - sim.time_s)
            ds, dyaw = nominal_odometry(sim)
            heading_errors[c].append(sim.pose.yaw - dyaw)
            distance_errors[c].append(sim.pose.x - ds)
    for c in checkpoints_m:
        # Each wheel's noise has variance k c: heading error var 2 k c / L^2, distance k c / 2.
        heading = np.array(heading_errors[c])
        distance = np.array(distance_errors[c])
        assert abs(heading.mean()) < 4 * math.sqrt(2 * k * c / L ** 2 / len(heading))
        assert heading.var() == pytest.approx(2 * k * c / L ** 2, rel=0.3)
        assert distance.var() == pytest.approx(k * c / 2, rel=0.3)
    ratio = np.var(heading_errors[2.0]) / np.var(heading_errors[0.5])
    assert 2.5 < ratio < 6.0  # 4 expected


def test_ideal_and_default_error_models():
    ideal = OdometryErrorModel.ideal()
    assert (ideal.e_d, ideal.e_b, ideal.radius_scale, ideal.slip_variance_m2_per_m) == (
        1.0, 1.0, 1.0, 0.0)
    default = OdometryErrorModel()
    assert 1.0 < default.e_d < 1.01
    assert 1.0 < default.e_b < 1.05
    assert default.slip_variance_m2_per_m > 0.0


# ---------------------------------------------------------------- time keeping

def test_advance_keeps_the_fractional_remainder():
    sim = ideal_sim()
    sim.advance(0.0015)
    assert sim.steps == 1
    sim.advance(0.0015)
    assert sim.steps == 3
    sim.advance(0.0004)
    assert sim.steps == 3
    sim.advance(0.0)
    assert sim.steps == 3
    for _ in range(1000):
        sim.advance(0.001)
    assert sim.steps == 1003
    assert sim.time_s == pytest.approx(1.003)
    sim.advance_steps(7)
    assert sim.steps == 1010


def test_initial_state():
    sim = RobotSimulator(initial_pose=(1.0, 2.0, 3.0))
    assert sim.pose == Pose2D(1.0, 2.0, 3.0)
    assert sim.time_s == 0.0
    assert sim.twist == (0.0, 0.0)
    assert sim.encoder_counts == (0, 0)
    assert sim.gyro_truth == GyroTruth(0.0, 3.0)
    assert sim.wheel_targets_rad_s == (0.0, 0.0)


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize('kwargs, name', [
    ({'wheel_radius_m': 0.0}, 'wheel_radius_m'),
    ({'wheel_radius_m': math.nan}, 'wheel_radius_m'),
    ({'wheel_separation_m': -0.1}, 'wheel_separation_m'),
    ({'ticks_per_rev': 0}, 'ticks_per_rev'),
    ({'ticks_per_rev': -1320.5}, 'ticks_per_rev'),
    ({'ticks_per_rev': True}, 'ticks_per_rev'),
])
def test_bad_geometry(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RobotGeometry(**kwargs)


@pytest.mark.parametrize('kwargs, name', [
    ({'time_constant_s': -0.01}, 'time_constant_s'),
    ({'time_constant_s': math.inf}, 'time_constant_s'),
    ({'max_accel_rad_s2': 0.0}, 'max_accel_rad_s2'),
    ({'max_accel_rad_s2': math.nan}, 'max_accel_rad_s2'),
])
def test_bad_motor(kwargs, name):
    with pytest.raises(ValueError, match=name):
        MotorModel(**kwargs)
    with pytest.raises(ValueError, match='dt_s'):
        MotorModel().step(0.0, 1.0, 0.0)


@pytest.mark.parametrize('kwargs, name', [
    ({'e_d': 0.0}, 'e_d'), ({'e_d': math.nan}, 'e_d'), ({'e_b': -1.0}, 'e_b'),
    ({'radius_scale': math.inf}, 'radius_scale'),
    ({'slip_variance_m2_per_m': -1e-9}, 'slip_variance_m2_per_m'),
])
def test_bad_error_model(kwargs, name):
    with pytest.raises(ValueError, match=name):
        OdometryErrorModel(**kwargs)
    with pytest.raises(ValueError, match=name):
        OdometryErrorModel.from_mapping(kwargs)


def test_error_model_from_mapping():
    model = OdometryErrorModel.from_mapping({'e_d': 1.002, 'slip_variance_m2_per_m': 0})
    assert model.e_d == 1.002
    assert model.slip_variance_m2_per_m == 0.0
    assert model.e_b == OdometryErrorModel().e_b
    with pytest.raises(ValueError, match='e_x'):
        OdometryErrorModel.from_mapping({'e_x': 1.0})
    with pytest.raises(ValueError, match='e_b'):
        OdometryErrorModel.from_mapping({'e_b': 'wide'})


@pytest.mark.parametrize('kwargs, match', [
    ({'step_s': 0.0}, 'step_s'), ({'step_s': 0.5}, 'step_s'), ({'seed': -1}, 'seed'),
    ({'seed': 1.5}, 'seed'), ({'initial_pose': (0.0, 0.0)}, 'initial_pose'),
    ({'initial_pose': (0.0, math.nan, 0.0)}, 'initial_pose'),
])
def test_bad_simulator_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotSimulator(**kwargs)


def test_bad_simulator_types_and_calls():
    with pytest.raises(TypeError, match='geometry'):
        RobotSimulator(geometry={'wheel_radius_m': 0.03})
    sim = RobotSimulator()
    with pytest.raises(ValueError, match='left_rad_s'):
        sim.set_wheel_targets(math.nan, 0.0)
    with pytest.raises(ValueError, match='right_rad_s'):
        sim.set_wheel_targets(0.0, math.inf)
    with pytest.raises(ValueError, match='duration_s'):
        sim.advance(-0.1)
    with pytest.raises(ValueError, match='n must'):
        sim.advance_steps(-1)
    with pytest.raises(ValueError, match='n must'):
        sim.advance_steps(2.0)


def test_fractional_ticks_per_rev_counts_whole_counts():
    """A wheel of 253.3 counts a turn: ten turns are 2533 counts, floored as an encoder."""
    sim = RobotSimulator(RobotGeometry(ticks_per_rev=253.3), seed=0)
    sim._angle_left = 20 * math.pi + 1e-9   # ten true turns and a hair
    sim._angle_right = -math.pi             # half a turn back: -126.65 counts, floored
    assert sim.encoder_counts == (2533, -127)
    assert ticks_to_angle(2533, 253.3) == pytest.approx(20 * math.pi)
    with pytest.raises(ValueError, match='ticks_per_rev'):
        RobotGeometry(ticks_per_rev=0.0)
