"""Reference paths: straight or curved goal paths, waypoint paths, projection."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from navkf_ros.core.controller.path import (
    FORWARD, path_from_waypoints, PathError, plan_to_goal, ReferencePath, REVERSE)
from navkf_ros.core.kinematics import angle_diff, Pose2D
import numpy as np
import pytest

DEG = math.pi / 180.0


def test_straight_line_when_goal_heading_matches_the_line():
    """The paper's run 2 goal (heading 45 deg at (10, 10)) is a straight line."""
    path = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(10.0, 10.0, 45 * DEG))
    assert len(path.points_xy) == 2
    assert path.length_m == pytest.approx(math.hypot(10.0, 10.0))
    assert path.direction == FORWARD
    assert path.goal == Pose2D(10.0, 10.0, 45 * DEG)


def test_curve_leaves_along_robot_heading_and_arrives_along_goal_heading():
    """A goal heading off the line gives a smooth curve with the two end tangents."""
    start, goal = Pose2D(0.0, 0.0, 20 * DEG), Pose2D(3.0, 1.0, -30 * DEG)
    path = plan_to_goal(start, goal)
    pts = path.points_xy
    assert len(pts) > 10
    assert pts[0] == pytest.approx([0.0, 0.0]) and pts[-1] == pytest.approx([3.0, 1.0])
    assert abs(angle_diff(path.start_tangent_rad, start.yaw)) < 1 * DEG
    assert abs(angle_diff(path.end_tangent_rad, goal.yaw)) < 1 * DEG
    # Smooth: no heading jump between consecutive segments larger than a few degrees.
    seg = pts[1:] - pts[:-1]
    headings = [math.atan2(dy, dx) for dx, dy in seg]
    assert max(abs(angle_diff(b, a)) for a, b in zip(headings, headings[1:])) < 3 * DEG
    # Longer than the chord, but not a detour.
    assert math.hypot(3.0, 1.0) < path.length_m < 1.3 * math.hypot(3.0, 1.0)


def test_goal_behind_is_a_straight_line_driven_forwards_without_reverse():
    """Behind the robot, facing away: the robot turns, drives the line, turns back."""
    path = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(-2.0, 0.0, 0.0))
    assert len(path.points_xy) == 2 and path.direction == FORWARD
    assert path.goal.yaw == 0.0


def test_goal_behind_is_driven_backwards_with_allow_reverse():
    """With reverse allowed, backing up needs no turn at all."""
    path = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(-2.0, 0.0, 0.0), allow_reverse=True)
    assert path.direction == REVERSE and len(path.points_xy) == 2
    assert path.travel_heading_rad(path.start_tangent_rad) == pytest.approx(0.0, abs=1e-12)


def test_goal_at_the_robot_is_a_point_path():
    """Same position, another heading: only a turn in place is left."""
    path = plan_to_goal(Pose2D(1.0, 2.0, 0.0), Pose2D(1.0, 2.0, 1.0), min_distance_m=0.005)
    assert path.is_point and path.length_m == 0.0 and path.goal.yaw == 1.0


def test_goal_to_the_side_is_a_line_not_a_loop():
    """5 cm to the side with the same heading: tangents 90 deg off the line are dropped."""
    path = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.05, 0.0))
    assert len(path.points_xy) == 2 and path.length_m == pytest.approx(0.05)


def test_non_finite_poses_are_rejected():
    """A NaN in a pose is a PathError (a ValueError), never a NaN path."""
    with pytest.raises(PathError):
        plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(math.nan, 0.0, 0.0))
    with pytest.raises(ValueError):
        path_from_waypoints([[0.0, 0.0], [1.0, math.inf]])
    with pytest.raises(PathError):
        ReferencePath([])


def test_projection_arc_length_and_signed_cross_track():
    """Left of the path is positive; the window keeps a loop from jumping ahead."""
    square = path_from_waypoints([[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]])
    assert square.length_m == pytest.approx(16.0)
    p = square.project(1.0, 0.2, 0.0, 2.0)
    assert p.s_m == pytest.approx(1.0) and p.cross_track_m == pytest.approx(0.2)
    p = square.project(1.0, -0.3, 0.0, 2.0)
    assert p.cross_track_m == pytest.approx(-0.3)
    # Near the start, which is also the end: the window decides.
    assert square.project(0.05, 0.01, 0.0, 1.0).s_m == pytest.approx(0.05)
    assert square.project(0.01, 0.05, 14.0, 17.0).s_m == pytest.approx(15.95)


def test_point_at_and_projection_extend_past_the_end():
    """Past the goal the path continues along its final tangent."""
    line = path_from_waypoints([[0, 0], [2, 0]])
    assert line.point_at(2.5) == pytest.approx((2.5, 0.0))
    assert line.point_at(-1.0) == pytest.approx((0.0, 0.0))
    p = line.project(2.3, 0.1)
    assert p.s_m == pytest.approx(2.3) and p.cross_track_m == pytest.approx(0.1)


def test_poses_resample_with_travel_headings():
    """Poses for RViz: evenly spaced, ending exactly in the goal pose."""
    path = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, 0.0))
    poses = path.poses(0.1)
    assert len(poses) == 11 and poses[-1] == path.goal
    assert all(abs(p.yaw) < 1e-9 for p in poses)
    back = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(-1.0, 0.0, 0.0), allow_reverse=True)
    assert all(abs(p.yaw) < 1e-9 for p in back.poses(0.25))


poses = st.builds(Pose2D, st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi))


@settings(max_examples=150, deadline=None)
@given(start=poses, goal=poses, reverse=st.booleans())
def test_any_goal_path_runs_from_start_to_goal(start, goal, reverse):
    """Every planned path starts at the robot, ends at the goal and is finite."""
    path = plan_to_goal(start, goal, allow_reverse=reverse)
    pts = path.points_xy
    assert pts[0] == pytest.approx([start.x, start.y]) or path.is_point
    assert pts[-1] == pytest.approx([goal.x, goal.y])
    assert path.goal.yaw == goal.yaw
    assert math.isfinite(path.length_m)
    if not path.is_point:
        # Never longer than a modest detour over the chord.
        assert path.length_m <= 1.5 * math.hypot(goal.x - start.x, goal.y - start.y) + 1e-9


def _path_turning(path):
    """Total absolute heading change along a path's polyline [rad]."""
    pts = path.points_xy
    heading = np.arctan2(np.diff(pts[:, 1]), np.diff(pts[:, 0]))
    return float(np.sum(np.abs(np.angle(np.exp(1j * np.diff(heading))))))


def test_curve_only_when_the_line_lies_between_the_headings():
    """The line between the headings: a curve turning one way only; an S-case: a line."""
    curve = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(0.5, 0.3, math.pi / 2))
    assert len(curve.points_xy) > 2
    assert _path_turning(curve) == pytest.approx(math.pi / 2, abs=math.radians(2.0))
    # both headings below the line (an S would turn 2 x 31 deg plus its swing): a line
    s_case = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(0.5, 0.3, 0.0))
    assert len(s_case.points_xy) == 2
    # leaving along the line, arriving 30 deg off it: a line and a final turn
    one_end = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, math.radians(30.0)))
    assert len(one_end.points_xy) == 2


def test_lookahead_curvature_of_a_path():
    """max_curvature finds a tight curve ahead and nothing on a straight line."""
    curve = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(0.5, 0.3, math.pi / 2))
    assert curve.max_curvature(0.0, curve.length_m) > 2.0
    line = plan_to_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, 0.0))
    assert line.max_curvature(0.0, 1.0) == 0.0
