"""``gyro``: gyro substitution, the paper's "encoder + gyro" (distance from the encoders)."""

from __future__ import annotations

from typing import Tuple

from navkf_ros.core.estimators.base import WheelStep
from navkf_ros.core.estimators.odometry import OdometryEstimator


class GyroEstimator(OdometryEstimator):
    """
    Distance from the encoders, heading change from the gyro (raw, not calibrated).

    While the gyro is lost (no sample within ``gyro_timeout_s``), the encoders' heading
    change is used.
    """

    name = 'gyro'

    def _heading_change(self, step: WheelStep, odo: Tuple[float, float, float]
                        ) -> Tuple[float, float, float]:
        if step.dyaw_gyro_rad is None:
            return step.dyaw_enc_rad, odo[1], odo[2]
        return step.dyaw_gyro_rad, self._gyro_variance(step), 0.0
