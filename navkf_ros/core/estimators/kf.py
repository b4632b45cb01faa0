"""
``kf``: the paper's indirect (error-state) Kalman filter, eq. 9-10 (Choi and Park).

Two dead-reckoned solutions run side by side: the encoder pose ``(x_e, y_e, theta_e)``
(eq. 1-4) and the gyro heading ``psi`` (the gyro's heading changes summed, raw). The
filter estimates their errors ``e = [dx, dy, dtheta, dpsi]`` (``theta_e = theta +
dtheta``, ``psi = theta + dpsi``) and the output is the encoder pose minus the estimated
errors (feed-forward: the dead-reckoned solutions are never reset).

How the printed, partly garbled, equations are read here:

* eq. 9 prints ``F G u_k`` with F's first two rows as ``[1 0 cos(theta) U_R+U_L]`` and
  ``[0 1 -sin(theta) U_R+U_L]``. The state term ``F e_k`` has lost its ``e_k`` in print,
  and the entries ``cos(theta)`` and ``U_R+U_L`` are the two factors of one product
  (eq. 5-6: ``cos(theta) (U_R + U_L)/2 * dtheta``) split over two columns by the
  typesetting: the gyro's heading error does not move the encoder position, so column 4
  is 0. Eq. 5-6 themselves carry the paper's small-angle simplification; the Jacobian of
  eq. 2-3 is used instead: ``d x / d theta = -ds sin(m)``, ``d y / d theta = ds cos(m)``
  with ``m`` the midpoint heading and ``ds = (U_R + U_L) / 2``. So::

      e_{k+1} = F_k e_k + G u_k,   F_k = [[1, 0, -ds sin(m), 0],
                                          [0, 1,  ds cos(m), 0],
                                          [0, 0,  1,         0],
                                          [0, 0,  0,         1]]

  with eq. 7-8 (both heading errors random constants) in the last two rows.
* ``G = diag(a_max dt^2 / 2, a_max dt^2 / 2, W_max dt, W_max dt)`` as printed, with
  ``u_k`` unit white noise, so ``Q = G G^T``: the process noise is scaled by the
  robot's largest acceleration and turn rate (``kf_max_accel_m_s2``,
  ``kf_max_yaw_rate_rad_s``).
* eq. 10: ``z = theta_e - psi = dtheta - dpsi + v``, ``H = [0 0 1 -1]``; ``v`` has the
  standard deviation ``kf_heading_noise_rad`` (the paper gives no figure). The
  innovation is wrapped to [-pi, pi).

With equal process noise on both heading errors the filter splits every disagreement
between the two headings evenly: its heading is close to the mean of the encoder's and
the gyro's, which is what the paper's figures show. While the gyro is lost, ``psi``
follows the encoders and no update is made.
"""

from __future__ import annotations

import math
from typing import Any, Dict

from navkf_ros.core.estimators.base import Estimator, Matrix, WheelStep
from navkf_ros.core.kinematics import integrate_midpoint, Pose2D, wrap_angle
import numpy as np

_H = np.array([0.0, 0.0, 1.0, -1.0])
_I4 = np.eye(4)


class PaperKalmanFilter(Estimator):
    """The seed paper's indirect Kalman filter (see the module docstring)."""

    name = 'kf'

    def _reset_state(self, pose: Pose2D) -> None:
        self._dr = pose          # encoder dead reckoning
        self._psi = pose.yaw     # gyro heading, dead reckoned
        self._e = np.zeros(4)
        self._P = np.zeros((4, 4))
        self._innovation = 0.0
        self._updates = 0

    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        # Both headings are set to the same yaw, so their errors start equal: the gyro
        # heading error takes the yaw error's row and column.
        self._dr = pose
        self._psi = pose.yaw
        self._e = np.zeros(4)
        p = np.zeros((4, 4))
        p[:3, :3] = cov
        p[3, :3] = p[2, :3]
        p[:3, 3] = p[:3, 2]
        p[3, 3] = p[2, 2]
        self._P = p

    @property
    def pose(self) -> Pose2D:
        """Return the encoder pose corrected by the estimated errors."""
        e = self._e
        return Pose2D(self._dr.x - float(e[0]), self._dr.y - float(e[1]),
                      self._dr.yaw - float(e[2]))

    @property
    def pose_covariance(self) -> Matrix:
        """3x3 covariance of the estimated position and encoder-heading errors."""
        return tuple(tuple(row) for row in self._P[:3, :3].tolist())

    def _step(self, step: WheelStep) -> None:
        cfg = self.config
        yaw_before = self.pose.yaw
        dt = step.dt_s
        ds = step.ds_m
        mid = self._dr.yaw + 0.5 * step.dyaw_enc_rad
        self._dr = integrate_midpoint(self._dr, ds, step.dyaw_enc_rad)
        gyro = step.dyaw_gyro_rad
        self._psi += step.dyaw_enc_rad if gyro is None else gyro

        f = np.eye(4)
        f[0, 2] = -ds * math.sin(mid)
        f[1, 2] = ds * math.cos(mid)
        g_pos = 0.5 * cfg.kf_max_accel_m_s2 * dt * dt
        g_yaw = cfg.kf_max_yaw_rate_rad_s * dt
        q = np.diag([g_pos * g_pos, g_pos * g_pos, g_yaw * g_yaw, g_yaw * g_yaw])
        self._e = f @ self._e
        self._P = f @ self._P @ f.T + q

        if gyro is not None:
            r_var = cfg.kf_heading_noise_rad ** 2
            z = wrap_angle(self._dr.yaw - self._psi)
            innovation = wrap_angle(z - float(_H @ self._e))
            ph = self._P @ _H
            s = float(_H @ ph) + r_var
            k = ph / s
            self._e = self._e + k * innovation
            # Joseph form: keeps P symmetric positive semi-definite under rounding.
            a = _I4 - np.outer(k, _H)
            self._P = a @ self._P @ a.T + r_var * np.outer(k, k)
            self._innovation = innovation
            self._updates += 1

        var_ds, var_enc, _ = self._odometry_variances(step)
        var_gyro = self._gyro_variance(step) if gyro is not None else math.inf
        # The filter's heading change mixes both sensors; its variance is taken as that of
        # their inverse-variance mean.
        var_dyaw = 1.0 / (1.0 / var_enc + 1.0 / var_gyro) if var_enc > 0.0 else 0.0
        inv_dt = 1.0 / dt
        self._twist = (ds * inv_dt, (self.pose.yaw - yaw_before) * inv_dt)
        self._twist_cov = ((var_ds * inv_dt * inv_dt, 0.0), (0.0, var_dyaw * inv_dt * inv_dt))

    def _extra_stats(self) -> Dict[str, Any]:
        e = self._e
        return {'kf_updates': self._updates, 'innovation_rad': self._innovation,
                'encoder_heading_error_rad': float(e[2]),
                'gyro_heading_error_rad': float(e[3])}
