"""Pure algorithm core of navkf_ros: kinematics, simulator, estimators, controller (no rclpy)."""
