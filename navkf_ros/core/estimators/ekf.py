"""
``ekf``: an extended Kalman filter that calibrates the gyro and the wheels as it goes.

State (9)::

    x, y, theta     pose [m, m, rad]
    b               gyro bias [rad/s]                     (random walk)
    s               gyro scale factor error [-]           (random constant)
    eps             wheel diameter ratio error, E_d - 1   (random constant)
    eta             encoder heading scale error [-]       (random constant)
    rho             mean wheel radius scale error [-]     (random constant)
    A               true heading change since the current comparison window began [rad]

Sensor models (``d_L``, ``d_R``: nominal wheel travel from the encoders over one wheel
interval, ``ds_e = (d_L + d_R) / 2``, ``z = (d_R - d_L) / L``; ``delta``: the TRUE
heading change over the interval)::

    gyro:      dpsi = (1 + s) delta + b dt + n_g            (w_m = (1 + s) w + b + n)
    encoders:  z    = (1 + eta) delta - eps ds_e / L + n_e
    distance:  ds   = (1 + rho) ds_e + n_slip

``1 + eta`` is the true wheelbase over the mean true wheel radius, relative to the
nominal ones, ``(b / r) / (b_nom / r_nom)``: UMBmark's E_b over the radius scale, the one
number a turn in place tells the encoders' heading by, and what a spin test (see
:func:`navkf_ros.core.calibration.spin_test_wheel_separation`) calibrates. Its prior is
``wheelbase_scale_std``; ``rho`` only scales distance.

Every wheel interval (the estimators are wheel-clocked, see ``base``) is a prediction:
``delta = (dpsi - b dt) / (1 + s)`` from the gyro (angle random walk as its noise) turns
the heading, ``ds`` moves the pose along the midpoint heading (paper eq. 2-4), ``delta``
is added to ``A``; ``b`` takes its random-walk step.

Every ``ekf_window_s`` the encoders' heading change summed over the window, ``Z``,
updates the state through ``Z = (1 + eta) A - eps S / L`` (``S``: distance in the
window): a scalar update with a wrapped innovation, Mahalanobis gating
(``gate_chi2``: a bump or a slip rejects that window's encoder heading) and the Joseph
form. Through the correlations built up in the window, the update corrects the heading,
the position, and the calibration states. Then ``A`` restarts at zero.

Why windows: encoder counts and the device's 0.01 deg angle are quantised, and both are
cumulative, so their quantisation errors do not add up over a window, while they are as
large as the scale errors to be found in any single 20 ms step (and gating there would
reject the one-count steps and bias the comparison). A window that is due while the
robot turns in place or stands stays open until the turn or the stop ends (at most
``ekf_max_window_s``): the quantisation errors of back-to-back windows are not
independent (the count or the 0.01 deg step that ends one window starts the next),
while the filter takes each window's as its own: one comparison over the whole turn or
stop has the quantisation of its two ends only, and claims no more than that (on
``navkf_bench table2``'s 45 deg turn, 1.13 instead of 1.19 x the perfect-heading floor
under the harsh model).

The scale Jacobians (``d delta / d s`` in the prediction, ``dZ / d eta`` in the
update) are taken at the window's own heading change, summed over the steps that
are turns (a heading change above ten standard deviations of the reading's noise): the
previous window's rate would lag the start and the end of every turn and hand part of
the disagreement to the bias and the heading; a change within the noise is taken as
none, because a Jacobian built from noise correlates with the innovation's noise and
pushes the scale states one way on every straight window.

Zero-velocity update: a window in which the wheels have not turned for ``zupt_hold_s``
is a stop: ``Z = 0`` is then known almost exactly, so the gyro's whole output in the
window is bias. This is how ``b`` is learned. A stop tells the rates and the bias, not
where the robot stands: its gain on ``x``, ``y`` is zero (the Joseph form keeps ``P``
right for any gain), so a bias corrected at a stop does not move the standing robot
through the lever of the run behind it.

Without a stop since the reset, ``b`` is only known to its prior, and on a straight run
at constant speed it is the same observable as ``eps`` (both are a constant heading rate
between the gyro and the encoders): the filter splits the encoders' E_d drift between
the two by their priors. The bias prior and its random walk are the gyro's data-sheet
figures (``gyro_bias_std_rad_s``, ``gyro_bias_walk_rad_s_per_sqrt_s``), so the bias
moves only as fast as the physics allows: a slipping first second, or wheels that
misread every turn, cannot teach a gyro of the CruizCore class a bias of degrees per
second. A worse gyro needs its own (wider) figures in the parameters.

Turns: a skid-steer or slipping base reads each turn by its own factor (the effective
wheelbase widens with the yaw rate), which no constant state explains. A comparison that
contains a turn has ``(ekf_turn_slip_std * turn)^2`` more noise, and ``eta`` takes a
random walk of ``ekf_wheelbase_walk_per_sqrt_rad`` per square-root radian turned, so the
state follows a skid-steer base while the gyro's scale (a data-sheet constant) is not
pulled by it. On a differential-drive base whose wheelbase was calibrated by a spin
test both are set near zero, and then a turn tells the gyro's scale.

No jumps: the position part of an update is applied at most ``ekf_max_jump_m`` at once;
the rest follows over the next wheel steps, at most that much each (the state's other
parts and ``P`` take the whole update at once).

Without a gyro, ``delta`` comes from the encoders (corrected by ``eps``, ``eta``,
``rho``) and no window is compared; the gyro is picked up again at its next sample.

Why these states: with only these sensors a gyro scale error and a wheelbase error are
seen only as their ratio (a turn that the encoders call 90 deg and the gyro 90.45 deg
may be either sensor's fault), so both are states with honest priors and the filter
splits the disagreement by them; ``eps`` is observable on every straight metre once the
bias is known from a stop; ``rho`` is not observable at all (no absolute reference) and
only makes the along-track covariance grow with distance, as the real error does.
Compared with a constant-velocity model with ``v``, ``w`` states, driving the prediction
with the measured increments keeps the distance exactly the encoders' (no lag through an
accelerating start) and the heading exactly the gyro's between updates; the twist comes
out of the same cycle: ``v = ds / dt``, ``w = delta / dt`` with their covariances.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List

from navkf_ros.core.estimators.base import Estimator, Matrix, WheelStep
from navkf_ros.core.kinematics import Pose2D, wrap_angle
import numpy as np

X, Y, T, B, S, E, W, R, A = range(9)
N = 9
D = 9  # the step's heading change, a state only while a step is propagated
_I_N = np.eye(N)

# A step's gyro heading change is a turn (linearisation point of the scale Jacobians)
# when it exceeds this many standard deviations of the reading's noise (squared here).
_TURN_SIGMAS2 = 10.0 ** 2

# The ZUPT's measurement noise: the wheels stand still, so the heading change is zero to
# within this (a wheel may creep by less than a count).
_ZUPT_VARIANCE = 1e-12


def _propagation_template() -> np.ndarray:
    f = np.zeros((N, N + 1))
    f[:, :N] = _I_N
    f[T, D] = 1.0
    f[A, D] = 1.0
    return f


class ExtendedKalmanFilter(Estimator):
    """
    Gyro/odometry EKF with bias, scale-factor and wheel calibration states.

    See the module docstring for the model. ``stats`` reports the estimated gyro bias
    and scale factor, the wheel calibration, gating rejections and ZUPT updates.
    """

    name = 'ekf'

    def _reset_state(self, pose: Pose2D) -> None:
        cfg = self.config
        self._x: List[float] = [pose.x, pose.y, pose.yaw] + [0.0] * (N - 3)
        p = np.zeros((N, N))
        p[B, B] = cfg.gyro_bias_std_rad_s ** 2
        p[S, S] = cfg.gyro_scale_std ** 2
        p[E, E] = cfg.wheel_diameter_ratio_std ** 2
        p[W, W] = cfg.wheelbase_scale_std ** 2
        p[R, R] = cfg.radius_scale_std ** 2
        self._P = p
        self._f_template = _propagation_template()
        self._gated = 0
        self._zupt_updates = 0
        self._updates = 0
        self._nis = 0.0
        self._spread_updates = 0
        self._step_turned = False
        # Position correction still to apply (see ekf_max_jump_m).
        self._pending_xy = (0.0, 0.0)
        self._new_window()

    def _new_window(self) -> None:
        self._x[A] = 0.0
        self._P[A, :] = 0.0
        self._P[:, A] = 0.0
        self._win_valid = True
        self._win_zupt = False
        self._win_steps = 0
        self._win_s = 0.0
        self._win_z = 0.0
        self._win_ds = 0.0
        self._win_slip = 0.0
        # The window's heading change from the steps linearised as turns (see _propagate).
        self._win_turn = 0.0

    def _set_pose(self, pose: Pose2D, cov: Matrix) -> None:
        self._x[X], self._x[Y], self._x[T] = pose
        self._pending_xy = (0.0, 0.0)
        # The new pose is independent of what was learned about the sensors.
        self._P[:3, :] = 0.0
        self._P[:, :3] = 0.0
        self._P[:3, :3] = cov

    @property
    def pose(self) -> Pose2D:
        """Return the current pose estimate (yaw continuous, not wrapped)."""
        x = self._x
        return Pose2D(x[X], x[Y], x[T])

    @property
    def pose_covariance(self) -> Matrix:
        """3x3 covariance of :attr:`pose` (rows/columns x, y, yaw)."""
        return tuple(tuple(row) for row in self._P[:3, :3].tolist())

    @property
    def state(self) -> List[float]:
        """Return the full state vector (a copy), indexed by the X ... A constants."""
        return list(self._x)

    @property
    def covariance(self) -> np.ndarray:
        """Return the full 9 x 9 covariance matrix (a copy)."""
        return self._P.copy()

    def _step(self, step: WheelStep) -> None:
        cfg = self.config
        zupt = step.still and step.still_s >= cfg.zupt_hold_s
        if self._win_steps and zupt != self._win_zupt:
            self._close_window()
        self._propagate(step, zupt)
        if not self._win_valid:
            # A step the gyro did not cover: nothing to compare this window with. Start
            # afresh now, so that a held window does not keep the gyro's return waiting.
            self._new_window()
            return
        # A window that is due stays open through a turn or a stop (see the docstring).
        if self._win_s >= cfg.ekf_window_s - 1e-9 and (
                not (self._step_turned or zupt) or self._win_s >= cfg.ekf_max_window_s - 1e-9):
            self._close_window()

    def _propagate(self, step: WheelStep, zupt: bool) -> None:
        cfg = self.config
        x = self._x
        p = self._P
        dt = step.dt_s
        ds_e = step.ds_m
        z = step.dyaw_enc_rad
        b, s, eps, eta, rho = x[B], x[S], x[E], x[W], x[R]
        inv_l = self._inv_sep
        slip = cfg.slip_variance_m2_per_m
        var_l = slip * abs(step.left_m)
        var_r = slip * abs(step.right_m)
        slip_dyaw = (var_l + var_r) * inv_l * inv_l

        j = np.zeros(N)
        self._step_turned = False
        dpsi = step.dyaw_gyro_rad
        if dpsi is not None:
            inv_1s = 1.0 / (1.0 + s)
            delta = (dpsi - b * dt) * inv_1s
            j[B] = -dt * inv_1s
            q_delta = cfg.gyro_arw_rad_per_sqrt_s ** 2 * dt * inv_1s * inv_1s
            if cfg.gyro_input == 'rate':
                q_delta += cfg.gyro_rate_lsb_rad_s ** 2 / 12.0 * dt * dt
                q_read = q_delta
            else:
                q_read = q_delta + 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
            # d delta / d s at this step's own heading change where it is a turn (see the
            # module docstring: not at noise, not at the previous window's rate).
            if not step.still and delta * delta > _TURN_SIGMAS2 * q_read:
                j[S] = -delta * inv_1s
                self._win_turn += delta
                # A turn in place (a turning radius under a quarter of the wheelbase)
                # holds the window open; a curve driven along does not (its windows
                # also teach the wheel diameter ratio, and are not lost to a gyro gap).
                self._step_turned = abs(ds_e) < 0.25 * abs(z) / inv_l
        else:
            # Heading change from the encoders, corrected with the calibration states.
            gain = 1.0 / (1.0 + eta)
            delta = gain * (z + eps * ds_e * inv_l)
            j[E] = gain * ds_e * inv_l
            j[W] = -delta * gain
            q_delta = gain * gain * slip_dyaw
            self._win_valid = False
        # Augmented covariance [state, delta]; c = cov(state, delta) = P J^T.
        c = p @ j
        pa = np.empty((N + 1, N + 1))
        pa[:N, :N] = p
        pa[:N, D] = c
        pa[D, :N] = c
        pa[D, D] = float(j @ c) + q_delta

        mid = x[T] + 0.5 * delta
        cm = math.cos(mid)
        sm = math.sin(mid)
        ds = (1.0 + rho) * ds_e
        x_new = list(x)
        x_new[X] += ds * cm
        x_new[Y] += ds * sm
        x_new[T] += delta
        x_new[A] += delta
        f = self._f_template.copy()
        f[X, T] = -ds * sm
        f[X, D] = -0.5 * ds * sm
        f[X, R] = ds_e * cm
        f[Y, T] = ds * cm
        f[Y, D] = 0.5 * ds * cm
        f[Y, R] = ds_e * sm
        p_new = f @ pa @ f.T
        var_ds = 0.25 * (var_l + var_r)
        p_new[X, X] += var_ds * cm * cm
        p_new[X, Y] += var_ds * cm * sm
        p_new[Y, X] += var_ds * cm * sm
        p_new[Y, Y] += var_ds * sm * sm
        p_new[B, B] += cfg.gyro_bias_walk_rad_s_per_sqrt_s ** 2 * dt
        # A skid-steer base's effective wheelbase changes with the turn (random walk per
        # radian turned), so the state can follow it.
        p_new[W, W] += cfg.ekf_wheelbase_walk_per_sqrt_rad ** 2 * abs(delta)
        self._x = x_new
        self._P = p_new
        if self._pending_xy != (0.0, 0.0):
            self._apply_position(*self._pending_xy)

        self._win_zupt = zupt
        self._win_steps += 1
        self._win_s += dt
        self._win_z += z
        self._win_ds += ds_e
        self._win_slip += slip_dyaw

        # The twist is one step's increments over dt: here the counts' and the device
        # angle's quantisation do count (they only cancel over many steps).
        inv_dt = 1.0 / dt
        inv2 = inv_dt * inv_dt
        tick_m = self._r * cfg.tick_rad
        var_v = (var_ds + tick_m * tick_m / 12.0 + ds_e * ds_e * float(p[R, R])) * inv2
        var_w = float(pa[D, D])
        if cfg.gyro_input == 'angle' and dpsi is not None:
            var_w += 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        cov_vw = ds_e * float(c[R]) * inv2
        self._twist = (ds * inv_dt, delta * inv_dt)
        self._twist_cov = ((var_v, cov_vw), (cov_vw, var_w * inv2))

    def _close_window(self) -> None:
        """Compare the window's encoder heading change with ``A``; start a new window."""
        if not (self._win_valid and self._win_steps):
            self._new_window()
            return
        cfg = self.config
        x = self._x
        p = self._P
        inv_l = self._inv_sep
        g = 1.0 + x[W]
        if self._win_zupt:
            r_var = _ZUPT_VARIANCE
            a_lin = 0.0
        else:
            # Slip adds up over the window; the counts' quantisation does not (it is the
            # first and last count's), taken as if both wheels' errors were opposed.
            tick_m = self._r * cfg.tick_rad
            r_var = self._win_slip + 8.0 * tick_m * tick_m / 12.0 * inv_l * inv_l
            a_lin = self._win_turn
            # What slip or a skid-steer base can do to the encoders' reading of a turn.
            r_var += (cfg.ekf_turn_slip_std * a_lin) ** 2
        if cfg.gyro_input == 'angle':
            r_var += 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        h = np.zeros(N)
        h[A] = g
        h[W] = a_lin
        h[E] = -self._win_ds * inv_l
        z_hat = g * x[A] - x[E] * self._win_ds * inv_l
        ph = p @ h
        s_var = float(h @ ph) + r_var
        innovation = wrap_angle(self._win_z - z_hat)
        nis = innovation * innovation / s_var
        self._nis = nis
        if nis > cfg.gate_chi2:
            self._gated += 1
        else:
            k = ph / s_var
            if self._win_zupt:
                # A stop tells the rates and the bias, not where the robot stands.
                k[X] = 0.0
                k[Y] = 0.0
            dx = [ki * innovation for ki in k.tolist()]
            pending = (self._pending_xy[0] + dx[X], self._pending_xy[1] + dx[Y])
            dx[X] = dx[Y] = 0.0
            self._x = [xi + di for xi, di in zip(x, dx)]
            self._apply_position(*pending)
            # Joseph form (I - K H) P (I - K H)^T + K R K^T: stays symmetric positive
            # semi-definite under rounding, which the short form P - K H P does not
            # guarantee once the calibration variances are tiny after a long run.
            a = _I_N - np.outer(k, h)
            self._P = a @ p @ a.T + r_var * np.outer(k, k)
            self._updates += 1
            if self._win_zupt:
                self._zupt_updates += 1
        self._new_window()

    def _apply_position(self, dx: float, dy: float) -> None:
        """Move the position by (dx, dy), at most ``ekf_max_jump_m`` now; keep the rest."""
        size = math.hypot(dx, dy)
        limit = self.config.ekf_max_jump_m
        scale = 1.0 if size <= limit else limit / size
        self._x[X] += scale * dx
        self._x[Y] += scale * dy
        self._pending_xy = ((1.0 - scale) * dx, (1.0 - scale) * dy)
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
            'gyro_bias_rad_s': x[B],
            'gyro_bias_std_rad_s': math.sqrt(max(float(p[B, B]), 0.0)),
            'gyro_scale': 1.0 + x[S],
            'gyro_scale_std': math.sqrt(max(float(p[S, S]), 0.0)),
            'wheel_diameter_ratio': 1.0 + x[E],
            'wheelbase_scale': 1.0 + x[W],
            'radius_scale': 1.0 + x[R],
        }
