# navkf_ros parameters for the real robot. Start every node with
#   --ros-args --params-file <this file>
# Values shared by several nodes are set once, under /**.
/**:
  ros__parameters:
    # Robot geometry: the one source of truth (every node reads these).
    wheel_radius: 0.033          # [m] nominal wheel radius
    wheel_separation: 0.16       # [m] distance between the wheels' contact points
    left_wheel_joint: left_wheel_joint
    right_wheel_joint: right_wheel_joint
    odom_frame: odom
    base_frame: base_link

# --- motor_bridge ---

# --- gyro_driver ---

# --- ekf_node ---

# --- quadratic_controller ---
