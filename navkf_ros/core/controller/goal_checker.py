"""
A stateful goal checker: position first, then heading.

Once the position has been within ``xy_goal_tolerance`` it stays reached (the latch):
from then on only the heading is corrected, so a robot turning in place at the goal does
not go back to driving because the turn moved its reference point by a millimetre.
"""

from __future__ import annotations

import math

from navkf_ros.core.kinematics import angle_diff, Pose2D


class GoalChecker:
    """
    Position and heading tolerances with a position latch.

    Parameters
    ----------
    xy_tolerance_m
        Distance to the goal position that counts as reached [m].
    yaw_tolerance_rad
        Heading error that counts as reached [rad].

    """

    def __init__(self, xy_tolerance_m: float, yaw_tolerance_rad: float) -> None:
        for name, value in (('xy_tolerance_m', xy_tolerance_m),
                            ('yaw_tolerance_rad', yaw_tolerance_rad)):
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive finite number, got {value!r}')
        self.xy_tolerance_m = xy_tolerance_m
        self.yaw_tolerance_rad = yaw_tolerance_rad
        self._position_reached = False

    def reset(self) -> None:
        """Forget the latch (a new goal)."""
        self._position_reached = False

    @property
    def position_reached(self) -> bool:
        """Return True once the position has been within tolerance (latched)."""
        return self._position_reached

    def check_position(self, pose: Pose2D, goal: Pose2D) -> bool:
        """Update and return the position latch."""
        if not self._position_reached:
            self._position_reached = math.hypot(goal.x - pose.x, goal.y - pose.y) \
                <= self.xy_tolerance_m
        return self._position_reached

    def heading_error_rad(self, pose: Pose2D, goal: Pose2D) -> float:
        """Signed heading error ``goal.yaw - pose.yaw``, wrapped [rad]."""
        return angle_diff(goal.yaw, pose.yaw)

    def is_reached(self, pose: Pose2D, goal: Pose2D) -> bool:
        """Return True when the position is latched and the heading is within tolerance."""
        return self.check_position(pose, goal) and \
            abs(self.heading_error_rad(pose, goal)) <= self.yaw_tolerance_rad
