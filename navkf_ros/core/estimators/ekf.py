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

from dataclasses import dataclass
import math
from typing import Any, Dict, List

from navkf_ros.core.estimators.base import Estimator, Matrix, WheelStep
from navkf_ros.core.kinematics import Pose2D, wrap_angle
import numpy as np

# The state layout (robot_localization style: one named index per state member).
STATE_SIZE = 9
(STATE_X, STATE_Y, STATE_YAW, STATE_GYRO_BIAS, STATE_GYRO_SCALE, STATE_WHEEL_DIAMETER_RATIO,
 STATE_WHEELBASE_SCALE, STATE_RADIUS_SCALE, STATE_WINDOW_HEADING) = range(STATE_SIZE)
#: Index of the step's heading change ``delta`` in the augmented covariance: a state only
#: while one step is predicted.
AUGMENTED_STEP_HEADING = STATE_SIZE
_I_N = np.eye(STATE_SIZE)

# A step's gyro heading change is a turn (linearisation point of the scale Jacobians)
# when it exceeds this many standard deviations of the reading's noise (squared here).
_TURN_SIGMAS2 = 10.0 ** 2

# The ZUPT's measurement noise: the wheels stand still, so the heading change is zero to
# within this (a wheel may creep by less than a count).
_ZUPT_VARIANCE = 1e-12


@dataclass
class _ComparisonWindow:
    """What the steps of one comparison window add up to (see doc/estimators.md)."""

    valid: bool = True                 # every step was covered by the gyro
    zupt: bool = False                 # the wheels stand still (zero-velocity update)
    steps: int = 0
    duration_s: float = 0.0
    encoder_heading_rad: float = 0.0   # the measurement Z: the encoders' heading change
    distance_m: float = 0.0            # the nominal distance S, the lever of eps
    slip_variance: float = 0.0         # the slip's variance of Z [rad^2]
    turn_rad: float = 0.0              # heading change of the steps linearised as turns


def _prediction_jacobian_template() -> np.ndarray:
    """Return F's constant part: ``STATE_SIZE x (STATE_SIZE + 1)``, over [state, delta]."""
    f = np.zeros((STATE_SIZE, STATE_SIZE + 1))
    f[:, :STATE_SIZE] = _I_N
    f[STATE_YAW, AUGMENTED_STEP_HEADING] = 1.0
    f[STATE_WINDOW_HEADING, AUGMENTED_STEP_HEADING] = 1.0
    return f


class ExtendedKalmanFilter(Estimator):
    """
    Gyro/odometry EKF with bias, scale-factor and wheel calibration states.

    filterpy's shape: :meth:`_predict` once per wheel interval, :meth:`_update` with a
    measurement, its prediction, ``H`` and ``R`` once per comparison window; the
    innovation ``y`` and its variance ``S`` of the last update are kept for the gate and
    the diagnostics. State layout: the ``STATE_*`` indices of this module. ``stats``
    reports the estimated gyro bias and scale factor, the wheel calibration, gating
    rejections and ZUPT updates.
    """

    name = 'ekf'

    def _reset_state(self, pose: Pose2D) -> None:
        cfg = self.config
        self._x: List[float] = [pose.x, pose.y, pose.yaw] + [0.0] * (STATE_SIZE - 3)
        p = np.zeros((STATE_SIZE, STATE_SIZE))
        p[STATE_GYRO_BIAS, STATE_GYRO_BIAS] = cfg.gyro_bias_std_rad_s ** 2
        p[STATE_GYRO_SCALE, STATE_GYRO_SCALE] = cfg.gyro_scale_std ** 2
        p[STATE_WHEEL_DIAMETER_RATIO, STATE_WHEEL_DIAMETER_RATIO] = \
            cfg.wheel_diameter_ratio_std ** 2
        p[STATE_WHEELBASE_SCALE, STATE_WHEELBASE_SCALE] = cfg.wheelbase_scale_std ** 2
        p[STATE_RADIUS_SCALE, STATE_RADIUS_SCALE] = cfg.radius_scale_std ** 2
        self._P = p
        self._f_template = _prediction_jacobian_template()
        self._gated = 0
        self._zupt_updates = 0
        self._updates = 0
        self._y = 0.0   # innovation of the last update [rad]
        self._S = 1.0   # its variance [rad^2]
        self._nis = 0.0
        self._step_turned = False
        # Position correction still to apply (ekf_max_jump_m), and how often one was spread.
        self._pending_xy = (0.0, 0.0)
        self._spread_updates = 0
        self._new_window()

    def _new_window(self) -> None:
        self._x[STATE_WINDOW_HEADING] = 0.0
        self._P[STATE_WINDOW_HEADING, :] = 0.0
        self._P[:, STATE_WINDOW_HEADING] = 0.0
        self._win = _ComparisonWindow()

    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        self._x[STATE_X], self._x[STATE_Y], self._x[STATE_YAW] = pose
        self._pending_xy = (0.0, 0.0)
        # The new pose is independent of what was learned about the sensors.
        self._P[:3, :] = 0.0
        self._P[:, :3] = 0.0
        self._P[:3, :3] = cov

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
        zupt = step.still and step.still_s >= cfg.zupt_hold_s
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

    def _predict(self, step: WheelStep, zupt: bool) -> None:
        """
        Predict over one wheel interval with the measured increments as inputs.

        ``P`` is propagated through the augmented covariance of [state, delta]
        (``STATE_SIZE + 1`` square): ``delta``, the step's true heading change, is a
        function ``J`` of the state plus its own noise ``q_delta``.
        """
        cfg = self.config
        x = self._x
        p = self._P
        win = self._win
        dt, ds_e, z = step.dt_s, step.ds_m, step.dyaw_enc_rad
        # The calibration states are contiguous: bias, scale, eps, eta, rho.
        b, s, eps, eta, rho = x[STATE_GYRO_BIAS:STATE_WINDOW_HEADING]
        inv_l = self._inv_sep
        slip = cfg.slip_variance_m2_per_m
        var_l = slip * abs(step.left_m)
        var_r = slip * abs(step.right_m)
        slip_dyaw = (var_l + var_r) * inv_l * inv_l

        j = np.zeros(STATE_SIZE)   # d delta / d state
        self._step_turned = False
        dpsi = step.dyaw_gyro_rad
        if dpsi is not None:
            inv_1s = 1.0 / (1.0 + s)
            delta = (dpsi - b * dt) * inv_1s
            j[STATE_GYRO_BIAS] = -dt * inv_1s
            q_delta = cfg.gyro_arw_rad_per_sqrt_s ** 2 * dt * inv_1s * inv_1s
            if cfg.gyro_input == 'rate':
                q_delta += cfg.gyro_rate_lsb_rad_s ** 2 / 12.0 * dt * dt
                q_read = q_delta
            else:
                q_read = q_delta + 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
            # d delta / d s at this step's own heading change where it is a turn (not at
            # noise, not at the previous window's rate: doc/estimators.md).
            if not step.still and delta * delta > _TURN_SIGMAS2 * q_read:
                j[STATE_GYRO_SCALE] = -delta * inv_1s
                win.turn_rad += delta
                # A turn in place (a turning radius under a quarter of the wheelbase)
                # holds the window open; a curve driven along does not (its windows
                # also teach the wheel diameter ratio, and are not lost to a gyro gap).
                self._step_turned = abs(ds_e) < 0.25 * abs(z) / inv_l
        else:
            # Heading change from the encoders, corrected with the calibration states.
            gain = 1.0 / (1.0 + eta)
            delta = gain * (z + eps * ds_e * inv_l)
            j[STATE_WHEEL_DIAMETER_RATIO] = gain * ds_e * inv_l
            j[STATE_WHEELBASE_SCALE] = -delta * gain
            q_delta = gain * gain * slip_dyaw
            win.valid = False
        # Augmented covariance [state, delta]; c = cov(state, delta) = P J^T.
        i_delta = AUGMENTED_STEP_HEADING
        c = p @ j
        pa = np.empty((STATE_SIZE + 1, STATE_SIZE + 1))
        pa[:STATE_SIZE, :STATE_SIZE] = p
        pa[:STATE_SIZE, i_delta] = c
        pa[i_delta, :STATE_SIZE] = c
        pa[i_delta, i_delta] = float(j @ c) + q_delta

        mid = x[STATE_YAW] + 0.5 * delta
        cm = math.cos(mid)
        sm = math.sin(mid)
        ds = (1.0 + rho) * ds_e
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
        var_ds = 0.25 * (var_l + var_r)
        p_new[STATE_X, STATE_X] += var_ds * cm * cm
        p_new[STATE_X, STATE_Y] += var_ds * cm * sm
        p_new[STATE_Y, STATE_X] += var_ds * cm * sm
        p_new[STATE_Y, STATE_Y] += var_ds * sm * sm
        p_new[STATE_GYRO_BIAS, STATE_GYRO_BIAS] += \
            cfg.gyro_bias_walk_rad_s_per_sqrt_s ** 2 * dt
        # A skid-steer base's effective wheelbase changes with the turn (a random walk per
        # radian turned), so the state can follow it.
        p_new[STATE_WHEELBASE_SCALE, STATE_WHEELBASE_SCALE] += \
            cfg.ekf_wheelbase_walk_per_sqrt_rad ** 2 * abs(delta)
        self._x = x_new
        self._P = p_new
        if self._pending_xy != (0.0, 0.0):
            self._apply_position(*self._pending_xy)

        win.zupt = zupt
        win.steps += 1
        win.duration_s += dt
        win.encoder_heading_rad += z
        win.distance_m += ds_e
        win.slip_variance += slip_dyaw

        # The twist is one step's increments over dt: here the counts' and the device
        # angle's quantisation do count (they only cancel over many steps).
        inv_dt = 1.0 / dt
        inv2 = inv_dt * inv_dt
        tick_m = self._r * cfg.tick_rad
        var_v = (var_ds + tick_m * tick_m / 12.0
                 + ds_e * ds_e * float(p[STATE_RADIUS_SCALE, STATE_RADIUS_SCALE])) * inv2
        var_w = float(pa[i_delta, i_delta])
        if cfg.gyro_input == 'angle' and dpsi is not None:
            var_w += 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        cov_vw = ds_e * float(c[STATE_RADIUS_SCALE]) * inv2
        self._twist = (ds * inv_dt, delta * inv_dt)
        self._twist_cov = ((var_v, cov_vw), (cov_vw, var_w * inv2))

    def _close_window(self) -> None:
        """Compare the window's encoder heading change with its prediction; start anew."""
        win = self._win
        if not (win.valid and win.steps):
            self._new_window()
            return
        cfg = self.config
        x = self._x
        inv_l = self._inv_sep
        g = 1.0 + x[STATE_WHEELBASE_SCALE]
        if win.zupt:
            r_var = _ZUPT_VARIANCE
            a_lin = 0.0
        else:
            # Slip adds up over the window; the counts' quantisation does not (it is the
            # first and last count's), taken as if both wheels' errors were opposed.
            tick_m = self._r * cfg.tick_rad
            r_var = win.slip_variance + 8.0 * tick_m * tick_m / 12.0 * inv_l * inv_l
            a_lin = win.turn_rad
            # What slip or a skid-steer base can do to the encoders' reading of a turn.
            r_var += (cfg.ekf_turn_slip_std * a_lin) ** 2
        if cfg.gyro_input == 'angle':
            r_var += 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        # Z = (1 + eta) A - eps S / L, linearised (H) at the window's turn for eta.
        h = np.zeros(STATE_SIZE)
        h[STATE_WINDOW_HEADING] = g
        h[STATE_WHEELBASE_SCALE] = a_lin
        h[STATE_WHEEL_DIAMETER_RATIO] = -win.distance_m * inv_l
        z_hat = (g * x[STATE_WINDOW_HEADING]
                 - x[STATE_WHEEL_DIAMETER_RATIO] * win.distance_m * inv_l)
        # A stop tells the rates and the bias, not where the robot stands.
        updated = self._update(win.encoder_heading_rad, z_hat, h, r_var,
                               move_position=not win.zupt)
        if updated and win.zupt:
            self._zupt_updates += 1
        self._new_window()

    def _update(self, z: float, z_hat: float, h: np.ndarray, r_var: float,
                move_position: bool = True) -> bool:
        """
        Scalar update with measurement ``z`` [rad], its prediction, ``H`` and ``R``.

        ``h`` has shape ``(STATE_SIZE,)``. The innovation is wrapped; an update whose
        normalised innovation squared exceeds ``gate_chi2`` is rejected (counted).
        ``move_position`` False zeroes the gain on x, y (the Joseph form below keeps P
        right for any gain). The position part is applied through
        :meth:`_apply_position`. Returns whether the state was updated.
        """
        x = self._x
        p = self._P
        ph = p @ h
        self._S = float(h @ ph) + r_var
        self._y = wrap_angle(z - z_hat)
        nis = self._y * self._y / self._S
        self._nis = nis
        if nis > self.config.gate_chi2:
            self._gated += 1
            return False
        k = ph / self._S
        if not move_position:
            k[STATE_X] = 0.0
            k[STATE_Y] = 0.0
        dx = [ki * self._y for ki in k.tolist()]
        pending = (self._pending_xy[0] + dx[STATE_X], self._pending_xy[1] + dx[STATE_Y])
        dx[STATE_X] = dx[STATE_Y] = 0.0
        self._x = [xi + di for xi, di in zip(x, dx)]
        self._apply_position(*pending)
        # Joseph form (I - K H) P (I - K H)^T + K R K^T: stays symmetric positive
        # semi-definite under rounding, which the short form P - K H P does not
        # guarantee once the calibration variances are tiny after a long run.
        a = _I_N - np.outer(k, h)
        self._P = a @ p @ a.T + r_var * np.outer(k, k)
        self._updates += 1
        return True

    def _apply_position(self, dx_m: float, dy_m: float) -> None:
        """Move the position by (dx, dy), at most ``ekf_max_jump_m`` now; keep the rest."""
        size = math.hypot(dx_m, dy_m)
        limit = self.config.ekf_max_jump_m
        scale = 1.0 if size <= limit else limit / size
        self._x[STATE_X] += scale * dx_m
        self._x[STATE_Y] += scale * dy_m
        self._pending_xy = ((1.0 - scale) * dx_m, (1.0 - scale) * dy_m)
        if scale < 1.0:
            self._spread_updates += 1

    def _extra_stats(self) -> Dict[str, Any]:
        x = self._x
        p = self._P
        return {
            'updates': self._updates,
            'gated': self._gated,
            'zupt_updates': self._zupt_updates,
            'last_nis': self._nis,
            'spread_updates': self._spread_updates,
            'gyro_bias_rad_s': x[STATE_GYRO_BIAS],
            'gyro_bias_std_rad_s': math.sqrt(max(float(p[STATE_GYRO_BIAS, STATE_GYRO_BIAS]),
                                                 0.0)),
            'gyro_scale': 1.0 + x[STATE_GYRO_SCALE],
            'gyro_scale_std': math.sqrt(max(float(p[STATE_GYRO_SCALE, STATE_GYRO_SCALE]),
                                            0.0)),
            'wheel_diameter_ratio': 1.0 + x[STATE_WHEEL_DIAMETER_RATIO],
            'wheelbase_scale': 1.0 + x[STATE_WHEELBASE_SCALE],
            'radius_scale': 1.0 + x[STATE_RADIUS_SCALE],
        }
