"""
Calibration maths of a differential-drive robot with wheel encoders and a yaw gyro.

Pure (no rclpy, no I/O but the overlay file): :mod:`.spin` the wheelbase spin test and
the gyro scale from the same turns, :mod:`.umbmark` Borenstein's UMBmark, :mod:`.gyro`
bias, noise and Allan deviation, :mod:`.step_response` a wheel's speed step,
:mod:`.wiring` the self-test's findings, :mod:`.motion` the runs' motions by the wheel
odometry, :mod:`.overlay` the ``calibration.yaml`` writer. ``navkf_setup``
(``navkf_ros.tools.calibration_cli``) runs them on the robot; doc/calibration.md is the manual.
"""

from navkf_ros.core.calibration.spin import (
    spin_test, spin_test_wheel_separation, SpinResult, true_turn_rad)

__all__ = ['spin_test', 'spin_test_wheel_separation', 'SpinResult', 'true_turn_rad']
