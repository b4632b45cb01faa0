"""``gyrodometry``: Borenstein and Feng's threshold switching (ICRA 1996)."""

from __future__ import annotations

from typing import Any, Dict, Tuple

from navkf_ros.core.estimators.base import WheelStep
from navkf_ros.core.estimators.odometry import OdometryEstimator


class GyrodometryEstimator(OdometryEstimator):
    """
    Odometry, with the gyro's heading change substituted where the two disagree.

    Borenstein and Feng, "Gyrodometry: a new method for combining data from gyros and
    odometry in mobile robots", ICRA 1996: odometry is trusted except during the short
    moments a bump or slip disturbs it, detected as
    ``|dyaw_gyro - dyaw_odometry| > threshold * dt``; in those intervals the gyro's heading
    change is used. The gyro's drift therefore barely enters, and neither is it corrected.
    """

    name = 'gyrodometry'

    def _reset_state(self, pose) -> None:
        super()._reset_state(pose)
        self._substitutions = 0

    def _heading_change(self, step: WheelStep, odo: Tuple[float, float, float]
                        ) -> Tuple[float, float, float]:
        gyro = step.dyaw_gyro_rad
        if gyro is None:
            return step.dyaw_enc_rad, odo[1], odo[2]
        if abs(gyro - step.dyaw_enc_rad) > self.config.gyrodometry_threshold_rad_s * step.dt_s:
            self._substitutions += 1
            return gyro, self._gyro_variance(step), 0.0
        return step.dyaw_enc_rad, odo[1], odo[2]

    def _extra_stats(self) -> Dict[str, Any]:
        return {'gyro_substitutions': self._substitutions}
