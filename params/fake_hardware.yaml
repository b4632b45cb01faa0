# navkf_ros parameters for the fake hardware (simulated robot on pseudo-terminals).
# A working default set for all nodes; scripts/bringup_fake.sh passes it to each node.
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

# --- fake_hardware ---
