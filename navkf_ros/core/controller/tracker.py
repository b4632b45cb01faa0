"""
The path tracker: reference path, look-ahead target, steering law, profile, goal checker.

:class:`PathTracker` is the whole controller, used unchanged by the ``quadratic_controller``
node and by the ``navkf_bench tracking`` benchmark:

1. the reference path comes from :func:`~navkf_ros.core.controller.path.plan_to_goal`
   (a goal pose) or is given (a waypoint plan); the robot first turns in place onto its
   first direction when it is more than ``align_tolerance_rad`` off it;
2. each period the robot is projected onto the path (arc length ``s``, forward only) and
   the target is taken ``S = S_max / (1 + rho |A_prev|)`` further along the path (clamped
   to ``[lookahead_min, S_max]``, shortened on tight curves and near the end; forward
   only; past the end the path continues along its final tangent);
3. the law (quadratic curve or pure pursuit) gives a speed and a curvature, or a turn in
   place when the target is more than ``rotate_enter_bearing`` to the side (left again
   below ``rotate_exit_bearing``);
4. :class:`~navkf_ros.core.controller.velocity_profile.VelocityProfile` applies the
   limits and the approach slow-down, braking ``|measured speed| * wheel_lag_s`` early;
5. :class:`~navkf_ros.core.controller.goal_checker.GoalChecker` latches the position; the
   robot turns to the goal heading, the command brakes to zero, and the goal SUCCEEDS on
   a measured standstill (:class:`~navkf_ros.core.controller.settle.Standstill`) inside
   the tolerances. Stopped outside them, it is corrected from where it stands (a turn, a
   straight creep, or a back-up and a short path), up to ``max_corrections`` times.

A robot stopped further than ``correction_radius_m`` from the goal gets a new path, up to
``max_replans`` times; a command at the floors the odometry does not follow for
``stall_s`` ABORTS; so does a goal not reached within ``time_budget_factor`` times its
minimum time plus ``time_budget_margin_s``. Time on :meth:`PathTracker.hold` (the caller
stopped the wheels: odometry stale) is not counted against that budget.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence, Tuple

from navkf_ros.core.controller.config import LAWS, Phase, TrackerConfig, TrackerStatus
from navkf_ros.core.controller.goal_checker import GoalChecker
from navkf_ros.core.controller.path import (
    path_from_waypoints, path_minimum_time_s, plan_to_goal, Projection, ReferencePath,
    REVERSE)
from navkf_ros.core.controller.settle import HeadingPulse, StallWatch, Standstill
from navkf_ros.core.controller.steering import steer
from navkf_ros.core.controller.velocity_profile import VelocityProfile
from navkf_ros.core.kinematics import angle_diff, Pose2D

__all__ = ['LAWS', 'path_minimum_time_s', 'PathTracker', 'Phase', 'TrackerConfig',
           'TrackerDebug', 'TrackerStatus']


#: share of ``wheel_lag`` the robot still travels after the command goes to zero: the
#: firmware's ``m 0 0`` zeroes the PWM at once (the motors coast on their own inertia), while
#: on a decelerating ramp the PID's PWM falls behind by the whole lag
STOP_LAG = 0.3


class TrackerDebug(NamedTuple):
    """What the last :meth:`PathTracker.compute` saw and decided (for logs and plots)."""

    phase: Phase
    s_m: float
    cross_track_m: float
    remaining_m: float
    lookahead_m: float
    target_xy: Tuple[float, float]
    bearing_rad: float


class PathTracker:
    """
    The controller: ``set_goal`` / ``set_plan``, then ``compute(pose, twist, t)`` each period.

    ``compute`` returns ``(v [m/s], w [rad/s])``; ``(0, 0)`` unless a goal is executing.
    The caller converts to wheel speeds (:func:`navkf_ros.core.kinematics.inverse_kinematics`).
    """

    def __init__(self, config: Optional[TrackerConfig] = None) -> None:
        self.config = config if config is not None else TrackerConfig()
        cfg = self.config
        self._curvature = LAWS[cfg.law]
        self._profile = VelocityProfile(
            cfg.limits, cfg.approach_gain_1_s, cfg.rotate_gain_1_s,
            min_linear_speed_m_s=cfg.min_linear_speed_m_s,
            min_angular_speed_rad_s=cfg.min_angular_speed_rad_s)
        self._checker = GoalChecker(cfg.xy_goal_tolerance_m, cfg.yaw_goal_tolerance_rad)
        self._status = TrackerStatus.IDLE
        self._reason = ''
        self._path: Optional[ReferencePath] = None
        self._phase = Phase.DONE
        self._debug: Optional[TrackerDebug] = None
        self._t_min = 0.0
        self._t_start = 0.0
        self._t_prev: Optional[float] = None
        self._init_motion = True
        self._s = 0.0
        self._proj = Projection(0.0, 0.0)
        self._s_target = 0.0
        self._a_prev = 0.0
        self._replans = 0
        self._held_since: Optional[float] = None
        self._held_s = 0.0
        self._twist = (0.0, 0.0)
        self._corrections = 0
        self._last_correction: Optional[Tuple[float, float]] = None
        self._creep_origin = (0.0, 0.0, 0.0)
        self._creep_dist = 0.0
        self._after_creep: Optional[Pose2D] = None
        self._standstill = Standstill(cfg.standstill_linear_m_s, cfg.standstill_angular_rad_s,
                                      cfg.standstill_dwell_s)
        self._pulse = HeadingPulse(math.radians(3.0))
        self._stall = StallWatch(cfg.min_linear_speed_m_s, cfg.min_angular_speed_rad_s,
                                 self._standstill, cfg.stall_s)

    # --- goals -------------------------------------------------------------------------

    def set_goal(self, goal: Pose2D, pose: Pose2D, t_s: float) -> ReferencePath:
        """Start (or replace the current goal with) a goal pose; return the reference path."""
        path = plan_to_goal(pose, goal, allow_reverse=self.config.allow_reverse,
                            min_distance_m=self.config.xy_goal_tolerance_m)
        self._start(path, pose, t_s)
        return path

    def set_plan(self, waypoints_xy: Sequence[Sequence[float]], pose: Pose2D, t_s: float,
                 goal_yaw_rad: Optional[float] = None) -> ReferencePath:
        """Start (or replace the current goal with) a waypoint path, driven forwards."""
        path = path_from_waypoints(waypoints_xy, goal_yaw_rad)
        self._start(path, pose, t_s)
        return path

    def cancel(self) -> bool:
        """Cancel the executing goal; False when there is none."""
        if self._status is not TrackerStatus.EXECUTING:
            return False
        self._finish(TrackerStatus.CANCELED, 'canceled')
        return True

    def abort(self, reason: str) -> bool:
        """Abort the executing goal (the node's decision); False when there is none."""
        if self._status is not TrackerStatus.EXECUTING:
            return False
        self._finish(TrackerStatus.ABORTED, reason)
        return True

    def hold(self, t_s: float) -> Tuple[float, float]:
        """
        Pause the executing goal at ``t_s``: the wheels are stopped from outside.

        For as long as the caller holds instead of calling :meth:`compute` (the pose is
        not known: odometry stale), the rate limiter rests and the time does not count
        against the goal's time budget; the next :meth:`compute` resumes from rest.
        Returns the command, ``(0, 0)``.
        """
        if not math.isfinite(t_s):
            raise ValueError(f'time must be finite, got {t_s}')
        self._profile.reset(0.0, 0.0)
        self._stall.reset()
        self._standstill.reset()
        if self._status is TrackerStatus.EXECUTING and self._held_since is None:
            self._held_since = t_s
        return 0.0, 0.0

    @property
    def held(self) -> bool:
        """Tell whether the executing goal is on :meth:`hold`."""
        return self._held_since is not None

    @property
    def held_s(self) -> float:
        """Time the current goal spent on :meth:`hold` so far (not in its budget) [s]."""
        return self._held_s

    # --- state -------------------------------------------------------------------------

    @property
    def status(self) -> TrackerStatus:
        """Status of the current (or last) goal."""
        return self._status

    @property
    def status_text(self) -> str:
        """Why the goal ended (or what it is doing)."""
        return self._reason if self._status is not TrackerStatus.EXECUTING \
            else self._phase.value

    @property
    def phase(self) -> Phase:
        """Return the current phase."""
        return self._phase

    @property
    def path(self) -> Optional[ReferencePath]:
        """Return the current reference path, or None before the first goal."""
        return self._path

    @property
    def goal(self) -> Optional[Pose2D]:
        """Return the current goal pose (None before the first goal)."""
        return self._path.goal if self._path is not None else None

    @property
    def minimum_time_s(self) -> float:
        """Minimum time the limits allow for the current path, from where it started [s]."""
        return self._t_min

    @property
    def debug(self) -> Optional[TrackerDebug]:
        """Return what the last compute saw (None before the first)."""
        return self._debug

    @property
    def last_correction(self) -> Optional[Tuple[float, float]]:
        """Return (distance [m], heading error [rad]) at the last correction, or None."""
        return self._last_correction

    @property
    def corrections(self) -> int:
        """Return how often the current goal was corrected (turned back, crept)."""
        return self._corrections

    @property
    def replans(self) -> int:
        """How many times the current goal was re-planned."""
        return self._replans

    # --- the control step --------------------------------------------------------------

    def compute(self, pose: Pose2D, twist: Tuple[float, float], t_s: float
                ) -> Tuple[float, float]:
        """
        One control step: the command for the robot at ``pose`` moving with ``twist``.

        ``twist`` is ``(v [m/s], w [rad/s])``; it seeds the rate limiter on the first
        step of a goal that did not replace a running one.

        Raises
        ------
        ValueError
            ``pose`` or ``twist`` is not finite.

        """
        if not all(math.isfinite(v) for v in (*pose, *twist, t_s)):
            raise ValueError(f'pose, twist and time must be finite, got {pose}, {twist}, {t_s}')
        if self._status is not TrackerStatus.EXECUTING or self._path is None:
            return 0.0, 0.0
        cfg = self.config
        if self._held_since is not None:
            # resume after a hold: the outage is not the goal's time, and it restarts
            # from rest (the profile was reset by hold)
            self._held_s += max(0.0, t_s - self._held_since)
            self._held_since = None
            self._t_prev = None
        dt = cfg.nominal_dt_s if self._t_prev is None else \
            min(cfg.max_dt_s, max(0.0, t_s - self._t_prev))
        self._t_prev = t_s
        if self._init_motion:
            self._profile.reset(*twist)
            self._init_motion = False
        elapsed_s = t_s - self._t_start - self._held_s
        if elapsed_s > cfg.time_budget_factor * self._t_min + cfg.time_budget_margin_s:
            held = f', {self._held_s:.1f} s on hold not counted' if self._held_s > 0.0 else ''
            self._finish(TrackerStatus.ABORTED,
                         f'goal not reached in {elapsed_s:.1f} s '
                         f'(minimum {self._t_min:.1f} s{held})')
            return 0.0, 0.0

        self._twist = twist
        cmd = self._phase_step(pose, t_s, dt)
        if self._status is not TrackerStatus.EXECUTING:
            return 0.0, 0.0
        stalled = self._stall.update(cmd, twist, t_s)
        if stalled > cfg.stall_s:
            self._finish(TrackerStatus.ABORTED,
                         f'the wheels do not move: ({cmd[0]:.3f} m/s, {cmd[1]:.3f} rad/s) '
                         f'commanded for {stalled:.1f} s with the odometry at rest (speed '
                         'floors below what the motor board executes?)')
            return 0.0, 0.0
        return cmd

    def _phase_step(self, pose: Pose2D, t_s: float, dt: float) -> Tuple[float, float]:
        cfg = self.config
        path = self._path
        assert path is not None
        goal = path.goal
        if self._phase is Phase.ALIGN:
            err = angle_diff(path.travel_heading_rad(path.start_tangent_rad), pose.yaw)
            self._debug = TrackerDebug(self._phase, 0.0, 0.0, path.length_m, 0.0,
                                       (goal.x, goal.y), err)
            if abs(self._lagged(err, self._twist[1], STOP_LAG)) <= cfg.align_tolerance_rad:
                self._phase = Phase.TRACK
            else:
                return self._profile.rotate(self._lagged(err, self._twist[1]), dt)
        if self._phase in (Phase.ROTATE_TO_PATH, Phase.TRACK):
            if path.is_point or self._at_goal_position(pose):
                self._phase = Phase.ROTATE_TO_HEADING
            else:
                return self._track(pose, dt)
        if self._phase is Phase.CORRECT:
            left = self._creep_left(pose)
            self._debug = TrackerDebug(self._phase, self._s, 0.0, abs(left), 0.0,
                                       (goal.x, goal.y), 0.0)
            if self._phase is not Phase.CORRECT:
                return self._profile.stop(dt)     # backed up: a new path follows
            if left != 0.0:
                return self._profile.track(math.copysign(cfg.limits.max_linear_speed_m_s,
                                                         left), 0.0, abs(left), dt)
            self._phase = Phase.SETTLE
        if self._phase is Phase.ROTATE_TO_HEADING and self._pulse.active:
            if self._pulse.step(t_s):
                w_now = self._profile.command[1]
                step = cfg.limits.max_angular_accel_rad_s2 * dt
                w = w_now + max(-step, min(step, self._pulse.sign * cfg.min_angular_speed_rad_s
                                           - w_now))
                self._profile.reset(0.0, w)
                return 0.0, w
            self._phase = Phase.SETTLE
        if self._phase is Phase.ROTATE_TO_HEADING:
            err = self._checker.heading_error_rad(pose, goal)
            self._debug = TrackerDebug(self._phase, self._s, 0.0, 0.0, 0.0,
                                       (goal.x, goal.y), err)
            if abs(self._lagged(err, self._twist[1], STOP_LAG)) <= cfg.yaw_goal_tolerance_rad:
                self._phase = Phase.SETTLE
            else:
                return self._profile.rotate(self._lagged(err, self._twist[1]), dt)
        if self._phase is Phase.SETTLE:
            cmd = self._profile.stop(dt)
            if cmd != (0.0, 0.0) or not self._standstill.update(self._twist, t_s):
                return cmd
            return self._settled(pose, dt)
        return 0.0, 0.0

    def _lagged(self, remaining: float, measured_speed: float, share: float = 1.0) -> float:
        """Return what is left after the wheels' lag: ``|speed| * lag * share`` less, signed."""
        left = abs(remaining) - abs(measured_speed) * self.config.wheel_lag_s * share
        return math.copysign(max(0.0, left), remaining)

    def _settled(self, pose: Pose2D, dt: float) -> Tuple[float, float]:
        """At measured standstill: succeed inside the tolerances, else correct."""
        cfg = self.config
        goal = self._path.goal
        dist = math.hypot(goal.x - pose.x, goal.y - pose.y)
        err = self._checker.heading_error_rad(pose, goal)
        if dist <= cfg.xy_goal_tolerance_m and abs(err) <= cfg.yaw_goal_tolerance_rad:
            self._finish(TrackerStatus.SUCCEEDED, 'goal reached')
            return 0.0, 0.0
        if not self._count_correction(dist, err):
            return 0.0, 0.0
        self._standstill.reset()
        if dist <= cfg.xy_goal_tolerance_m:
            # coasted past the heading: turn back (a small error by a timed pulse)
            self._phase = Phase.ROTATE_TO_HEADING
            self._pulse.start(err, self._t_prev)
            return 0.0, 0.0
        return self._correct(pose, dt)

    def _count_correction(self, dist: float, err: float) -> bool:
        self._corrections += 1
        self._last_correction = (dist, err)
        if self._corrections <= self.config.max_corrections:
            return True
        self._finish(TrackerStatus.ABORTED,
                     f'goal not reached after {self.config.max_corrections} corrections: '
                     f'{dist * 1000:.1f} mm, {math.degrees(err):.2f} deg off')
        return False

    def _correct(self, pose: Pose2D, dt: float) -> Tuple[float, float]:
        """
        Correct a robot stopped near the goal but outside the position tolerance.

        Goal on (or near) the line of its heading: creep straight to it, forwards or
        backwards. Off to the side: back up along the heading until the goal is
        ``correction_radius_m`` ahead, then drive a new (nearly straight) path to it.
        Further than ``correction_radius_m``: a new path from here (a re-plan).
        """
        cfg = self.config
        goal = self._path.goal
        dx, dy = goal.x - pose.x, goal.y - pose.y
        if math.hypot(dx, dy) > cfg.correction_radius_m:
            return self._replan(pose, dt)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        gx, gy = c * dx + s * dy, -s * dx + c * dy
        self._creep_origin = (pose.x, pose.y, pose.yaw)
        if abs(gy) <= 0.5 * cfg.xy_goal_tolerance_m:
            self._creep_dist, self._after_creep = gx, None
        else:
            self._creep_dist = min(0.0, gx - cfg.correction_radius_m)
            self._after_creep = goal
        self._checker.reset()
        self._phase = Phase.CORRECT
        return self._profile.stop(dt)

    def _creep_left(self, pose: Pose2D) -> float:
        x0, y0, yaw0 = self._creep_origin
        along = (pose.x - x0) * math.cos(yaw0) + (pose.y - y0) * math.sin(yaw0)
        left = self._creep_dist - along
        done = abs(self._lagged(left, self._twist[0], STOP_LAG)) <= \
            0.25 * self.config.xy_goal_tolerance_m
        if done and self._after_creep is not None:
            # backed up: a fresh straight path to the goal, without counting a re-plan
            goal, self._after_creep = self._after_creep, None
            self._set_path(plan_to_goal(pose, goal, allow_reverse=False,
                                        min_distance_m=self.config.xy_goal_tolerance_m))
            self._phase = Phase.SETTLE if self._path.is_point else Phase.ALIGN
            return 0.0
        return 0.0 if done else left

    def _at_goal_position(self, pose: Pose2D) -> bool:
        # Project first: the latch only counts on the final stretch of the path, so a
        # path that passes its own goal early (a closed loop) is still driven.
        cfg = self.config
        path = self._path
        assert path is not None
        window = max(cfg.search_window_m, 2.0 * cfg.lookahead_max_m)
        self._proj = path.project(pose.x, pose.y, self._s - 0.05, self._s + window)
        self._s = max(self._s, self._proj.s_m)
        if path.length_m - self._s > cfg.lookahead_max_m + cfg.xy_goal_tolerance_m:
            return False
        return self._checker.check_position(pose, path.goal)

    def _track(self, pose: Pose2D, dt: float) -> Tuple[float, float]:
        cfg = self.config
        path = self._path
        assert path is not None
        proj = self._proj
        remaining = path.length_m - self._s
        lookahead = min(cfg.lookahead_max_m, max(
            cfg.lookahead_min_m,
            cfg.lookahead_max_m / (1.0 + cfg.lookahead_gain_m * abs(self._a_prev))))
        # near the end the target comes no further than the end itself (at least
        # lookahead_min): a small lateral offset still asks for a turn the wheels'
        # whole counts per frame can execute
        lookahead = min(lookahead, max(cfg.lookahead_min_m, remaining))
        kappa = path.max_curvature(self._s, self._s + lookahead)
        if kappa * lookahead > cfg.lookahead_turn_rad:
            lookahead = max(cfg.lookahead_min_m, cfg.lookahead_turn_rad / kappa)
        self._s_target = max(self._s_target, self._s + lookahead)
        tx, ty = path.point_at(self._s_target)
        travel_yaw = pose.yaw + (math.pi if path.direction == REVERSE else 0.0)
        dx, dy = tx - pose.x, ty - pose.y
        c, s = math.cos(travel_yaw), math.sin(travel_yaw)
        e_x, e_y = c * dx + s * dy, -s * dx + c * dy
        if remaining <= 0.25 * cfg.xy_goal_tolerance_m:
            # At the end of the path but not at the goal: stop, then correct from there.
            self._phase = Phase.SETTLE
            return self._profile.stop(dt)
        max_bearing = cfg.rotate_exit_bearing_rad if self._phase is Phase.ROTATE_TO_PATH \
            else cfg.rotate_enter_bearing_rad
        law = steer(e_x, e_y, cfg.limits.max_linear_speed_m_s, self._curvature, False,
                    max_bearing)
        self._debug = TrackerDebug(self._phase, self._s, proj.cross_track_m, remaining,
                                   lookahead, (tx, ty), law.bearing_rad)
        if law.rotate_in_place:
            self._phase = Phase.ROTATE_TO_PATH
            return self._profile.rotate(law.bearing_rad, dt)
        self._phase = Phase.TRACK
        self._a_prev = law.curve_coefficient
        sign = -1.0 if path.direction == REVERSE else 1.0
        return self._profile.track(sign * law.v_m_s, sign * law.curvature_1_m,
                                   self._lagged(remaining, self._twist[0]), dt)

    def _replan(self, pose: Pose2D, dt: float) -> Tuple[float, float]:
        assert self._path is not None
        self._replans += 1
        if self._replans > self.config.max_replans:
            self._finish(TrackerStatus.ABORTED,
                         f'goal position not reached after {self.config.max_replans} '
                         're-plans')
            return 0.0, 0.0
        goal = self._path.goal
        self._set_path(plan_to_goal(pose, goal, allow_reverse=self.config.allow_reverse,
                                    min_distance_m=self.config.xy_goal_tolerance_m))
        return self._profile.stop(dt)

    # --- internals ---------------------------------------------------------------------

    def _start(self, path: ReferencePath, pose: Pose2D, t_s: float) -> None:
        if not all(math.isfinite(v) for v in (*pose, t_s)):
            raise ValueError(f'pose and time must be finite, got {pose}, {t_s}')
        self._init_motion = self._status is not TrackerStatus.EXECUTING
        self._set_path(path)
        self._replans = 0
        self._corrections = 0
        self._last_correction = None
        self._pulse.reset()
        self._held_since = None
        self._held_s = 0.0
        self._stall.reset()
        self._t_start = t_s
        self._t_prev = None
        self._t_min = path_minimum_time_s(path, pose, self.config.limits)
        self._status = TrackerStatus.EXECUTING
        self._reason = ''

    def _set_path(self, path: ReferencePath) -> None:
        self._path = path
        self._checker.reset()
        self._standstill.reset()
        self._s = 0.0
        self._s_target = 0.0
        self._a_prev = 0.0
        self._phase = Phase.ROTATE_TO_HEADING if path.is_point else Phase.ALIGN

    def _finish(self, status: TrackerStatus, reason: str) -> None:
        self._held_since = None
        self._status = status
        self._reason = reason
        self._phase = Phase.DONE
        self._profile.reset(0.0, 0.0)
