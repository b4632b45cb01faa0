"""
The planar estimators' covariances in the 6x6 layout of nav_msgs/Odometry.

The estimators know (x, y, yaw) and (v, w); the other axes get the large
:data:`UNESTIMATED_VARIANCE`, so that a consumer that fuses them gives them no weight.
"""

from typing import Any, List

#: Variance put on what a planar estimator does not estimate (z, roll, pitch and their
#: rates, the sideways speed).
UNESTIMATED_VARIANCE = 1e6


def covariance_6x6(pose3: Any) -> List[float]:
    """Return the row-major 6x6 (x, y, z, roll, pitch, yaw) covariance of a 3x3 one."""
    out = [0.0] * 36
    for i in (2, 3, 4):
        out[7 * i] = UNESTIMATED_VARIANCE
    index = (0, 1, 5)
    for r in range(3):
        for c in range(3):
            out[6 * index[r] + index[c]] = float(pose3[r][c])
    return out


def twist_covariance_6x6(twist2: Any) -> List[float]:
    """Return the row-major 6x6 twist covariance of a 2x2 (v, w) one."""
    out = [0.0] * 36
    for i in (1, 2, 3, 4):
        out[7 * i] = UNESTIMATED_VARIANCE
    out[0] = float(twist2[0][0])
    out[5] = out[30] = float(twist2[0][1])
    out[35] = float(twist2[1][1])
    return out
