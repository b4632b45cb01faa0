"""
Reference paths for the tracking controller: building them and measuring against them.

A :class:`ReferencePath` is a polyline, densely sampled, travelled from its first point
to its last, forwards or (``direction = -1``) backwards, ending in a goal pose. It answers
the questions the controller and the benchmark ask: the point at an arc length (beyond the
end it continues straight along the final tangent, so a look-ahead never runs out), the
projection of the robot onto it (arc length and signed cross-track distance, searched in a
window so the answer cannot jump to a far part of a path that comes back near itself).

:func:`plan_to_goal` builds the path from the robot's pose to a goal pose: a cubic Bezier
curve leaving along the robot's heading and arriving along the goal's when the line to
the goal lies between the two headings, otherwise a straight line (turned onto in place).
:func:`path_from_waypoints` takes a waypoint path (a ``plan``).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence, Tuple

from navkf_ros.core.controller.velocity_profile import minimum_time_s, MotionLimits
from navkf_ros.core.kinematics import angle_diff, Pose2D, wrap_angle
import numpy as np

FORWARD = 1
REVERSE = -1


class PathError(ValueError):
    """A path cannot be built from the given points (too few, not finite)."""


class Projection(NamedTuple):
    """
    The robot's position projected onto a path.

    Attributes
    ----------
    s_m
        Arc length of the nearest point [m]; beyond the end it grows past ``length_m``
        (the path continues straight along its final tangent).
    cross_track_m
        Signed distance from the path [m], positive to the left of the direction of
        increasing arc length.

    """

    s_m: float
    cross_track_m: float


class ReferencePath:
    """
    A polyline path with arc length, a travel direction and a goal pose.

    Parameters
    ----------
    points_xy
        Vertices, shape (N, 2), N >= 1 [m]. Consecutive duplicates are dropped; a single
        (distinct) point is a *point path*: only a rotation to ``goal_yaw_rad`` is left.
    goal_yaw_rad
        Heading the robot should have at the end [rad]. None: the final tangent (turned
        by pi for a reverse path), or 0 for a point path.
    direction
        :data:`FORWARD` (the robot drives forwards along it) or :data:`REVERSE`.

    """

    def __init__(self, points_xy: Sequence[Sequence[float]] | np.ndarray,
                 goal_yaw_rad: Optional[float] = None, direction: int = FORWARD) -> None:
        pts = np.asarray(points_xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise PathError(f'a path needs points of shape (N, 2), got {pts.shape}')
        if not np.all(np.isfinite(pts)):
            raise PathError('path points must be finite')
        if direction not in (FORWARD, REVERSE):
            raise PathError(f'direction must be 1 or -1, got {direction!r}')
        if goal_yaw_rad is not None and not math.isfinite(goal_yaw_rad):
            raise PathError(f'goal yaw must be finite, got {goal_yaw_rad!r}')
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.hypot(*(pts[1:] - pts[:-1]).T) > 1e-9
        pts = pts[keep]
        self._xy = pts
        self.direction = direction
        seg = pts[1:] - pts[:-1]
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._s = np.concatenate(([0.0], np.cumsum(seg_len)))
        self._seg = seg
        self._seg_len = seg_len
        self._kappa = _vertex_curvature(seg, seg_len)
        if len(pts) >= 2:
            self._start_tangent = math.atan2(seg[0, 1], seg[0, 0])
            self._end_tangent = math.atan2(seg[-1, 1], seg[-1, 0])
        else:
            self._start_tangent = self._end_tangent = 0.0
        if goal_yaw_rad is None:
            goal_yaw_rad = 0.0 if self.is_point else wrap_angle(
                self._end_tangent + (math.pi if direction == REVERSE else 0.0))
        self.goal = Pose2D(float(pts[-1, 0]), float(pts[-1, 1]), float(goal_yaw_rad))

    @property
    def length_m(self) -> float:
        """Total arc length [m] (0 for a point path)."""
        return float(self._s[-1])

    @property
    def is_point(self) -> bool:
        """Return True for a single-point path (only a turn in place is left)."""
        return len(self._xy) < 2

    @property
    def points_xy(self) -> np.ndarray:
        """Return the vertices, shape (N, 2) [m] (a copy)."""
        return self._xy.copy()

    @property
    def start_tangent_rad(self) -> float:
        """Direction of increasing arc length at the start [rad]."""
        return self._start_tangent

    @property
    def end_tangent_rad(self) -> float:
        """Direction of increasing arc length at the end [rad]."""
        return self._end_tangent

    def travel_heading_rad(self, tangent_rad: float) -> float:
        """Heading of the robot body when it moves along ``tangent_rad`` on this path."""
        return wrap_angle(tangent_rad + (math.pi if self.direction == REVERSE else 0.0))

    def max_curvature(self, s_from_m: float, s_to_m: float) -> float:
        """Largest curvature of the path between two arc lengths [1/m] (0 past the end)."""
        if len(self._kappa) == 0 or s_to_m <= 0.0 or s_from_m >= self.length_m:
            return 0.0
        lo = int(np.searchsorted(self._s, s_from_m, side='left'))
        hi = int(np.searchsorted(self._s, s_to_m, side='right'))
        # interior vertices are 1 .. N-2; _kappa[i - 1] belongs to vertex i
        lo, hi = max(lo, 1), min(hi, len(self._s) - 1)
        if hi <= lo:
            return 0.0
        return float(np.max(self._kappa[lo - 1:hi - 1]))

    def point_at(self, s_m: float) -> Tuple[float, float]:
        """Point at arc length ``s_m``; clamped before the start, extended past the end."""
        if self.is_point or s_m <= 0.0:
            return float(self._xy[0, 0]), float(self._xy[0, 1])
        length = self.length_m
        if s_m >= length:
            extra = s_m - length
            return (float(self._xy[-1, 0]) + extra * math.cos(self._end_tangent),
                    float(self._xy[-1, 1]) + extra * math.sin(self._end_tangent))
        i = int(np.searchsorted(self._s, s_m, side='right')) - 1
        f = (s_m - self._s[i]) / self._seg_len[i]
        return (float(self._xy[i, 0] + f * self._seg[i, 0]),
                float(self._xy[i, 1] + f * self._seg[i, 1]))

    def project(self, x_m: float, y_m: float, s_min_m: float = 0.0,
                s_max_m: float = math.inf) -> Projection:
        """
        Project a point onto the path, searching only segments within [s_min_m, s_max_m].

        Beyond the last vertex the path continues along its final tangent, so a robot
        that has passed the goal gets ``s_m > length_m`` (and a cross-track measured from
        that extension).
        """
        if self.is_point:
            return Projection(0.0, 0.0)
        lo = max(0, int(np.searchsorted(self._s, s_min_m, side='right')) - 1)
        hi = min(len(self._seg), int(np.searchsorted(self._s, s_max_m, side='left')) + 1)
        lo = min(lo, len(self._seg) - 1)
        hi = max(hi, lo + 1)
        a = self._xy[lo:hi]
        d = self._seg[lo:hi]
        seg_len = self._seg_len[lo:hi]
        rel = np.array([x_m, y_m]) - a
        f = np.clip((rel[:, 0] * d[:, 0] + rel[:, 1] * d[:, 1]) / (seg_len * seg_len), 0.0, 1.0)
        px = a[:, 0] + f * d[:, 0]
        py = a[:, 1] + f * d[:, 1]
        dist2 = (x_m - px) ** 2 + (y_m - py) ** 2
        k = int(np.argmin(dist2))
        i = lo + k
        s = float(self._s[i] + f[k] * seg_len[k])
        ux, uy = d[k] / seg_len[k]
        rx, ry = x_m - a[k, 0], y_m - a[k, 1]
        if i == len(self._seg) - 1 and f[k] >= 1.0:
            # Past the end: measure along the straight extension of the last segment.
            along = rx * ux + ry * uy
            s = float(self._s[i] + along)
        cross = float(ux * ry - uy * rx)
        if 0.0 < f[k] < 1.0 or (i == len(self._seg) - 1 and f[k] >= 1.0):
            return Projection(s, cross)
        # At a vertex the sign comes from the side of the nearer segment's line, the
        # magnitude from the distance to the vertex itself.
        dist = math.sqrt(float(dist2[k]))
        return Projection(s, math.copysign(dist, cross) if dist > 0.0 else 0.0)

    def cross_track_m(self, x_m: float, y_m: float) -> float:
        """Signed distance from the nearest point of the whole path [m]."""
        return self.project(x_m, y_m).cross_track_m

    def resampled(self, spacing_m: float) -> np.ndarray:
        """Points every ``spacing_m`` of arc length, ends included, shape (M, 2)."""
        if spacing_m <= 0.0 or not math.isfinite(spacing_m):
            raise ValueError(f'spacing must be positive, got {spacing_m!r}')
        if self.is_point:
            return self._xy.copy()
        n = max(1, int(math.ceil(self.length_m / spacing_m)))
        s = np.linspace(0.0, self.length_m, n + 1)
        return np.array([np.interp(s, self._s, self._xy[:, 0]),
                         np.interp(s, self._s, self._xy[:, 1])]).T

    def poses(self, spacing_m: float) -> list[Pose2D]:
        """Poses along the path every ``spacing_m`` (headings the robot body would have)."""
        pts = self.resampled(spacing_m)
        if len(pts) < 2:
            return [self.goal]
        out = []
        for j, (x, y) in enumerate(pts):
            k = min(j, len(pts) - 2)
            tangent = math.atan2(pts[k + 1, 1] - pts[k, 1], pts[k + 1, 0] - pts[k, 0])
            out.append(Pose2D(float(x), float(y), self.travel_heading_rad(tangent)))
        out[-1] = self.goal
        return out


def _vertex_curvature(seg: np.ndarray, seg_len: np.ndarray) -> np.ndarray:
    """Curvature at each interior vertex: turn angle over the mean of its two segments."""
    if len(seg) < 2:
        return np.zeros(0)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs(np.angle(np.exp(1j * (heading[1:] - heading[:-1]))))
    return turn / (0.5 * (seg_len[1:] + seg_len[:-1]))


def _check_pose(name: str, pose: Pose2D) -> None:
    if not all(math.isfinite(v) for v in pose):
        raise PathError(f'{name} pose must be finite, got {tuple(pose)!r}')


def _bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray,
            spacing_m: float) -> np.ndarray:
    approx = (np.linalg.norm(p1 - p0) + np.linalg.norm(p2 - p1) + np.linalg.norm(p3 - p2))
    n = max(8, int(math.ceil(2.0 * approx / spacing_m)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    u = 1.0 - t
    return u ** 3 * p0 + 3.0 * u * u * t * p1 + 3.0 * u * t * t * p2 + t ** 3 * p3


def plan_to_goal(start: Pose2D, goal: Pose2D, *, allow_reverse: bool = False,
                 min_distance_m: float = 1e-3, straight_tolerance_rad: float = math.radians(1.0),
                 max_tangent_angle_rad: float = math.radians(60.0), handle_ratio: float = 0.4,
                 spacing_m: float = 0.01) -> ReferencePath:
    """
    Build the reference path from ``start`` to ``goal``.

    * Goal within ``min_distance_m``: a point path (rotate in place to the goal heading).
    * Direction: forwards, or backwards when ``allow_reverse`` and driving backwards needs
      less turning (sum of the start and end heading changes against the line).
    * A cubic Bezier curve leaving along the robot's travel heading and arriving along
      the goal's (control handles ``handle_ratio`` times the distance) only when the
      line to the goal lies strictly between the two headings, neither more than
      ``max_tangent_angle_rad`` off it and the start more than
      ``straight_tolerance_rad``: its heading then turns one way only, by no more than
      the goal needs.
    * Otherwise a straight line: the robot turns in place onto it, drives it and turns
      to the goal heading at the end. (A curve with both headings on the same side of
      the line is an S, and one leaving along the line and arriving off it must first
      swing the other way: both turn more than the turns in place do; a heading far
      off the line would make the curve loop.)

    Raises
    ------
    PathError
        A pose is not finite.

    """
    _check_pose('start', start)
    _check_pose('goal', goal)
    dx, dy = goal.x - start.x, goal.y - start.y
    dist = math.hypot(dx, dy)
    if dist < min_distance_m:
        return ReferencePath([[goal.x, goal.y]], goal_yaw_rad=goal.yaw)
    line = math.atan2(dy, dx)

    def turning(offset: float) -> float:
        return (abs(angle_diff(start.yaw + offset, line))
                + abs(angle_diff(goal.yaw + offset, line)))

    direction = FORWARD
    if allow_reverse and turning(math.pi) < turning(0.0) - 1e-9:
        direction = REVERSE
    offset = math.pi if direction == REVERSE else 0.0
    start_travel = start.yaw + offset
    goal_travel = goal.yaw + offset
    ends = [[start.x, start.y], [goal.x, goal.y]]
    if abs(angle_diff(goal_travel, line)) <= straight_tolerance_rad:
        return ReferencePath(ends, goal_yaw_rad=goal.yaw, direction=direction)
    a0 = angle_diff(start_travel, line)
    a3 = angle_diff(goal_travel, line)
    if not (a0 * a3 < 0.0 and abs(a0) > straight_tolerance_rad
            and abs(a0) <= max_tangent_angle_rad and abs(a3) <= max_tangent_angle_rad):
        # The line is on the same side of both headings (an S would turn more than
        # turning in place at the ends does), or a heading is too far off it.
        return ReferencePath(ends, goal_yaw_rad=goal.yaw, direction=direction)
    t0, t3 = start_travel, goal_travel
    p0 = np.array([start.x, start.y])
    p3 = np.array([goal.x, goal.y])
    h = handle_ratio * dist
    p1 = p0 + h * np.array([math.cos(t0), math.sin(t0)])
    p2 = p3 - h * np.array([math.cos(t3), math.sin(t3)])
    return ReferencePath(_bezier(p0, p1, p2, p3, spacing_m), goal_yaw_rad=goal.yaw,
                         direction=direction)


def path_from_waypoints(points_xy: Sequence[Sequence[float]] | np.ndarray,
                        goal_yaw_rad: Optional[float] = None) -> ReferencePath:
    """
    Build a forward path through waypoints (a ``plan``); the goal is the last point.

    ``goal_yaw_rad`` None means: arrive along the last segment.
    """
    return ReferencePath(points_xy, goal_yaw_rad=goal_yaw_rad, direction=FORWARD)


def path_minimum_time_s(path: ReferencePath, start: Pose2D, limits: MotionLimits) -> float:
    """
    Minimum time the limits allow to follow ``path`` exactly from ``start``, rest to rest.

    See :func:`~navkf_ros.core.controller.velocity_profile.minimum_time_s`: the turn in
    place onto the path's first direction, the path's length, the turn to the goal
    heading at the end.
    """
    if path.is_point:
        return minimum_time_s(0.0, 0.0, angle_diff(path.goal.yaw, start.yaw), limits)
    start_turn = angle_diff(path.travel_heading_rad(path.start_tangent_rad), start.yaw)
    end_turn = angle_diff(path.goal.yaw, path.travel_heading_rad(path.end_tangent_rad))
    return minimum_time_s(path.length_m, start_turn, end_turn, limits)
