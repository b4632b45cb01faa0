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
gyro_driver:
  ros__parameters:
    port: /tmp/navkf/gyro        # fake_hardware's gyro_port symlink
    baud: 115200                 # [baud] (a pty ignores it)
    rate_hz: 100                 # [Hz] must equal fake_hardware's gyro_rate_hz
    frame_id: imu_link
    invert: true                 # the emulator is clockwise-positive, like the device
    scale: 1.0
    angle_wrap_deg: 180.0        # [deg] the emulator wraps over [-180, 180)
    yaw_rate_variance: 7.615e-07 # [(rad/s)^2] (0.05 deg/s)^2, the emulator's default noise
    yaw_variance: 3.046e-04      # [rad^2] (1 deg)^2
    configure_device: true       # exercise $MIA at start (the emulator answers it)
    reset_on_start: false
    command_terminator: cr
    read_rate: 200.0             # [Hz]
    reopen_timeout: 1.0          # [s]

# --- ekf_node ---

# --- quadratic_controller ---

# --- fake_hardware ---
