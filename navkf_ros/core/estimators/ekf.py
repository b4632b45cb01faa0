"""
``ekf``: an extended Kalman filter that calibrates the gyro and the wheels as it goes.

Wheel-clocked (see :mod:`navkf_ros.core.estimators.base`): every wheel interval is a
prediction driven by the measured increments (the gyro's heading change, the encoders'
distance); every ``ekf_window_s`` the encoders' heading change summed over the window is
a scalar update against the heading change the state predicts (Mahalanobis gate, Joseph
form), with a zero-velocity update when the wheels stand still.

State (``STATE_SIZE`` = 9), with the symbols of doc/estimators.md::

    index                       symbol  meaning                                  model
    STATE_X, STATE_Y            x, y    position [m]
    STATE_YAW                   theta   heading [rad], continuous
    STATE_GYRO_BIAS             b       gyro bias [rad/s]                        random walk
    STATE_GYRO_SCALE            s       gyro scale factor error [-]              constant
    STATE_WHEEL_DIAMETER_RATIO  eps     right/left diameter ratio - 1 (E_d - 1)  constant
    STATE_WHEELBASE_SCALE       eta     encoder heading scale error [-]          constant
    STATE_RADIUS_SCALE          rho     mean wheel radius scale error [-]        constant
    STATE_WINDOW_HEADING        A       true heading change since the current
                                        comparison window began [rad]

The sensor models, the reasons for each state and for the windows are in
doc/estimators.md.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Tuple

from navkf_ros.core.estimators.base import Estimator, Matrix, WheelStep
from navkf_ros.core.estimators.ekf_state import (  # noqa: F401 - the layout, re-exported
    _I_N, _TURN_SIGMAS2, AUGMENTED_STEP_HEADING, ComparisonWindow, STATE_GYRO_BIAS,
    STATE_GYRO_SCALE, STATE_RADIUS_SCALE, STATE_SIZE, STATE_WHEEL_DIAMETER_RATIO,
    STATE_WHEELBASE_SCALE, STATE_WINDOW_HEADING, STATE_X, STATE_Y, STATE_YAW)
from navkf_ros.core.estimators.ekf_update import ComparisonUpdates
from navkf_ros.core.estimators.standstill import StandstillDetector
from navkf_ros.core.kinematics import Pose2D
import numpy as np


#: What the EKF learned and how its updates went, as tools show it (keys of ``stats``).
LEARNED_STATS = (
    'gyro_bias_rad_s', 'gyro_bias_std_rad_s', 'gyro_scale', 'gyro_noise_density',
    'wheel_diameter_ratio', 'wheelbase_scale', 'comparisons_accepted', 'comparisons_rejected',
    'zupt_updates', 'standstill_rejected_by_gyro', 'bias_prior_widened', 'calibration_widened',
    'slip_intervals', 'skid_windows')


def _prediction_jacobian_template() -> np.ndarray:
    """Return F's constant part: ``STATE_SIZE x (STATE_SIZE + 1)``, over [state, delta]."""
    f = np.zeros((STATE_SIZE, STATE_SIZE + 1))
    f[:, :STATE_SIZE] = _I_N
    f[STATE_YAW, AUGMENTED_STEP_HEADING] = 1.0
    f[STATE_WINDOW_HEADING, AUGMENTED_STEP_HEADING] = 1.0
    return f


class ExtendedKalmanFilter(ComparisonUpdates, Estimator):
    """
    Gyro/odometry EKF with bias, scale-factor and wheel calibration states.

    filterpy's shape: :meth:`_predict` once per wheel interval, :meth:`_update` with a
    measurement, its prediction, ``H`` and ``R`` once per comparison window; the
    innovation ``y`` and its variance ``S`` of the last update are kept for the gate and
    the diagnostics. State layout: the ``STATE_*`` indices of this module. ``stats``
    reports the estimated gyro bias and scale factor, the wheel calibration, the updates
    accepted and rejected by kind, the slip intervals and the priors widened; ``events``
    the warnings (doc/estimators.md).
    """

    name = 'ekf'

    def _reset_state(self, pose: Pose2D) -> None:
        cfg = self.config
        self._x: List[float] = [pose.x, pose.y, pose.yaw] + [0.0] * (STATE_SIZE - 3)
        p = np.zeros((STATE_SIZE, STATE_SIZE))
        for i, std in self._priors().items():
            p[i, i] = std * std
        self._P = p
        self._f_template = _prediction_jacobian_template()
        self._standstill = StandstillDetector(cfg.zupt_hold_s,
                                              cfg.gyro_arw_rad_per_sqrt_s ** 2)
        self._gated = 0
        self._zupt_updates = 0
        self._updates = 0
        self._reject_run = 0
        self._slip_intervals = 0
        self._skid_windows = 0
        self._in_slip = False
        self._bias_widened = 0
        self._calibration_widened = 0
        self._y = 0.0   # innovation of the last update [rad]
        self._S = 1.0   # its variance [rad^2]
        self._nis = 0.0
        self._step_turned = False
        # Position correction still to apply (ekf_max_jump_m), and how often one was spread.
        self._pending_xy = (0.0, 0.0)
        self._spread_updates = 0
        self._new_window()

    def _priors(self) -> Dict[int, float]:
        """Return the calibration states' prior standard deviations by index."""
        cfg = self.config
        return {STATE_GYRO_BIAS: cfg.gyro_bias_std_rad_s, STATE_GYRO_SCALE: cfg.gyro_scale_std,
                STATE_WHEEL_DIAMETER_RATIO: cfg.wheel_diameter_ratio_std,
                STATE_WHEELBASE_SCALE: cfg.wheelbase_scale_std,
                STATE_RADIUS_SCALE: cfg.radius_scale_std}

    def _new_window(self) -> None:
        self._x[STATE_WINDOW_HEADING] = 0.0
        self._P[STATE_WINDOW_HEADING, :] = 0.0
        self._P[:, STATE_WINDOW_HEADING] = 0.0
        self._win = ComparisonWindow()

    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        self._x[STATE_X], self._x[STATE_Y], self._x[STATE_YAW] = pose
        self._pending_xy = (0.0, 0.0)
        # The new pose is independent of what was learned about the sensors.
        self._P[:3, :] = 0.0
        self._P[:, :3] = 0.0
        self._P[:3, :3] = cov
        # The open comparison window's wheel roll and turning are the old pose's: closed
        # after the jump it would add its slip variance to the covariance just set.
        self._new_window()

    @property
    def pose(self) -> Pose2D:
        """Return the current pose estimate (yaw continuous, not wrapped)."""
        x = self._x
        return Pose2D(x[STATE_X], x[STATE_Y], x[STATE_YAW])

    @property
    def pose_covariance(self) -> Matrix:
        """3x3 covariance of :attr:`pose` (rows/columns x, y, yaw)."""
        return tuple(tuple(row) for row in self._P[:3, :3].tolist())

    @property
    def state(self) -> List[float]:
        """Return the full state vector (a copy, ``STATE_SIZE``), indexed by ``STATE_*``."""
        return list(self._x)

    @property
    def covariance(self) -> np.ndarray:
        """Return the full ``STATE_SIZE x STATE_SIZE`` covariance matrix (a copy)."""
        return self._P.copy()

    def _step(self, step: WheelStep) -> None:
        cfg = self.config
        zupt = self._standstill.update(step.still_s, step.dt_s, step.dyaw_gyro_rad,
                                       self._rate_quantisation_variance(step.dt_s))
        if self._win.steps and zupt != self._win.zupt:
            self._close_window()
        self._predict(step, zupt)
        win = self._win
        if not win.valid:
            # A step the gyro did not cover: nothing to compare this window with. Start
            # afresh now, so that a held window does not keep the gyro's return waiting.
            self._new_window()
            return
        # A window that is due stays open through a turn or a stop (doc/estimators.md).
        if win.duration_s >= cfg.ekf_window_s - 1e-9 and (
                not (self._step_turned or zupt) or win.duration_s >= cfg.ekf_max_window_s - 1e-9):
            self._close_window()

    # ------------------------------------------------------------------ prediction

    def _gyro_angle_input(self) -> bool:
        """Whether the gyro's samples are its integrated angle (else its rate)."""
        return self._track.kind != 'rate'

    def _rate_quantisation_variance(self, dt_s: float) -> float:
        """Variance the gyro output's resolution adds to one step's rate [rad^2/s^2]."""
        cfg = self.config
        if self._gyro_angle_input():
            return 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0 / (dt_s * dt_s)
        return cfg.gyro_rate_lsb_rad_s ** 2 / 12.0

    def _predict(self, step: WheelStep, zupt: bool) -> None:
        """
        Predict over one wheel interval with the measured increments as inputs.

        ``P`` is propagated through the augmented covariance of [state, delta]
        (``STATE_SIZE + 1`` square): ``delta``, the step's true heading change, is a
        function ``J`` of the state plus its own noise ``q_delta``.
        """
        slip_l = self.config.slip_variance_m2_per_m * abs(step.left_m)
        slip_r = self.config.slip_variance_m2_per_m * abs(step.right_m)
        delta, j, q_delta = self._step_heading(step, (slip_l + slip_r) * self._inv_sep ** 2)
        p_old = self._P
        pa, c = self._augmented_covariance(j, q_delta)
        ds, var_ds = self._propagate(step, delta, pa, 0.25 * (slip_l + slip_r))
        if self._pending_xy != (0.0, 0.0):
            self._apply_position(*self._pending_xy)
        self._add_to_window(step, zupt, (slip_l + slip_r) * self._inv_sep ** 2)
        self._set_twist(step, ds, delta, var_ds, float(pa[AUGMENTED_STEP_HEADING,
                                                          AUGMENTED_STEP_HEADING]),
                        float(c[STATE_RADIUS_SCALE]),
                        float(p_old[STATE_RADIUS_SCALE, STATE_RADIUS_SCALE]))

    def _step_heading(self, step: WheelStep, slip_dyaw: float
                      ) -> Tuple[float, np.ndarray, float]:
        """
        Return the step's heading change ``delta``, ``J = d delta / d state``, its noise.

        From the gyro, bias and scale removed; without it from the encoders, corrected by
        the calibration states (the window is then not compared).
        """
        cfg = self.config
        x = self._x
        b, s, eps, eta = x[STATE_GYRO_BIAS:STATE_RADIUS_SCALE]
        dt, ds_e, z = step.dt_s, step.ds_m, step.dyaw_enc_rad
        inv_l = self._inv_sep
        j = np.zeros(STATE_SIZE)
        self._step_turned = False
        dpsi = step.dyaw_gyro_rad
        if dpsi is None:
            gain = 1.0 / (1.0 + eta)
            delta = gain * (z + eps * ds_e * inv_l)
            j[STATE_WHEEL_DIAMETER_RATIO] = gain * ds_e * inv_l
            j[STATE_WHEELBASE_SCALE] = -delta * gain
            self._win.valid = False
            return delta, j, gain * gain * slip_dyaw
        inv_1s = 1.0 / (1.0 + s)
        delta = (dpsi - b * dt) * inv_1s
        j[STATE_GYRO_BIAS] = -dt * inv_1s
        q_delta = self._standstill.arw2 * dt * inv_1s * inv_1s
        if self._gyro_angle_input():
            q_read = q_delta + 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        else:
            q_delta += cfg.gyro_rate_lsb_rad_s ** 2 / 12.0 * dt * dt
            q_read = q_delta
        # d delta / d s at this step's own heading change where it is a turn (not at
        # noise, not at the previous window's rate: doc/estimators.md).
        if not step.still and delta * delta > _TURN_SIGMAS2 * q_read:
            j[STATE_GYRO_SCALE] = -delta * inv_1s
            self._win.turn_rad += delta
            # A turn in place (a turning radius under a quarter of the wheelbase) holds
            # the window open; a curve driven along does not (its windows also teach the
            # wheel diameter ratio, and are not lost to a gyro gap).
            self._step_turned = abs(ds_e) < 0.25 * abs(z) / inv_l
        return delta, j, q_delta

    def _augmented_covariance(self, j: np.ndarray, q_delta: float
                              ) -> Tuple[np.ndarray, np.ndarray]:
        """Return [state, delta]'s covariance and ``c = cov(state, delta) = P J^T``."""
        p = self._P
        c = p @ j
        pa = np.empty((STATE_SIZE + 1, STATE_SIZE + 1))
        pa[:STATE_SIZE, :STATE_SIZE] = p
        pa[:STATE_SIZE, AUGMENTED_STEP_HEADING] = c
        pa[AUGMENTED_STEP_HEADING, :STATE_SIZE] = c
        pa[AUGMENTED_STEP_HEADING, AUGMENTED_STEP_HEADING] = float(j @ c) + q_delta
        return pa, c

    def _propagate(self, step: WheelStep, delta: float, pa: np.ndarray, var_ds: float
                   ) -> Tuple[float, float]:
        """Move the state by the step and ``P`` through ``F``; return ``ds``, its slip var."""
        cfg = self.config
        x = self._x
        i_delta = AUGMENTED_STEP_HEADING
        ds_e = step.ds_m
        mid = x[STATE_YAW] + 0.5 * delta
        cm = math.cos(mid)
        sm = math.sin(mid)
        ds = (1.0 + x[STATE_RADIUS_SCALE]) * ds_e
        x_new = list(x)
        x_new[STATE_X] += ds * cm
        x_new[STATE_Y] += ds * sm
        x_new[STATE_YAW] += delta
        x_new[STATE_WINDOW_HEADING] += delta
        f = self._f_template.copy()
        f[STATE_X, STATE_YAW] = -ds * sm
        f[STATE_X, i_delta] = -0.5 * ds * sm
        f[STATE_X, STATE_RADIUS_SCALE] = ds_e * cm
        f[STATE_Y, STATE_YAW] = ds * cm
        f[STATE_Y, i_delta] = 0.5 * ds * cm
        f[STATE_Y, STATE_RADIUS_SCALE] = ds_e * sm
        p_new = f @ pa @ f.T
        p_new[STATE_X, STATE_X] += var_ds * cm * cm
        p_new[STATE_X, STATE_Y] += var_ds * cm * sm
        p_new[STATE_Y, STATE_X] += var_ds * cm * sm
        p_new[STATE_Y, STATE_Y] += var_ds * sm * sm
        p_new[STATE_GYRO_BIAS, STATE_GYRO_BIAS] += \
            cfg.gyro_bias_walk_rad_s_per_sqrt_s ** 2 * step.dt_s
        # A skid-steer base's effective wheelbase changes with the turn (a random walk per
        # radian turned), so the state can follow it.
        p_new[STATE_WHEELBASE_SCALE, STATE_WHEELBASE_SCALE] += \
            cfg.ekf_wheelbase_walk_per_sqrt_rad ** 2 * abs(delta)
        self._x = x_new
        self._P = p_new
        return ds, var_ds

    def _add_to_window(self, step: WheelStep, zupt: bool, slip_dyaw: float) -> None:
        """Add the step to the comparison window's sums."""
        win = self._win
        win.zupt = zupt
        win.steps += 1
        win.duration_s += step.dt_s
        win.encoder_heading_rad += step.dyaw_enc_rad
        win.distance_m += step.ds_m
        win.roll_m += 0.5 * (abs(step.left_m) + abs(step.right_m))
        win.slip_variance += slip_dyaw

    def _set_twist(self, step: WheelStep, ds: float, delta: float, var_ds: float,
                   var_delta: float, cov_delta_rho: float, var_rho: float) -> None:
        """
        Set the twist: one step's increments over ``dt``, and their covariance.

        Here the counts' and the device angle's quantisation do count (they only cancel
        over many steps).
        """
        cfg = self.config
        inv_dt = 1.0 / step.dt_s
        inv2 = inv_dt * inv_dt
        ds_e = step.ds_m
        tick_m = self._r * cfg.tick_rad
        var_v = (var_ds + tick_m * tick_m / 12.0 + ds_e * ds_e * var_rho) * inv2
        var_w = var_delta
        if step.dyaw_gyro_rad is not None and self._gyro_angle_input():
            var_w += 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        cov_vw = ds_e * cov_delta_rho * inv2
        self._twist = (ds * inv_dt, delta * inv_dt)
        self._twist_cov = ((var_v, cov_vw), (cov_vw, var_w * inv2))

    # ------------------------------------------------------------------ updates

    def _extra_stats(self) -> Dict[str, Any]:
        x = self._x
        p = self._P

        def std(i: int) -> float:
            return math.sqrt(max(float(p[i, i]), 0.0))

        standstill = self._standstill
        return {
            'updates': self._updates,
            'gated': self._gated,
            'comparisons_accepted': self._updates - self._zupt_updates,
            'comparisons_rejected': self._gated,
            'zupt_updates': self._zupt_updates,
            'standstill_rejected_by_gyro': standstill.rejected_by_scatter,
            'bias_prior_widened': self._bias_widened,
            'calibration_widened': self._calibration_widened,
            'slip_intervals': self._slip_intervals,
            'skid_windows': self._skid_windows,
            'last_nis': self._nis,
            'spread_updates': self._spread_updates,
            'gyro_bias_rad_s': x[STATE_GYRO_BIAS],
            'gyro_bias_std_rad_s': std(STATE_GYRO_BIAS),
            'gyro_scale': 1.0 + x[STATE_GYRO_SCALE],
            'gyro_scale_std': std(STATE_GYRO_SCALE),
            'gyro_noise_density': math.sqrt(standstill.arw2),
            'wheel_diameter_ratio': 1.0 + x[STATE_WHEEL_DIAMETER_RATIO],
            'wheel_diameter_ratio_std': std(STATE_WHEEL_DIAMETER_RATIO),
            'wheelbase_scale': 1.0 + x[STATE_WHEELBASE_SCALE],
            'wheelbase_scale_std': std(STATE_WHEELBASE_SCALE),
            'radius_scale': 1.0 + x[STATE_RADIUS_SCALE],
        }
