"""Tests of navkf_ros.core.kinematics: exact cases, properties and validation."""

import math

from hypothesis import given
from hypothesis import strategies as st
from navkf_ros.core.kinematics import (
    angle_diff, angle_to_ticks, AngleUnwrapper, forward_kinematics, integrate_arc,
    integrate_midpoint, inverse_kinematics, Pose2D, ticks_per_frame_to_wheel_speed,
    ticks_to_angle, wheel_radii, wheel_speed_to_ticks_per_frame, wheel_travel,
    wheel_travel_to_body, wrap_angle)
import pytest

R = 0.033
L = 0.16

speeds = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)
radii = st.floats(min_value=0.005, max_value=0.5)
separations = st.floats(min_value=0.05, max_value=2.0)
angles = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


def assert_pose(actual, expected, tol=1e-12):
    assert actual.x == pytest.approx(expected[0], abs=tol)
    assert actual.y == pytest.approx(expected[1], abs=tol)
    assert actual.yaw == pytest.approx(expected[2], abs=tol)


# ---------------------------------------------------------------- forward / inverse kinematics

def test_forward_straight_line():
    v, w = forward_kinematics(10.0, 10.0, R, L)
    assert v == pytest.approx(10.0 * R)
    assert w == 0.0


def test_forward_pure_rotation_is_ccw_when_right_wheel_forward():
    v, w = forward_kinematics(-5.0, 5.0, R, L)
    assert v == 0.0
    assert w == pytest.approx(2.0 * 5.0 * R / L)
    assert forward_kinematics(5.0, -5.0, R, L)[1] < 0.0


def test_forward_circle_radius():
    # Wheels on radii R_c - L/2 and R_c + L/2 of a circle of radius R_c.
    radius_c = 1.2
    w_body = 0.5
    left = w_body * (radius_c - L / 2) / R
    right = w_body * (radius_c + L / 2) / R
    v, w = forward_kinematics(left, right, R, L)
    assert w == pytest.approx(w_body)
    assert v / w == pytest.approx(radius_c)


def test_inverse_known_values():
    left, right = inverse_kinematics(0.2, 1.0, R, L)
    assert left == pytest.approx((0.2 - 0.08) / R)
    assert right == pytest.approx((0.2 + 0.08) / R)


@given(speeds, speeds, radii, separations)
def test_inverse_after_forward_is_identity(left, right, radius, separation):
    v, w = forward_kinematics(left, right, radius, separation)
    left2, right2 = inverse_kinematics(v, w, radius, separation)
    assert left2 == pytest.approx(left, abs=1e-9)
    assert right2 == pytest.approx(right, abs=1e-9)


@given(st.floats(-3.0, 3.0), st.floats(-10.0, 10.0), radii, separations)
def test_forward_after_inverse_is_identity(v, w, radius, separation):
    v2, w2 = forward_kinematics(*inverse_kinematics(v, w, radius, separation),
                                radius, separation)
    assert v2 == pytest.approx(v, abs=1e-9)
    assert w2 == pytest.approx(w, abs=1e-9)


def test_wheel_travel_to_body():
    assert wheel_travel_to_body(0.1, 0.1, L) == (pytest.approx(0.1), 0.0)
    ds, dyaw = wheel_travel_to_body(-0.02, 0.02, L)
    assert ds == 0.0
    assert dyaw == pytest.approx(0.04 / L)


@pytest.mark.parametrize('radius, separation', [
    (0.0, L), (-R, L), (math.nan, L), (math.inf, L), (R, 0.0), (R, -1.0), (R, math.nan)])
def test_bad_geometry_raises(radius, separation):
    with pytest.raises(ValueError):
        forward_kinematics(1.0, 1.0, radius, separation)
    with pytest.raises(ValueError):
        inverse_kinematics(1.0, 1.0, radius, separation)


def test_radius_multipliers_scale_each_wheel_and_round_trip():
    """Per-wheel radii: forward and inverse kinematics use each wheel's own radius."""
    radii_ = wheel_radii(R, 0.9985, 1.0015)
    assert radii_ == pytest.approx((R * 0.9985, R * 1.0015))
    assert wheel_travel(2.0, 3.0, radii_) == pytest.approx((2.0 * R * 0.9985, 3.0 * R * 1.0015))
    # equal wheel speeds on unequal wheels: the robot curves towards the smaller one
    v, w = forward_kinematics(10.0, 10.0, R, L, 0.9985, 1.0015)
    assert v == pytest.approx(10.0 * R)
    assert w == pytest.approx(10.0 * R * 0.003 / L)
    left, right = inverse_kinematics(0.2, 0.5, R, L, 0.9985, 1.0015)
    assert forward_kinematics(left, right, R, L, 0.9985, 1.0015) == pytest.approx((0.2, 0.5))
    # a straight line needs the larger wheel to turn slower
    left, right = inverse_kinematics(0.2, 0.0, R, L, 0.9985, 1.0015)
    assert right / left == pytest.approx(0.9985 / 1.0015)
    assert inverse_kinematics(0.2, 0.5, R, L) == inverse_kinematics(0.2, 0.5, R, L, 1.0, 1.0)


@pytest.mark.parametrize('left, right', [(0.0, 1.0), (1.0, -0.5), (math.nan, 1.0),
                                         (1.0, math.inf), (True, 1.0)])
def test_bad_radius_multiplier_raises_naming_it(left, right):
    name = 'left' if left != 1.0 or left is True else 'right'
    with pytest.raises(ValueError, match=f'{name}_wheel_radius_multiplier'):
        wheel_radii(R, left, right)
    with pytest.raises(ValueError, match='radius_multiplier'):
        inverse_kinematics(0.1, 0.0, R, L, left, right)


def test_bad_separation_in_wheel_travel_raises():
    with pytest.raises(ValueError, match='wheel_separation'):
        wheel_travel_to_body(0.1, 0.1, 0.0)


# ---------------------------------------------------------------- pose integration

@pytest.mark.parametrize('integrate', [integrate_midpoint, integrate_arc])
def test_straight_line_along_heading(integrate):
    start = Pose2D(1.0, -2.0, math.radians(30.0))
    pose = integrate(start, 2.0, 0.0)
    assert_pose(pose, (1.0 + 2.0 * math.cos(start.yaw), -2.0 + 2.0 * math.sin(start.yaw),
                       start.yaw))
    back = integrate(pose, -2.0, 0.0)
    assert_pose(back, start)


@pytest.mark.parametrize('integrate', [integrate_midpoint, integrate_arc])
def test_pure_rotation_keeps_position(integrate):
    start = Pose2D(0.5, 0.25, 3.0)
    pose = integrate(start, 0.0, 5.0)
    assert_pose(pose, (0.5, 0.25, 8.0))  # yaw is not wrapped


def test_arc_quarter_half_and_full_circle_in_one_step():
    radius = 2.0
    start = Pose2D(0.0, 0.0, 0.0)
    assert_pose(integrate_arc(start, radius * math.pi / 2, math.pi / 2),
                (radius, radius, math.pi / 2))
    assert_pose(integrate_arc(start, radius * math.pi, math.pi), (0.0, 2 * radius, math.pi))
    assert_pose(integrate_arc(start, -radius * math.pi, -math.pi),
                (0.0, 2 * radius, -math.pi))  # reversing while turning right
    assert_pose(integrate_arc(start, 2 * math.pi * radius, 2 * math.pi),
                (0.0, 0.0, 2 * math.pi))


@pytest.mark.parametrize('n_steps', [4, 7, 100])
def test_full_circle_of_arc_steps_returns_to_start_on_the_true_circle(n_steps):
    radius = 0.7
    dyaw = 2 * math.pi / n_steps
    pose = Pose2D(0.0, 0.0, 0.0)
    for _ in range(n_steps):
        pose = integrate_arc(pose, radius * dyaw, dyaw)
        # Every vertex lies on the circle of centre (0, radius).
        assert math.hypot(pose.x, pose.y - radius) == pytest.approx(radius, abs=1e-12)
    assert_pose(pose, (0.0, 0.0, 2 * math.pi), tol=1e-12)


@pytest.mark.parametrize('n_steps', [4, 16, 100])
def test_midpoint_on_a_circle_is_a_polygon_outside_the_circle(n_steps):
    # Constant (ds, dyaw) steps close a regular polygon of side ds, so the midpoint rule
    # also returns to start, but its vertices lie on radius ds / (2 sin(dyaw / 2)) > R:
    # a radius error of R (h / sin h - 1) ~ R h^2 / 6 with h = dyaw / 2.
    radius = 0.7
    dyaw = 2 * math.pi / n_steps
    ds = radius * dyaw
    polygon_radius = ds / (2 * math.sin(dyaw / 2))
    pose = Pose2D(0.0, 0.0, 0.0)
    for _ in range(n_steps):
        pose = integrate_midpoint(pose, ds, dyaw)
        assert math.hypot(pose.x, pose.y - polygon_radius) == pytest.approx(
            polygon_radius, abs=1e-12)
    assert_pose(pose, (0.0, 0.0, 2 * math.pi), tol=1e-12)
    assert polygon_radius > radius
    arc_quarter = integrate_arc(Pose2D(0.0, 0.0, 0.0), radius * math.pi / 2, math.pi / 2)
    mid = Pose2D(0.0, 0.0, 0.0)
    for _ in range(n_steps // 4):
        mid = integrate_midpoint(mid, ds, dyaw)
    # Midpoint converges to the exact arc with second order in the step.
    h = dyaw / 2
    assert math.hypot(mid.x - arc_quarter.x, mid.y - arc_quarter.y) == pytest.approx(
        math.sqrt(2) * radius * (h / math.sin(h) - 1), rel=1e-9)


def test_arc_small_angle_branch_is_continuous():
    ds = 1.5
    for dyaw in (1.999e-6, 2.001e-6, -1.999e-6, -2.001e-6):
        a = integrate_arc(Pose2D(0.0, 0.0, 0.3), ds, dyaw)
        chord = ds * math.sin(dyaw / 2) / (dyaw / 2)
        assert a.x == pytest.approx(chord * math.cos(0.3 + dyaw / 2), abs=1e-15)
        assert a.y == pytest.approx(chord * math.sin(0.3 + dyaw / 2), abs=1e-15)


@given(st.floats(-5.0, 5.0), st.floats(-2 * math.pi, 2 * math.pi), st.integers(1, 200),
       st.floats(-math.pi, math.pi))
def test_many_small_arc_steps_match_one_big_step(ds, dyaw, n_steps, yaw0):
    start = Pose2D(0.3, -0.1, yaw0)
    big = integrate_arc(start, ds, dyaw)
    pose = start
    for _ in range(n_steps):
        pose = integrate_arc(pose, ds / n_steps, dyaw / n_steps)
    assert_pose(pose, big, tol=1e-9)


# ---------------------------------------------------------------- angles

def test_wrap_angle_known_values():
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(1.5 * math.pi) == pytest.approx(-0.5 * math.pi)
    assert wrap_angle(-1.5 * math.pi) == pytest.approx(0.5 * math.pi)
    assert wrap_angle(20 * math.pi + 0.1) == pytest.approx(0.1)
    assert wrap_angle(-1e-16) == -1e-16  # tiny angles keep their value and sign


def test_wrap_angle_just_below_minus_pi_stays_in_range():
    a = math.nextafter(-math.pi, -4.0)
    assert -math.pi <= wrap_angle(a) < math.pi


def test_wrap_angle_non_finite_is_nan():
    assert math.isnan(wrap_angle(math.nan))
    assert math.isnan(wrap_angle(math.inf))


@given(angles)
def test_wrap_angle_range_and_congruence(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    turns = (a - w) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)
    assert wrap_angle(w) == w


def test_angle_diff_takes_the_short_way():
    assert angle_diff(0.1, 2 * math.pi - 0.1) == pytest.approx(0.2)
    assert angle_diff(2 * math.pi - 0.1, 0.1) == pytest.approx(-0.2)
    assert angle_diff(math.radians(170), math.radians(-170)) == pytest.approx(
        math.radians(-20))


@pytest.mark.parametrize('step', [0.3, -0.3, 3.0, -3.0])
def test_unwrapper_follows_a_ramp_across_many_wraps(step):
    unwrapper = AngleUnwrapper()
    true_angle = 0.25
    for _ in range(2000):  # up to about 950 revolutions
        out = unwrapper.update(wrap_angle(true_angle))
        assert out == pytest.approx(wrap_angle(0.25) + (true_angle - 0.25), abs=1e-9)
        true_angle += step
    assert abs(unwrapper.value) > 500.0


@given(st.lists(st.floats(-0.99 * math.pi, 0.99 * math.pi), min_size=1, max_size=300),
       st.floats(-math.pi, math.pi))
def test_unwrapper_recovers_the_sum_of_small_steps(steps, start):
    unwrapper = AngleUnwrapper()
    unwrapper.update(start)
    true_angle = start
    for d in steps:
        true_angle += d
        out = unwrapper.update(wrap_angle(true_angle))
    assert out == pytest.approx(true_angle, abs=1e-9)


def test_unwrapper_degree_period_reset_and_value():
    unwrapper = AngleUnwrapper(period=360.0)
    assert unwrapper.value == 0.0
    for raw in (350.0, 10.0, 30.0, 350.0, 300.0):
        unwrapper.update(raw)
    assert unwrapper.value == pytest.approx(300.0)
    unwrapper.update(10.0)
    unwrapper.update(170.0)
    assert unwrapper.value == pytest.approx(530.0)
    unwrapper.reset()
    assert unwrapper.value == 0.0
    assert unwrapper.update(-45.0) == -45.0


def test_unwrapper_rejects_non_finite_samples_without_losing_state():
    unwrapper = AngleUnwrapper()
    unwrapper.update(3.0)
    unwrapper.update(-3.0)
    before = unwrapper.value
    with pytest.raises(ValueError, match='finite'):
        unwrapper.update(math.nan)
    with pytest.raises(ValueError):
        unwrapper.update(math.inf)
    assert unwrapper.value == before
    assert unwrapper.update(-2.9) == pytest.approx(before + 0.1)


@pytest.mark.parametrize('period', [0.0, -1.0, math.nan, math.inf])
def test_unwrapper_bad_period_raises(period):
    with pytest.raises(ValueError, match='period'):
        AngleUnwrapper(period)


# ---------------------------------------------------------------- encoder ticks

def test_ticks_and_angles():
    assert ticks_to_angle(1320, 1320) == pytest.approx(2 * math.pi)
    assert ticks_to_angle(-330, 1320) == pytest.approx(-math.pi / 2)
    assert angle_to_ticks(math.pi, 1320) == pytest.approx(660.0)
    assert angle_to_ticks(ticks_to_angle(12345, 1320), 1320) == pytest.approx(12345)


def test_ticks_per_frame():
    # One revolution per second, 1320 counts, 30 Hz PID: 44 counts per frame.
    assert wheel_speed_to_ticks_per_frame(2 * math.pi, 1320, 30.0) == pytest.approx(44.0)
    assert ticks_per_frame_to_wheel_speed(44.0, 1320, 30.0) == pytest.approx(2 * math.pi)
    assert ticks_per_frame_to_wheel_speed(-22.0, 1320, 30.0) == pytest.approx(-math.pi)


@given(speeds, st.integers(1, 100000), st.floats(1.0, 1000.0))
def test_ticks_per_frame_round_trip(speed, ticks_per_rev, rate_hz):
    frame = wheel_speed_to_ticks_per_frame(speed, ticks_per_rev, rate_hz)
    back = ticks_per_frame_to_wheel_speed(frame, ticks_per_rev, rate_hz)
    assert back == pytest.approx(speed, abs=1e-9)


@pytest.mark.parametrize('ticks', [0, -1320, math.nan, math.inf])
def test_bad_ticks_per_rev_raises(ticks):
    for call in (lambda: ticks_to_angle(1, ticks), lambda: angle_to_ticks(1.0, ticks),
                 lambda: wheel_speed_to_ticks_per_frame(1.0, ticks, 30.0),
                 lambda: ticks_per_frame_to_wheel_speed(1.0, ticks, 30.0)):
        with pytest.raises(ValueError, match='ticks_per_rev'):
            call()


@pytest.mark.parametrize('rate', [0.0, -30.0, math.nan])
def test_bad_pid_rate_raises(rate):
    with pytest.raises(ValueError, match='pid_rate'):
        wheel_speed_to_ticks_per_frame(1.0, 1320, rate)
    with pytest.raises(ValueError, match='pid_rate'):
        ticks_per_frame_to_wheel_speed(1.0, 1320, rate)
