"""The whole controller core in closed loop on the simulator core (no rclpy)."""

from dataclasses import replace
import math

from navkf_ros.bench.closed_loop import ClosedLoop
from navkf_ros.bench.tracking import run_scenario, scenarios
from navkf_ros.core.controller import PathTracker, Phase, TrackerConfig, TrackerStatus
from navkf_ros.core.kinematics import angle_diff, Pose2D
import pytest

DEG = math.pi / 180.0
CFG = TrackerConfig()


def drive(goal, start=Pose2D(0.0, 0.0, 0.0), config=CFG, max_time_s=120.0, wheels='pid'):
    """Send ``goal`` and run until the tracker is done; return the loop."""
    loop = ClosedLoop(PathTracker(config), start, wheels=wheels)
    loop.tracker.set_goal(goal, loop.pose, loop.time_s)
    loop.run_until_done(max_time_s)
    return loop


def final_errors(loop, goal):
    """Return the position and heading error of the robot against ``goal``."""
    p = loop.sim.pose
    return math.hypot(p.x - goal.x, p.y - goal.y), abs(angle_diff(p.yaw, goal.yaw))


def peak_accels(loop):
    """Return the peak linear and angular acceleration over control periods."""
    speeds = [(0.0, 0.0)] + [(s.body_v_m_s, s.body_w_rad_s) for s in loop.samples]
    dt = loop.control_period_s
    return (max(abs(b[0] - a[0]) / dt for a, b in zip(speeds, speeds[1:])),
            max(abs(b[1] - a[1]) / dt for a, b in zip(speeds, speeds[1:])))


@pytest.mark.timeout(60)
@pytest.mark.parametrize('name', ['paper_1', 'paper_2'])
@pytest.mark.parametrize('law', ['quadratic_curve', 'pure_pursuit'])
def test_paper_goals_meet_the_targets(name, law):
    """
    Within 1 cm / 0.5 deg, at most 1.15 x the minimum time, no overshoot, limits kept.

    On the firmware's PID wheels (the default); the acceleration limits are the
    controller's, checked on ideal wheels (the PID's own overshoot of a ramp is the board's).
    """
    r = run_scenario(scenarios()[name], law)
    assert r.status == 'succeeded'
    assert r.err_xy_m <= 0.01 and r.err_yaw_rad <= 0.5 * DEG
    assert r.time_s <= 1.15 * r.t_min_s
    assert r.overshoot_m < 0.01
    r = run_scenario(scenarios()[name], law, wheels='ideal')
    assert r.status == 'succeeded'
    assert r.peak_accel_m_s2 <= CFG.limits.max_linear_accel_m_s2 * (1 + 1e-6)
    assert r.peak_ang_accel_rad_s2 <= CFG.limits.max_angular_accel_rad_s2 * (1 + 1e-6)


@pytest.mark.timeout(60)
def test_goal_behind_turns_then_drives_forwards():
    """Without reverse the robot turns round, drives there, and turns back."""
    goal = Pose2D(-1.5, 0.0, 0.0)
    loop = drive(goal)
    assert loop.tracker.status is TrackerStatus.SUCCEEDED
    err_xy, err_yaw = final_errors(loop, goal)
    assert err_xy <= CFG.xy_goal_tolerance_m + 0.002 and err_yaw <= 0.5 * DEG
    # never backed up, but for a final creep correction of millimetres
    backed = -sum(min(0.0, s.body_v_m_s) for s in loop.samples) * loop.control_period_s
    assert backed < 0.01
    assert max(abs(angle_diff(s.true_pose.yaw, 0.0)) for s in loop.samples) > 170 * DEG


@pytest.mark.timeout(60)
def test_goal_behind_is_backed_into_with_allow_reverse():
    """With allow_reverse the robot backs straight up without turning round."""
    goal = Pose2D(-1.5, 0.0, 0.0)
    loop = drive(goal, config=replace(CFG, allow_reverse=True))
    assert loop.tracker.status is TrackerStatus.SUCCEEDED
    assert final_errors(loop, goal)[0] <= CFG.xy_goal_tolerance_m + 0.002
    assert min(s.body_v_m_s for s in loop.samples) < -0.2
    assert max(abs(angle_diff(s.true_pose.yaw, 0.0)) for s in loop.samples) < 5 * DEG


@pytest.mark.timeout(60)
def test_goal_five_cm_to_the_side():
    """A tiny sideways goal is reached (turn, creep, turn back) without wandering off."""
    goal = Pose2D(0.0, 0.05, 0.0)
    loop = drive(goal)
    assert loop.tracker.status is TrackerStatus.SUCCEEDED
    err_xy, err_yaw = final_errors(loop, goal)
    assert err_xy <= CFG.xy_goal_tolerance_m + 0.002 and err_yaw <= 0.5 * DEG
    assert max(math.hypot(s.true_pose.x, s.true_pose.y - 0.025) for s in loop.samples) < 0.06
    assert loop.time_s < 10.0


@pytest.mark.timeout(60)
def test_pure_rotation_goal_turns_in_place():
    """Same position, heading +90 deg: the robot turns on the spot within the limits."""
    goal = Pose2D(0.0, 0.0, 90 * DEG)
    loop = drive(goal, wheels='ideal')
    assert loop.tracker.status is TrackerStatus.SUCCEEDED
    err_xy, err_yaw = final_errors(loop, goal)
    assert err_xy < 0.005 and err_yaw <= 0.5 * DEG
    assert max(abs(s.body_v_m_s) for s in loop.samples) < 1e-9
    assert peak_accels(loop)[1] <= CFG.limits.max_angular_accel_rad_s2 * (1 + 1e-6)


@pytest.mark.timeout(60)
def test_replaced_goal_is_followed_smoothly():
    """A new goal mid-run replaces the old one without breaking the acceleration limits."""
    loop = ClosedLoop(PathTracker(CFG), Pose2D(0.0, 0.0, 0.0), wheels='ideal')
    loop.tracker.set_goal(Pose2D(3.0, 0.0, 0.0), loop.pose, loop.time_s)
    loop.run_for(4.0)
    assert loop.tracker.status is TrackerStatus.EXECUTING
    assert loop.samples[-1].body_v_m_s > 0.25                      # cruising
    new_goal = Pose2D(1.0, 1.5, 90 * DEG)
    loop.tracker.set_goal(new_goal, loop.pose, loop.time_s)
    assert loop.tracker.goal == new_goal
    loop.run_until_done(120.0)
    assert loop.tracker.status is TrackerStatus.SUCCEEDED
    err_xy, err_yaw = final_errors(loop, new_goal)
    assert err_xy <= CFG.xy_goal_tolerance_m + 0.002 and err_yaw <= 0.5 * DEG
    a, alpha = peak_accels(loop)
    assert a <= CFG.limits.max_linear_accel_m_s2 * (1 + 1e-6)
    assert alpha <= CFG.limits.max_angular_accel_rad_s2 * (1 + 1e-6)


@pytest.mark.timeout(60)
def test_closed_path_through_its_own_goal_is_driven_round():
    """The 4 m square ends where it starts: it must be driven, not declared reached."""
    r = run_scenario(scenarios(0.5)['square'])
    assert r.status == 'succeeded'
    assert r.time_s > r.t_min_s * 0.9 and r.xte_max_m < 0.1
    xs = [x for x, _ in r.true_xy]
    assert max(xs) > 1.9


def test_cancel_and_idle_give_zero_commands():
    """No goal, or a cancelled one: (0, 0)."""
    tracker = PathTracker(CFG)
    pose = Pose2D(0.0, 0.0, 0.0)
    assert tracker.compute(pose, (0.0, 0.0), 0.0) == (0.0, 0.0)
    assert not tracker.cancel()
    tracker.set_goal(Pose2D(2.0, 0.0, 0.0), pose, 0.0)
    assert tracker.compute(pose, (0.0, 0.0), 0.05) != (0.0, 0.0)
    assert tracker.cancel() and tracker.status is TrackerStatus.CANCELED
    assert tracker.compute(pose, (0.0, 0.0), 0.1) == (0.0, 0.0)


def _stand(tracker, pose, t, duration_s=1.0):
    """Feed ``pose`` at rest every 50 ms for ``duration_s``; return the time."""
    end = t + duration_s
    while t < end and tracker.status is TrackerStatus.EXECUTING:
        t += 0.05
        tracker.compute(pose, (0.0, 0.0), t)
    return t


def test_end_of_path_far_beside_the_goal_replans_from_there():
    """Stopping 20 cm beside the goal: a new path from there, up to max_replans, then ABORTED."""
    tracker = PathTracker(CFG)
    goal = Pose2D(1.0, 0.0, 0.0)
    tracker.set_goal(goal, Pose2D(0.0, 0.0, 0.0), 0.0)
    tracker.compute(Pose2D(0.5, 0.0, 0.0), (0.3, 0.0), 0.05)
    t = 0.1
    for i in range(CFG.max_replans + 1):
        assert tracker.status is TrackerStatus.EXECUTING and tracker.replans == i
        th = tracker.path.end_tangent_rad
        beside = Pose2D(goal.x + 0.001 * math.cos(th) - 0.2 * math.sin(th),
                        goal.y + 0.001 * math.sin(th) + 0.2 * math.cos(th), th)
        t = _stand(tracker, beside, t)
        if i < CFG.max_replans:
            assert tracker.path.points_xy[0] == pytest.approx([beside.x, beside.y])
            assert tracker.path.goal == goal
    assert tracker.status is TrackerStatus.ABORTED
    assert 're-plans' in tracker.status_text


def test_end_of_path_just_beside_the_goal_backs_up_instead_of_replanning():
    """Stopping 2 cm beside the goal: a reverse creep, then a short path; no re-plan."""
    tracker = PathTracker(CFG)
    goal = Pose2D(1.0, 0.0, 0.0)
    tracker.set_goal(goal, Pose2D(0.0, 0.0, 0.0), 0.0)
    tracker.compute(Pose2D(0.5, 0.0, 0.0), (0.3, 0.0), 0.05)
    beside = Pose2D(1.001, 0.02, 0.0)
    t = _stand(tracker, beside, 0.1)
    assert tracker.status is TrackerStatus.EXECUTING and tracker.replans == 0
    assert tracker.phase is Phase.CORRECT
    v, w = tracker.compute(beside, (0.0, 0.0), t + 0.05)
    assert v < 0.0 and w == 0.0
    # backed up by correction_radius: a new, nearly straight path to the goal
    backed = Pose2D(beside.x - CFG.correction_radius_m, beside.y, 0.0)
    tracker.compute(backed, (0.0, 0.0), t + 0.1)
    assert tracker.replans == 0 and tracker.phase is not Phase.CORRECT
    assert tracker.path.points_xy[0] == pytest.approx([backed.x, backed.y])
    start_turn = math.atan2(goal.y - backed.y, goal.x - backed.x)
    assert abs(math.degrees(start_turn)) < 15.0


def test_overshoot_on_the_heading_line_creeps_back():
    """Coasting 3 cm past the goal along the heading: a straight reverse creep, no turn."""
    tracker = PathTracker(CFG)
    goal = Pose2D(1.0, 0.0, 0.0)
    tracker.set_goal(goal, Pose2D(0.0, 0.0, 0.0), 0.0)
    tracker.compute(Pose2D(0.5, 0.0, 0.0), (0.3, 0.0), 0.05)
    past = Pose2D(1.03, 0.001, 0.0)
    t = _stand(tracker, past, 0.1)
    assert tracker.phase is Phase.CORRECT and tracker.replans == 0
    v, w = tracker.compute(past, (0.0, 0.0), t + 0.05)
    assert v < 0.0 and w == 0.0


def test_non_finite_pose_raises():
    """A NaN in the pose is a ValueError (the node decides what to do)."""
    tracker = PathTracker(CFG)
    tracker.set_goal(Pose2D(1.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        tracker.compute(Pose2D(math.nan, 0.0, 0.0), (0.0, 0.0), 0.05)
    with pytest.raises(ValueError):
        tracker.set_goal(Pose2D(1.0, math.inf, 0.0), Pose2D(0.0, 0.0, 0.0), 0.0)


def test_bad_config_raises():
    """Configuration errors name the bad value."""
    with pytest.raises(ValueError, match='law'):
        TrackerConfig(law='stanley')
    with pytest.raises(ValueError, match='lookahead_min_m'):
        TrackerConfig(lookahead_min_m=1.0, lookahead_max_m=0.5)
    with pytest.raises(ValueError, match='xy_goal_tolerance_m'):
        TrackerConfig(xy_goal_tolerance_m=-1.0)
