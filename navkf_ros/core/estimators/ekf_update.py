"""
The EKF's updates: the comparison windows, their gates, and what a run of rejections does.

A mixin of :class:`~navkf_ros.core.estimators.ekf.ExtendedKalmanFilter` (the state,
``P`` and the window are its): a standstill's bias evidence (never gated, widening the
prior when it must), a moving window's encoder heading (gated, a skid down-weighted), the
rule for a run of rejections, the scalar Joseph-form update and the spread of a large
position correction. doc/estimators.md has the models and the reasons.
"""

from __future__ import annotations

import math

from navkf_ros.core.estimators.ekf_state import (
    _I_N, _MIN_STANDSTILL_S, _REJECT_RUN, _SKID_FRACTION, _SKID_NIS, _ZUPT_VARIANCE,
    ComparisonWindow, STATE_GYRO_BIAS, STATE_GYRO_SCALE, STATE_SIZE,
    STATE_WHEEL_DIAMETER_RATIO, STATE_WHEELBASE_SCALE, STATE_WINDOW_HEADING, STATE_X,
    STATE_Y, STATE_YAW)
from navkf_ros.core.kinematics import wrap_angle
import numpy as np


class ComparisonUpdates:
    """The EKF's update half (see the module docstring)."""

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
        if self._gyro_angle_input():
            r_var += 2.0 * cfg.gyro_angle_lsb_rad ** 2 / 12.0
        # Z = (1 + eta) A - eps S / L, linearised (H) at the window's turn for eta.
        h = np.zeros(STATE_SIZE)
        h[STATE_WINDOW_HEADING] = g
        h[STATE_WHEELBASE_SCALE] = a_lin
        h[STATE_WHEEL_DIAMETER_RATIO] = -win.distance_m * inv_l
        z_hat = (g * x[STATE_WINDOW_HEADING]
                 - x[STATE_WHEEL_DIAMETER_RATIO] * win.distance_m * inv_l)
        if win.zupt:
            # A standstill: the gyro's whole output was bias. Its mean is evidence with
            # its own uncertainty (the window's noise), never gated; when it sits beyond
            # the gate from what the prior allows, the prior widens to it. A standstill
            # shorter than _MIN_STANDSTILL_S (the moment a stop begins or ends) tells
            # the output's quantisation more than the bias: it is gated.
            long_enough = win.duration_s >= _MIN_STANDSTILL_S
            if long_enough:
                self._widen_bias_to(win.encoder_heading_rad - z_hat, h, r_var,
                                    win.duration_s)
            # A stop tells the rates and the bias, not where the robot stands.
            if self._update(win.encoder_heading_rad, z_hat, h, r_var, move_position=False,
                            gate=not long_enough):
                self._zupt_updates += 1
        else:
            self._compare_turning(win, z_hat, h, r_var)
        self._new_window()

    def _compare_turning(self, win: ComparisonWindow, z_hat: float, h: np.ndarray,
                         r_var: float) -> None:
        """
        Update with a moving window's encoder heading change: gated, a skid down-weighted.

        Beyond the gate the window is rejected (the heading follows the gyro). Within it,
        a window whose wheels' turning departs from the gyro's by more than two sigma and
        by more than a tenth of the turn is a skid (a base sliding in a turn, wheels
        spinning): its encoder heading counts as if its error were the disagreement
        itself, so it can pull neither the heading nor the gyro's scale.
        """
        y = wrap_angle(win.encoder_heading_rad - z_hat)
        s_var = float(h @ self._P @ h) + r_var
        skid = (y * y > _SKID_NIS * s_var
                and abs(y) > _SKID_FRACTION * max(abs(win.turn_rad), abs(win.encoder_heading_rad)))
        if skid and y * y <= self.config.gate_chi2 * s_var:
            self._skid_windows += 1
            r_var += y * y
        if self._update(win.encoder_heading_rad, z_hat, h, r_var):
            self._reject_run = 0
            if skid:
                self._count_slip()
            else:
                self._in_slip = False
        else:
            self._on_rejected_comparison()

    def _count_slip(self) -> None:
        """
        Count a window of disagreeing turning; a run of them is one slip interval.

        Wheels that slip or spin also misread the distance: the base may have moved
        anything from none to all of what they rolled in the window, so the position's
        covariance takes half of that roll as a standard deviation (both axes).
        """
        if not self._in_slip:
            self._slip_intervals += 1
        self._in_slip = True
        var = (0.5 * self._win.roll_m) ** 2
        self._P[STATE_X, STATE_X] += var
        self._P[STATE_Y, STATE_Y] += var

    def _widen_bias_to(self, y: float, h: np.ndarray, r_var: float, duration_s: float
                       ) -> None:
        """
        Widen the bias prior when a standstill's evidence is beyond the gate from it.

        As if the bias had taken a step at the window's start: the bias, the window's
        heading and the heading move together (``u``), by the variance that makes the
        standstill's normalised innovation 1.
        """
        p = self._P
        s_var = float(h @ p @ h) + r_var
        if y * y <= self.config.gate_chi2 * s_var:
            return
        lever = -duration_s / (1.0 + self._x[STATE_GYRO_SCALE])
        u = np.zeros(STATE_SIZE)
        u[STATE_GYRO_BIAS] = 1.0
        u[STATE_WINDOW_HEADING] = lever
        u[STATE_YAW] = lever
        hu = float(h @ u)
        added = (y * y - s_var) / (hu * hu)
        before = math.sqrt(max(float(p[STATE_GYRO_BIAS, STATE_GYRO_BIAS]), 0.0))
        self._P = p + added * np.outer(u, u)
        self._bias_widened += 1
        after = math.sqrt(float(self._P[STATE_GYRO_BIAS, STATE_GYRO_BIAS]))
        self._record_event(
            'standstill', f'gyro bias: a standstill sits {math.sqrt(y * y / s_var):.1f} '
            f'sigma from the estimate; its uncertainty widened from {_deg_h(before):.0f} '
            f'to {_deg_h(after):.0f} deg/h')

    def _on_rejected_comparison(self) -> None:
        """
        Count a comparison the gate rejected: the wheels' and the gyro's turning disagree.

        The heading follows the gyro (the wheels' turning is not used). A run of
        ``_REJECT_RUN`` in a row widens the states that relate the two (bias, wheel
        diameter ratio, wheelbase) back to at least their priors, with a warning: a
        calibration that has become wrong is not kept locked out.
        """
        self._gated += 1
        self._count_slip()
        self._reject_run += 1
        if self._reject_run < _REJECT_RUN:
            return
        self._reject_run = 0
        self._calibration_widened += 1
        p = self._P
        priors = self._priors()
        for i in (STATE_GYRO_BIAS, STATE_WHEEL_DIAMETER_RATIO, STATE_WHEELBASE_SCALE):
            p[i, i] = max(float(p[i, i]), priors[i] ** 2)
        self._record_event(
            'heading comparison', f"{_REJECT_RUN} comparisons of the wheels' and the "
            "gyro's turning rejected in a row (slip or a wrong calibration): the gyro "
            'bias, wheel diameter ratio and wheelbase uncertainties widened to their priors')

    def _update(self, z: float, z_hat: float, h: np.ndarray, r_var: float,
                move_position: bool = True, gate: bool = True) -> bool:
        """
        Scalar update with measurement ``z`` [rad], its prediction, ``H`` and ``R``.

        ``h`` has shape ``(STATE_SIZE,)``. The innovation is wrapped; with ``gate``, an
        update whose normalised innovation squared exceeds ``gate_chi2`` is rejected.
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
        if gate and nis > self.config.gate_chi2:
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


def _deg_h(rad_s: float) -> float:
    """Return a rate in deg/h."""
    return math.degrees(rad_s) * 3600.0
