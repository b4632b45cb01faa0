"""
The EKF's state layout and comparison window (see :mod:`navkf_ros.core.estimators.ekf`).

One named index per state member (robot_localization style); the symbols are those of
doc/estimators.md.
"""

from __future__ import annotations

from dataclasses import dataclass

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

#: A standstill this long is evidence of the bias beyond any gate [s].
_MIN_STANDSTILL_S = 1.0
#: This many comparisons rejected by the gate in a row widen the states they relate.
_REJECT_RUN = 5
#: A comparison is a skid when its NIS exceeds this and its disagreement this fraction of
#: the window's turn (see ``_compare_turning``).
_SKID_NIS = 4.0
_SKID_FRACTION = 0.1


@dataclass
class ComparisonWindow:
    """What the steps of one comparison window add up to (see doc/estimators.md)."""

    valid: bool = True                 # every step was covered by the gyro
    zupt: bool = False                 # the wheels stand still (zero-velocity update)
    steps: int = 0
    duration_s: float = 0.0
    encoder_heading_rad: float = 0.0   # the measurement Z: the encoders' heading change
    distance_m: float = 0.0            # the nominal distance S, the lever of eps
    slip_variance: float = 0.0         # the slip's variance of Z [rad^2]
    turn_rad: float = 0.0              # heading change of the steps linearised as turns
    roll_m: float = 0.0                # what the wheels rolled, the mean of |left|, |right|
