"""The end of a goal: measured standstill, corrections without re-plans, stalls, lag, floors."""

from dataclasses import replace
import math

from navkf_ros.bench.board_wheels import board_counts, BoardWheels
from navkf_ros.bench.closed_loop import ClosedLoop
from navkf_ros.bench.turning_grid import needed_turning_rad, run_goal, TURNING_ALLOWANCE_RAD
from navkf_ros.core.controller import PathTracker, Phase, TrackerConfig, TrackerStatus
from navkf_ros.core.controller.config import board_speed_floors
from navkf_ros.core.controller.velocity_profile import MotionLimits, VelocityProfile
from navkf_ros.core.kinematics import (
    angle_diff, counts_per_pid_frame_to_wheel_speed, inverse_kinematics, pid_frame_s, Pose2D)
from navkf_ros.sim.simulator import RobotSimulator
import pytest

DEG = math.pi / 180.0
CFG = TrackerConfig()
GOAL = Pose2D(0.0, 0.0, 0.0)       # a point goal: only the final turn


def at_goal(tracker, yaw=0.0):
    """Return a tracker given a point goal, already at its position and heading ``yaw``."""
    tracker.set_goal(GOAL, Pose2D(0.0, 0.0, yaw), 0.0)
    return tracker


def feed(tracker, pose, twist, t, duration_s):
    """Call compute every 50 ms for ``duration_s`` while executing; return the time."""
    end = t + duration_s
    while t < end - 1e-9 and tracker.status is TrackerStatus.EXECUTING:
        t += 0.05
        tracker.compute(pose, twist, t)
    return t


def test_no_success_while_the_odometry_still_moves():
    """Inside the tolerances with the command at zero, but the wheels still turning: no."""
    tracker = at_goal(PathTracker(CFG))
    feed(tracker, GOAL, (0.0, 0.2), 0.0, 3.0)              # coasting at 11 deg/s
    assert tracker.status is TrackerStatus.EXECUTING
    assert tracker.phase is Phase.SETTLE


def test_success_after_the_standstill_dwell():
    """Standing still inside the tolerances: SUCCEEDED once the dwell has passed, not before."""
    tracker = at_goal(PathTracker(CFG))
    t = feed(tracker, GOAL, (0.0, 0.0), 0.0, 0.1)
    assert tracker.status is TrackerStatus.EXECUTING
    t = feed(tracker, GOAL, (0.0, 0.0), t, CFG.standstill_dwell_s + 0.2)
    assert tracker.status is TrackerStatus.SUCCEEDED
    assert t >= CFG.standstill_dwell_s


def test_a_heading_coasted_out_of_tolerance_is_turned_back_without_a_replan():
    """Coasting 2 deg past the heading: after the standstill, a turn back; no new path."""
    tracker = at_goal(PathTracker(CFG))
    coasted = Pose2D(0.0, 0.0, 2.0 * DEG)
    t = feed(tracker, coasted, (0.0, 0.0), 0.0, CFG.standstill_dwell_s + 0.2)
    assert tracker.status is TrackerStatus.EXECUTING
    assert tracker.phase is Phase.ROTATE_TO_HEADING and tracker.replans == 0
    v, w = tracker.compute(coasted, (0.0, 0.0), t + 0.05)
    assert v == 0.0 and w < 0.0
    assert abs(w) >= CFG.min_angular_speed_rad_s * (1 - 1e-9)


def test_corrections_are_limited_with_a_clear_result():
    """A robot that keeps stopping off the goal ends ABORTED, naming what is left."""
    cfg = replace(CFG, max_corrections=2)
    tracker = at_goal(PathTracker(cfg))
    off = Pose2D(0.0, 0.0, 2.0 * DEG)
    t = 0.0
    for _ in range(3):
        # the turn is commanded, the pose does not change, a standstill is seen again
        tracker._phase = Phase.SETTLE
        t = feed(tracker, off, (0.0, 0.0), t, cfg.standstill_dwell_s + 0.2)
    assert tracker.status is TrackerStatus.ABORTED
    assert 'corrections' in tracker.status_text and '2.00 deg' in tracker.status_text


def test_a_command_the_wheels_do_not_follow_is_stopped():
    """The 90 x `m -2 2` case: a turn at the floor with the odometry at rest ends ABORTED."""
    tracker = at_goal(PathTracker(CFG), yaw=2.0 * DEG)
    t = feed(tracker, Pose2D(0.0, 0.0, 2.0 * DEG), (0.0, 0.0), 0.0, 10.0)
    assert tracker.status is TrackerStatus.ABORTED
    assert 'do not move' in tracker.status_text
    assert t <= CFG.stall_s + 1.0
    assert tracker.compute(GOAL, (0.0, 0.0), t + 0.05) == (0.0, 0.0)


def test_braking_knows_the_wheel_lag():
    """With wheel_lag the turn brakes earlier: at the same error and speed, a lower rate."""
    plain = at_goal(PathTracker(replace(CFG, wheel_lag_s=0.0)), yaw=-20 * DEG)
    lagged = at_goal(PathTracker(replace(CFG, wheel_lag_s=0.15)), yaw=-20 * DEG)
    pose = Pose2D(0.0, 0.0, -20 * DEG)
    for tracker in (plain, lagged):
        tracker._profile.reset(0.0, 0.7)
        tracker._init_motion = False
    w_plain = plain.compute(pose, (0.0, 0.7), 0.05)[1]
    w_lagged = lagged.compute(pose, (0.0, 0.7), 0.05)[1]
    assert 0.0 < w_lagged < w_plain


@pytest.mark.timeout(60)
@pytest.mark.parametrize('yaw_deg', [90.0, 30.0])
def test_turns_on_the_pid_wheels_do_not_overshoot_with_the_lag(yaw_deg):
    """On the firmware's PID: without wheel_lag the turn overshoots, with it it does not."""
    goal = Pose2D(0.0, 0.0, yaw_deg * DEG)
    past = {}
    for lag in (0.0, CFG.wheel_lag_s):
        loop = ClosedLoop(PathTracker(replace(CFG, wheel_lag_s=lag)), Pose2D(0.0, 0.0, 0.0))
        loop.tracker.set_goal(goal, loop.pose, 0.0)
        assert loop.run_until_done(60.0) is TrackerStatus.SUCCEEDED
        past[lag] = max(-angle_diff(goal.yaw, s.true_pose.yaw) for s in loop.samples)
    assert past[0.0] > CFG.yaw_goal_tolerance_rad
    assert past[CFG.wheel_lag_s] <= CFG.yaw_goal_tolerance_rad


def test_default_floors_are_the_board_minimum():
    """The default floors are 3 counts per 33 ms frame; the bridge's rounding keeps them."""
    v, w = board_speed_floors(0.033, 0.16, 1320, 30.0, 3)
    assert (CFG.min_linear_speed_m_s, CFG.min_angular_speed_rad_s) == pytest.approx((v, w))
    assert pid_frame_s(30.0) == pytest.approx(0.033)
    for wheels in (inverse_kinematics(v, 0.0, 0.033, 0.16),
                   inverse_kinematics(0.0, w, 0.033, 0.16)):
        assert [abs(board_counts(x, 1320, 30.0, 3)) for x in wheels] == [3, 3]
    # the old floors were m 2 2 and m -1 1
    assert board_counts(0.01 / 0.033, 1320, 30.0, 0) == 2
    assert board_counts(0.05 * 0.08 / 0.033, 1320, 30.0, 0) == 1


def test_floors_with_radius_multipliers_keep_the_larger_wheel_at_the_minimum():
    """With unequal wheels the larger one turns slowest: the floors keep it at 3 counts."""
    v0, w0 = board_speed_floors(0.033, 0.16, 1320, 30.0, 3)
    v, w = board_speed_floors(0.033, 0.16, 1320, 30.0, 3, 0.9985, 1.0015)
    assert (v, w) == pytest.approx((v0 * 1.0015, w0 * 1.0015))
    for wheels in (inverse_kinematics(v, 0.0, 0.033, 0.16, 0.9985, 1.0015),
                   inverse_kinematics(0.0, w, 0.033, 0.16, 0.9985, 1.0015)):
        assert min(abs(x) for x in wheels) == pytest.approx(
            counts_per_pid_frame_to_wheel_speed(3, 1320, 30.0))


def test_board_wheels_do_not_start_at_two_counts():
    """The bench's PID wheels, as the firmware: m 2 2 from rest does not move, m 3 3 does."""
    moved = {}
    for counts in (2, 3):
        sim = RobotSimulator(step_s=0.002)
        wheels = BoardWheels(sim, 'pid', min_counts=1)
        speed = counts * 2.0 * math.pi / 1320 / wheels.frame_s
        for _ in range(100):
            wheels.command(speed, speed)
            wheels.advance(0.02)
        moved[counts] = sim.distance_m
    assert moved[2] == 0.0
    assert moved[3] > 0.01


@pytest.mark.timeout(120)
@pytest.mark.parametrize('goal', [
    Pose2D(0.5, 0.3, 90 * DEG),          # the example: 206 deg before
    Pose2D(0.2 * math.cos(45 * DEG), 0.2 * math.sin(45 * DEG), 45 * DEG),
    Pose2D(0.0, -0.5, -90 * DEG),
    Pose2D(-0.5 * math.cos(45 * DEG), 0.5 * math.sin(45 * DEG), 0.0),
    Pose2D(1.5, 0.0, 45 * DEG),
])
def test_short_goals_turn_at_most_1_3_times_what_they_need(goal):
    """A small turning grid on the PID wheels: SUCCEEDED, turning <= 1.3 x need + 3 deg."""
    status, turning, _ = run_goal(goal)
    need = needed_turning_rad(goal)
    assert status == 'succeeded'
    assert turning <= 1.3 * need + TURNING_ALLOWANCE_RAD


def test_needed_turning():
    """The planner-independent need: examples worked by hand."""
    assert needed_turning_rad(Pose2D(1.0, 0.0, 0.0)) == pytest.approx(0.0)
    assert needed_turning_rad(Pose2D(0.5, 0.3, 90 * DEG)) == pytest.approx(90 * DEG)
    assert needed_turning_rad(Pose2D(1.0, 1.0, 0.0)) == pytest.approx(90 * DEG)
    assert needed_turning_rad(Pose2D(-1.0, 0.0, 0.0)) == pytest.approx(360 * DEG)
    assert needed_turning_rad(Pose2D(-1.0, 0.0, 180 * DEG)) == pytest.approx(180 * DEG)
    assert needed_turning_rad(Pose2D(1.0, -1.0, 90 * DEG)) == pytest.approx(180 * DEG)


def test_profile_floor_still_validated():
    """The profile refuses floors above its limits (the tracker's floors go through it)."""
    with pytest.raises(ValueError, match='min_linear_speed_m_s'):
        VelocityProfile(MotionLimits(), min_linear_speed_m_s=1.0)


def test_heading_pulse_learns_what_a_pulse_turns():
    """A pulse sized from c T^2; c is corrected by the measured result of the last one."""
    from navkf_ros.core.controller.settle import HeadingPulse
    pulse = HeadingPulse(math.radians(3.0), c0_rad_s2=1.0)
    assert not pulse.start(math.radians(5.0), 0.0)           # too large: the profile turns
    assert pulse.start(math.radians(1.0), 0.0)
    first = pulse.until_s
    assert first == pytest.approx(math.sqrt(math.radians(1.0) / 1.0))
    assert pulse.step(0.5 * first) and not pulse.step(first)
    # it turned 4 times as far as planned (overshot to -3 deg): c grows, the next is shorter
    assert pulse.start(math.radians(-3.0), 10.0)
    assert pulse.c == pytest.approx(math.radians(4.0) / first ** 2)
    assert pulse.sign == -1.0
    assert pulse.until_s - 10.0 < first * math.sqrt(3.0)


def test_heading_pulse_that_hardly_moved_is_lengthened_a_little_not_sized_from_it():
    """A pulse that turned 0.01 of 0.30 deg (seen under load): the next is ~1.4x, not 5x."""
    from navkf_ros.core.controller.settle import HeadingPulse
    pulse = HeadingPulse(math.radians(3.0), c0_rad_s2=1.0)
    assert pulse.start(math.radians(-0.30), 0.0)
    first = pulse.until_s
    assert pulse.start(math.radians(-0.29), 10.0)
    second = pulse.until_s - 10.0
    assert pulse.c == pytest.approx(0.5)
    assert second == pytest.approx(first * math.sqrt(2.0 * 0.29 / 0.30))
    # learning by the result is bounded: 10x the planned turn gives c at most 4x
    pulse = HeadingPulse(math.radians(10.0), c0_rad_s2=1.0)
    assert pulse.start(math.radians(0.5), 0.0)
    assert pulse.start(math.radians(-4.5), 10.0)                 # turned 5 deg for 0.5
    assert pulse.c == pytest.approx(4.0)
