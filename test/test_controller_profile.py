"""Velocity profile: limits, rate limiting, approach, rotation; minimum time; goal checker."""

import math

from hypothesis import given
from hypothesis import strategies as st
from navkf_ros.core.controller.goal_checker import GoalChecker
from navkf_ros.core.controller.velocity_profile import (
    minimum_time_s, MotionLimits, stopping_speed, trapezoid_time_s, VelocityProfile)
from navkf_ros.core.kinematics import Pose2D
import pytest

LIMITS = MotionLimits(0.3, 1.5, 0.5, 2.0)
DT = 0.05


@given(d=st.floats(1e-6, 50.0), a=st.floats(0.05, 5.0), k=st.floats(0.5, 10.0))
def test_stopping_speed_never_asks_more_than_the_deceleration(d, a, k):
    """The deceleration v dv/dd < a everywhere, v <= sqrt(2 a d) and v <= k d."""
    v = stopping_speed(d, a, k)
    h = 1e-6 * max(d, 1e-3)
    slope = (stopping_speed(d + h, a, k) - stopping_speed(max(d - h, 0.0), a, k)) / (2 * h)
    assert v * slope <= a * (1 + 1e-4)
    assert v <= math.sqrt(2 * a * d) + 1e-12 and v <= k * d + 1e-12
    assert stopping_speed(0.0, a, k) == 0.0 and stopping_speed(-1.0, a, k) == 0.0


def test_accelerates_at_the_limit_and_stays_under_the_speed_limit():
    """From rest, v grows by a dt per period up to v_max, w by alpha dt."""
    prof = VelocityProfile(LIMITS)
    vs = [prof.track(1.0, 0.0, 100.0, DT)[0] for _ in range(20)]
    assert vs[0] == pytest.approx(0.5 * DT)
    assert max(b - a for a, b in zip([0.0] + vs, vs)) <= 0.5 * DT + 1e-12
    assert vs[-1] == pytest.approx(0.3)


def test_yaw_rate_limits_keep_the_curvature():
    """A sharp curve slows the robot to w_max / kappa; a clipped w slows v with it."""
    prof = VelocityProfile(LIMITS)
    prof.reset(0.3, 0.0)
    v, w = prof.track(0.3, 10.0, 100.0, DT)
    assert abs(w) <= 2.0 * DT + 1e-12
    # v could only drop by a dt, so the curvature is as close as the limits allow.
    assert v == pytest.approx(0.3 - 0.5 * DT)
    for _ in range(40):
        v, w = prof.track(0.3, 10.0, 100.0, DT)
    assert w == pytest.approx(1.5) and v == pytest.approx(0.15)


def test_approach_stops_at_the_goal_within_the_deceleration_limit():
    """Integrating the commands from cruise speed ends at the goal, braking at <= a."""
    prof = VelocityProfile(LIMITS)
    prof.reset(0.3, 0.0)
    pos, goal, v_prev, peak = 0.0, 1.0, 0.3, 0.0
    for _ in range(400):
        v, _ = prof.track(0.3, 0.0, goal - pos, DT)
        peak = max(peak, (v_prev - v) / DT)
        pos += v * DT
        v_prev = v
    assert pos <= goal and goal - pos < 1e-3
    assert peak <= 0.5 + 1e-9


def test_rotate_in_place_brakes_v_and_turns_toward_the_angle():
    """rotate(): v ramps down, w has the angle's sign and stops at the angle."""
    prof = VelocityProfile(LIMITS)
    prof.reset(0.2, 0.0)
    yaw, target = 0.0, -1.0
    for _ in range(200):
        v, w = prof.rotate(target - yaw, DT)
        yaw += w * DT
    assert v == 0.0 and abs(target - yaw) < 1e-3
    prof.reset()
    assert prof.rotate(0.0, DT) == (0.0, 0.0)


def test_stop_brakes_within_the_limits():
    """stop(): both rates go to zero, by at most a dt / alpha dt per period."""
    prof = VelocityProfile(LIMITS)
    prof.reset(0.3, 1.5)
    v, w = prof.stop(DT)
    assert v == pytest.approx(0.3 - 0.5 * DT) and w == pytest.approx(1.5 - 2.0 * DT)
    for _ in range(100):
        v, w = prof.stop(DT)
    assert (v, w) == (0.0, 0.0)


def test_bad_limits_raise():
    """Zero, negative or NaN limits are ValueErrors naming the field."""
    with pytest.raises(ValueError, match='max_linear_speed_m_s'):
        MotionLimits(max_linear_speed_m_s=0.0)
    with pytest.raises(ValueError, match='max_angular_accel_rad_s2'):
        MotionLimits(max_angular_accel_rad_s2=math.nan)


def test_minimum_time():
    """Trapezoid d/v + v/a, triangle 2 sqrt(d/a), turns added."""
    assert trapezoid_time_s(10.0, 0.3, 0.5) == pytest.approx(10 / 0.3 + 0.6)
    assert trapezoid_time_s(0.1, 0.3, 0.5) == pytest.approx(2 * math.sqrt(0.1 / 0.5))
    t = minimum_time_s(10.0, math.pi / 4, 0.0, LIMITS)
    assert t == pytest.approx(10 / 0.3 + 0.6 + 2 * math.sqrt((math.pi / 4) / 2.0))


def test_goal_checker_latches_the_position():
    """Once within xy tolerance it stays reached; success needs the heading too."""
    checker = GoalChecker(0.01, 0.01)
    goal = Pose2D(1.0, 0.0, 0.5)
    assert not checker.check_position(Pose2D(0.9, 0.0, 0.0), goal)
    assert checker.check_position(Pose2D(0.995, 0.0, 0.0), goal)
    assert not checker.is_reached(Pose2D(1.2, 0.0, 0.0), goal)   # latched, heading off
    assert checker.is_reached(Pose2D(1.2, 0.0, 0.505), goal)
    assert checker.heading_error_rad(Pose2D(0, 0, 0.5 + 2 * math.pi), goal) == pytest.approx(0)
    checker.reset()
    assert not checker.position_reached
    with pytest.raises(ValueError):
        GoalChecker(0.0, 0.1)


def test_speed_floors_keep_a_counts_per_frame_board_moving():
    """Near the goal the command does not shrink below the floors until it is reached."""
    prof = VelocityProfile(LIMITS, min_linear_speed_m_s=0.01, min_angular_speed_rad_s=0.05)
    prof.reset(0.01, 0.0)
    assert prof.track(0.3, 0.0, 0.001, DT)[0] == pytest.approx(0.01)
    assert prof.track(0.3, 0.0, 0.0, DT)[0] == 0.0          # reached: no floor
    prof.reset()
    assert prof.rotate(-0.001, DT)[1] == pytest.approx(-0.05)
    with pytest.raises(ValueError, match='min_linear_speed_m_s'):
        VelocityProfile(LIMITS, min_linear_speed_m_s=1.0)
