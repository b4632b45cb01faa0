"""
Message helpers: planar poses to ROS messages (a yaw as a quaternion, an Odometry).

The one yaw-to-quaternion conversion of the package is :func:`yaw_quaternion` (its
inverse is :func:`navkf_ros.core.kinematics.yaw_from_quaternion`).
"""

from __future__ import annotations

import math
from typing import Any

from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Odometry


def yaw_quaternion(yaw_rad: float) -> Quaternion:
    """Return the quaternion of a rotation by ``yaw_rad`` about z."""
    half = 0.5 * yaw_rad
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def planar_odometry(stamp: Any, frame_id: str, child_frame_id: str, x_m: float, y_m: float,
                    yaw_rad: float, v_m_s: float, w_rad_s: float) -> Odometry:
    """Build an Odometry message for a planar pose and twist (covariances left zero)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x_m
    msg.pose.pose.position.y = y_m
    msg.pose.pose.orientation = yaw_quaternion(yaw_rad)
    msg.twist.twist.linear.x = v_m_s
    msg.twist.twist.angular.z = w_rad_s
    return msg
