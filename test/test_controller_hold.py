"""A goal held while the odometry is stale: paused, not aborted, resumed (no rclpy)."""

from dataclasses import replace
import math

from navkf_ros.bench.closed_loop import ClosedLoop
from navkf_ros.core.controller import PathTracker, TrackerConfig, TrackerStatus
from navkf_ros.core.kinematics import Pose2D
import pytest

CFG = TrackerConfig()


def test_goal_resumes_from_rest_after_a_hold_and_is_reached():
    """Closed loop: stale odometry mid-goal holds it; it resumes from rest and succeeds."""
    cfg = replace(CFG, time_budget_margin_s=1.0)
    loop = ClosedLoop(PathTracker(cfg), Pose2D(0.0, 0.0, 0.0))
    tracker = loop.tracker
    goal = Pose2D(1.0, 0.5, math.radians(45.0))
    tracker.set_goal(goal, loop.pose, loop.time_s)
    v = 0.0
    while loop.time_s < 2.0:
        v, _ = loop.step()
    assert tracker.status is TrackerStatus.EXECUTING and v > 0.05
    # an outage longer than the whole budget (14.5 s), the wheels stopped meanwhile
    t_hold = loop.time_s
    loop.sim.set_wheel_targets(0.0, 0.0)
    while loop.time_s < t_hold + 30.0:
        assert tracker.hold(loop.time_s) == (0.0, 0.0)
        loop.sim.advance(0.05)
    assert tracker.status is TrackerStatus.EXECUTING and tracker.held
    assert max(map(abs, loop.sim.wheel_speeds_rad_s)) < 1e-3
    v_first, _ = loop.step()
    # resumed from rest: the first command after the hold is one acceleration step
    assert 0.0 < v_first <= cfg.limits.max_linear_accel_m_s2 * cfg.nominal_dt_s + 1e-9
    loop.run_until_done(60.0)
    assert tracker.status is TrackerStatus.SUCCEEDED, tracker.status_text
    assert tracker.held_s == pytest.approx(30.0, abs=0.06)
    # the outage spent none of the re-plan budget: as many as without it
    plain = ClosedLoop(PathTracker(cfg), Pose2D(0.0, 0.0, 0.0))
    plain.tracker.set_goal(goal, plain.pose, plain.time_s)
    assert plain.run_until_done(60.0) is TrackerStatus.SUCCEEDED
    assert tracker.replans == plain.tracker.replans
    p = loop.sim.pose
    assert math.hypot(p.x - goal.x, p.y - goal.y) <= cfg.xy_goal_tolerance_m + 0.002


def test_hold_without_a_goal_does_nothing():
    """Holding when idle or after the end gives zeros and starts no pause."""
    tracker = PathTracker(CFG)
    assert tracker.hold(1.0) == (0.0, 0.0) and not tracker.held
    pose = Pose2D(0.0, 0.0, 0.0)
    tracker.set_goal(Pose2D(1.0, 0.0, 0.0), pose, 2.0)
    tracker.hold(2.5)
    tracker.cancel()
    assert not tracker.held
    tracker.set_goal(Pose2D(1.0, 0.0, 0.0), pose, 3.0)
    assert tracker.held_s == 0.0 and not tracker.held
    with pytest.raises(ValueError):
        tracker.hold(math.nan)


def test_a_hold_is_not_a_stall():
    """The wheels stopped on hold for longer than stall_s: the goal resumes, not ABORTED."""
    tracker = PathTracker(CFG)
    pose = Pose2D(0.0, 0.0, 0.0)
    tracker.set_goal(Pose2D(1.0, 0.0, 0.0), pose, 0.0)
    t = 0.0
    for _ in range(10):                   # commanded, the odometry does not move yet
        t += 0.05
        tracker.compute(pose, (0.0, 0.0), t)
    while t < 3.0 * CFG.stall_s:
        t += 0.05
        tracker.hold(t)
    t += 0.05
    tracker.compute(pose, (0.0, 0.0), t)
    assert tracker.status is TrackerStatus.EXECUTING
