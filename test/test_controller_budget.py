"""The goal's time budget: a goal not reached in time is aborted; time on hold is not spent."""

from dataclasses import replace

from navkf_ros.core.controller import PathTracker, TrackerConfig, TrackerStatus
from navkf_ros.core.kinematics import Pose2D
import pytest

#: budget = 1.0 * the minimum time + 1 s (the stall watch, which would end a goal whose
#: wheels never move much earlier, is set out of the way: test_controller_settle.py has it)
CFG = replace(TrackerConfig(), time_budget_factor=1.0, time_budget_margin_s=1.0,
              stall_s=1000.0)
#: the robot never moves
POSE = Pose2D(0.0, 0.0, 0.0)


def stalled_goal():
    """Return a tracker given a 1 m goal at t = 0, and its budget [s]."""
    tracker = PathTracker(CFG)
    tracker.set_goal(Pose2D(1.0, 0.0, 0.0), POSE, 0.0)
    return tracker, tracker.minimum_time_s + 1.0


def compute_while_executing(tracker, t, until_s):
    """Step the tracker every 50 ms from ``t`` while it executes; return the time."""
    while tracker.status is TrackerStatus.EXECUTING and t < until_s:
        t += 0.05
        tracker.compute(POSE, (0.0, 0.0), t)
    return t


def test_goal_not_reached_in_time_is_aborted():
    """A robot that never moves: ABORTED after factor * t_min + margin, then zeros."""
    tracker, budget = stalled_goal()
    t = compute_while_executing(tracker, 0.0, 60.0)
    assert tracker.status is TrackerStatus.ABORTED
    assert budget <= t <= budget + 0.1
    assert 'not reached' in tracker.status_text
    assert tracker.compute(POSE, (0.0, 0.0), t + 0.05) == (0.0, 0.0)


def test_held_time_is_not_in_the_budget():
    """A robot that never moves, held 100 s in between: aborted only after budget + hold."""
    tracker, budget = stalled_goal()
    t = 0.0
    for _ in range(10):
        t += 0.05
        tracker.compute(POSE, (0.0, 0.0), t)
    while t < 100.5:                      # odometry stale for 100 s
        t += 0.05
        assert tracker.hold(t) == (0.0, 0.0)
        assert tracker.held and tracker.status is TrackerStatus.EXECUTING
    t = compute_while_executing(tracker, t, 300.0)
    assert tracker.status is TrackerStatus.ABORTED
    assert not tracker.held
    assert tracker.held_s == pytest.approx(100.5 - 0.5, abs=0.06)
    assert budget + tracker.held_s <= t <= budget + tracker.held_s + 0.1
    assert 'on hold not counted' in tracker.status_text
