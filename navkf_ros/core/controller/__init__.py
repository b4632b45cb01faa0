"""
The path-tracking controller core (pure: no rclpy).

``tracker.PathTracker`` is the entry point; ``path`` builds reference paths, ``quadratic_curve``
is the paper's law (Yoshizawa and Hashimoto 1996), ``pure_pursuit`` the baseline,
``velocity_profile`` the limits and approach, ``goal_checker`` the tolerances.
"""

from navkf_ros.core.controller.tracker import (
    PathTracker, Phase, TrackerConfig, TrackerStatus)
from navkf_ros.core.controller.velocity_profile import MotionLimits

__all__ = ['MotionLimits', 'PathTracker', 'Phase', 'TrackerConfig', 'TrackerStatus']
