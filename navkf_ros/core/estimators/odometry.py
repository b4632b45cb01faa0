"""
Estimators that integrate ``(ds, dyaw)`` with paper eq. 2-4 and a 3x3 pose covariance.

:class:`OdometryEstimator` is the shape of ``encoder``, ``gyro`` and ``gyrodometry``;
:class:`PoseCovariance` propagates their covariance.
"""

from __future__ import annotations

import abc
import math
from typing import Tuple

from navkf_ros.core.estimators.base import Estimator, Matrix, WheelStep
from navkf_ros.core.kinematics import integrate_midpoint, Pose2D


class PoseCovariance:
    """
    A 3x3 pose covariance propagated through midpoint odometry steps (pure Python).

    The step ``x += ds cos(m)``, ``y += ds sin(m)``, ``yaw += dyaw`` with
    ``m = yaw + dyaw / 2`` (paper eq. 2-4) is linearised in the pose and in the inputs
    ``(ds, dyaw)``; the inputs' variances come from the estimator's noise model.
    """

    __slots__ = ('xx', 'xy', 'xt', 'yy', 'yt', 'tt')

    def __init__(self, cov: Matrix = ((0.0, 0.0, 0.0),) * 3) -> None:
        self.assign(cov)

    def assign(self, cov: Matrix) -> None:
        """Overwrite with a 3x3 matrix."""
        self.xx, self.xy, self.xt = cov[0][0], cov[0][1], cov[0][2]
        self.yy, self.yt = cov[1][1], cov[1][2]
        self.tt = cov[2][2]

    def propagate(self, yaw_mid_rad: float, ds_m: float, var_ds: float, var_dyaw: float,
                  cov_ds_dyaw: float = 0.0) -> None:
        """Advance through one step (see the class docstring)."""
        c = math.cos(yaw_mid_rad)
        s = math.sin(yaw_mid_rad)
        # F = [[1, 0, a], [0, 1, b], [0, 0, 1]] with a = -ds s, b = ds c.
        a = -ds_m * s
        b = ds_m * c
        xx = self.xx + 2.0 * a * self.xt + a * a * self.tt
        xy = self.xy + a * self.yt + b * self.xt + a * b * self.tt
        xt = self.xt + a * self.tt
        yy = self.yy + 2.0 * b * self.yt + b * b * self.tt
        yt = self.yt + b * self.tt
        # Inputs: G = [[c, a/2], [s, b/2], [0, 1]] applied to cov(ds, dyaw).
        ha = 0.5 * a
        hb = 0.5 * b
        xx += c * c * var_ds + 2.0 * c * ha * cov_ds_dyaw + ha * ha * var_dyaw
        xy += c * s * var_ds + (c * hb + s * ha) * cov_ds_dyaw + ha * hb * var_dyaw
        xt += c * cov_ds_dyaw + ha * var_dyaw
        yy += s * s * var_ds + 2.0 * s * hb * cov_ds_dyaw + hb * hb * var_dyaw
        yt += s * cov_ds_dyaw + hb * var_dyaw
        self.xx, self.xy, self.xt, self.yy, self.yt = xx, xy, xt, yy, yt
        self.tt += var_dyaw

    def matrix(self) -> Matrix:
        """Return the 3x3 matrix."""
        return ((self.xx, self.xy, self.xt), (self.xy, self.yy, self.yt),
                (self.xt, self.yt, self.tt))


class OdometryEstimator(Estimator):
    """
    An estimator that integrates ``(ds, dyaw)`` with paper eq. 2-4 and a 3x3 covariance.

    Subclasses choose the heading change of each step in :meth:`_heading_change` and
    its variance; ``encoder``, ``gyro`` and ``gyrodometry`` are this shape.
    """

    def _reset_state(self, pose: Pose2D) -> None:
        self._pose = pose
        self._cov = PoseCovariance()

    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        self._pose = pose
        self._cov.assign(cov)

    @property
    def pose(self) -> Pose2D:
        """Return the current pose estimate (yaw continuous, not wrapped)."""
        return self._pose

    @property
    def pose_covariance(self) -> Matrix:
        """3x3 covariance of :attr:`pose` (rows/columns x, y, yaw)."""
        return self._cov.matrix()

    @abc.abstractmethod
    def _heading_change(self, step: WheelStep, odo: Tuple[float, float, float]
                        ) -> Tuple[float, float, float]:
        """
        Return ``(dyaw_rad, var_dyaw, cov_ds_dyaw)`` of the step.

        ``odo`` is the odometry's ``(var_ds, var_dyaw, cov_ds_dyaw)``; an estimator that
        takes the encoders' heading change returns their variance and covariance, one that
        takes the gyro's returns its variance and 0 (the two sensors' errors are
        independent).
        """

    def _step(self, step: WheelStep) -> None:
        odo = self._odometry_variances(step)
        dyaw, var_dyaw, cov = self._heading_change(step, odo)
        var_ds = odo[0]
        ds = step.ds_m
        self._cov.propagate(self._pose.yaw + 0.5 * dyaw, ds, var_ds, var_dyaw, cov)
        self._pose = integrate_midpoint(self._pose, ds, dyaw)
        inv_dt = 1.0 / step.dt_s
        self._twist = (ds * inv_dt, dyaw * inv_dt)
        inv2 = inv_dt * inv_dt
        self._twist_cov = ((var_ds * inv2, cov * inv2), (cov * inv2, var_dyaw * inv2))
