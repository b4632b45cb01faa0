"""Pure algorithm core of navkf_ros: kinematics, estimators, controller, calibration (no rclpy)."""
