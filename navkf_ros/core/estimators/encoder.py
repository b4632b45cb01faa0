"""``encoder``: wheel odometry only (paper eq. 1-4)."""

from __future__ import annotations

from typing import Tuple

from navkf_ros.core.estimators.base import WheelStep
from navkf_ros.core.estimators.odometry import OdometryEstimator


class EncoderEstimator(OdometryEstimator):
    """
    Dead reckoning from the wheel encoders alone; the gyro is ignored.

    Each wheel interval's travel gives the distance and heading change (eq. 1), the pose
    advances along the midpoint heading (eq. 2-4). The covariance grows with the slip and
    quantisation noise of each wheel.
    """

    name = 'encoder'
    uses_gyro = False

    def _heading_change(self, step: WheelStep, odo: Tuple[float, float, float]
                        ) -> Tuple[float, float, float]:
        return step.dyaw_enc_rad, odo[1], odo[2]
