# navkf_setup calibration overlay: pass it after robot.yaml
#   --ros-args --params-file robot.yaml --params-file calibration.yaml
# navkf_setup gyro
/**:
  ros__parameters:
    board_min_counts: 3
    left_wheel_radius_multiplier: 0.998468
    right_wheel_radius_multiplier: 1.001532
    wheel_separation: 0.161947
ekf_node:
  ros__parameters:
    gyro_noise_density: 8.731e-05
    wheel_diameter_ratio_std: 0.0005
    wheelbase_scale_std: 0.0005
gyro_driver:
  ros__parameters:
    scale: 0.995014
    yaw_rate_variance: 7.677e-07
