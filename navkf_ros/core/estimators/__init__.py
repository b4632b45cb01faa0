"""
Dead-reckoning estimators behind one interface, and a registry by mode name.

``make_estimator(mode, config)`` builds one of :data:`ESTIMATORS`:

* ``encoder`` - wheel odometry only (paper eq. 1-4);
* ``gyro`` - encoder distance, gyro heading (the paper's "encoder + gyro");
* ``gyrodometry`` - Borenstein and Feng's threshold switching (1996);
* ``kf`` - the paper's indirect error-state Kalman filter (eq. 9-10);
* ``ekf`` - an EKF with gyro bias, gyro scale and wheel calibration states.

The interface is :class:`~navkf_ros.core.estimators.base.Estimator`; the models and the
reasons for them are in doc/estimators.md.
"""

from __future__ import annotations

from typing import Dict, Optional, Type

from navkf_ros.core.estimators.base import Estimator
from navkf_ros.core.estimators.config import EstimatorConfig, GYRO_INPUTS
from navkf_ros.core.estimators.ekf import ExtendedKalmanFilter
from navkf_ros.core.estimators.encoder import EncoderEstimator
from navkf_ros.core.estimators.errors import (
    EstimatorError, EstimatorInputError, OutOfOrderError)
from navkf_ros.core.estimators.gyro import GyroEstimator
from navkf_ros.core.estimators.gyrodometry import GyrodometryEstimator
from navkf_ros.core.estimators.kf import PaperKalmanFilter

#: Estimator class by mode name, in the order the tables list them.
ESTIMATORS: Dict[str, Type[Estimator]] = {
    'encoder': EncoderEstimator,
    'gyro': GyroEstimator,
    'gyrodometry': GyrodometryEstimator,
    'kf': PaperKalmanFilter,
    'ekf': ExtendedKalmanFilter,
}

__all__ = [
    'ESTIMATORS', 'Estimator', 'EstimatorConfig', 'EstimatorError', 'EstimatorInputError',
    'GYRO_INPUTS', 'make_estimator', 'OutOfOrderError',
]


def make_estimator(mode: str, config: Optional[EstimatorConfig] = None) -> Estimator:
    """
    Build the estimator named ``mode`` (a key of :data:`ESTIMATORS`).

    Raises
    ------
    ValueError
        ``mode`` is not a known estimator.

    """
    try:
        cls = ESTIMATORS[mode]
    except (KeyError, TypeError):
        raise ValueError(
            f'unknown estimator mode {mode!r}; known: {", ".join(ESTIMATORS)}') from None
    return cls(config)
