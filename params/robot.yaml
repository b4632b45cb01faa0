# navkf_ros parameters for the real robot. Start every node with
#   --ros-args --params-file <this file>
# Values shared by several nodes are set once, under /**.
/**:
  ros__parameters:
    # Robot geometry: the one source of truth (every node reads these).
    wheel_radius: 0.033          # [m] nominal wheel radius
    wheel_separation: 0.16       # [m] distance between the wheels' contact points
    left_wheel_radius_multiplier: 1.0   # each wheel's radius over wheel_radius (UMBmark,
    right_wheel_radius_multiplier: 1.0  # navkf_setup umbmark; doc/calibration.md)
    left_wheel_joint: left_wheel_joint
    right_wheel_joint: right_wheel_joint
    odom_frame: odom
    base_frame: base_link
    frame_prefix: '<namespace>/'  # before every frame id: r1/odom in /r1, odom in / ('': none)
    # Encoders and the motor board's firmware (motor_bridge, ekf_node; fake_hardware too).
    # They MUST match the robot and the firmware: `m` arguments are counts per PID frame,
    # round(w / 2pi * ticks_per_rev * frame), frame = 1000 // PID_RATE integer ms.
    ticks_per_rev: 1320          # [counts/rev] encoder CPR x 4 (quadrature) x gear ratio
    pid_rate: 30.0               # the firmware's PID_RATE as in its source (30: 33 ms frames)
    board_min_counts: 3          # [counts/frame] smallest target the board starts a wheel with
                                 # (Kp 20, Ko 50: 3; motor_bridge and the controller's floors)

# --- motor_bridge ---
motor_bridge:
  ros__parameters:
    port: /dev/ttyACM0           # the Arduino's USB serial device (a udev symlink is better)
    baud: 57600                  # [baud] the firmware's BAUDRATE
    max_wheel_speed: 15.0        # [rad/s] clamp (0.5 m/s with a 33 mm wheel)
    wheel_speed_limit: 30.0      # [rad/s] e readings implying a faster wheel are dropped (> max)
    max_wheel_accel: 30.0        # [rad/s^2] ramp of the commanded wheel speed
    command_timeout: 0.5         # [s] no command for this long -> m 0 0
    poll_rate: 30.0              # [Hz] control step: one m and one e per step
    startup_delay: 2.0           # [s] the Arduino resets when the port opens
    reply_timeout: 0.1           # [s] longest wait for one reply
    silence_tolerance: 0.5       # [s] a silent board is stopped and pinged after this
    silent_timeout: 1.0          # [s] ... and lost (port reopened) after this more
    pid_gains: [20, 12, 0, 50]   # Kp Kd Ki Ko sent with u at every connect and board reset
    stall_window: 1.0            # [s] a wheel commanded to move that does not: diagnostics WARN
    cmd_vel_stamped: false       # cmd_vel as TwistStamped instead of Twist
    # Emergency stop (doc/safety.md): estop topic, ~/estop, ~/release
    start_latched: false         # true: latched at start, ~/release before the first command
    estop_heartbeat_timeout: 0.0 # [s] dead-man: stop when no estop false for this long (0: off)
    # Command inputs, highest priority wins, each lets go after its timeout (twist_mux's
    # layout: a twist_mux topics: section pastes here; type twist or wheels)
    command_inputs: [teleop, cmd_vel, wheel_commands]
    topics:
      teleop: {topic: teleop/cmd_vel, type: twist, priority: 100, timeout: 0.5}
      cmd_vel: {topic: cmd_vel, type: twist, priority: 50, timeout: 0.5}
      wheel_commands: {topic: wheel_commands, type: wheels, priority: 10, timeout: 0.5}

# --- gyro_driver ---
gyro_driver:
  ros__parameters:
    port: /dev/ttyUSB0           # the gyro's USB-serial adapter (a udev symlink is better)
    baud: 115200                 # [baud] 8N1; one of 115200 57600 38400 28800 19200 9600 4800
    rate_hz: 100                 # [Hz] the device's output rate: 25, 50 or 100
    frame_id: imu_link
    invert: true                 # negate the device's clockwise-positive values (REP 103)
    scale: 1.0                   # scale-factor correction applied to rate and yaw
    angle_wrap_deg: 0.0          # [deg] 0: wrap period (360 or 655.36) detected from the
                                 # rate; > 0 only if the unit's wrap is known: [-w, w)
    yaw_rate_variance: 7.615e-07 # [(rad/s)^2] (0.05 deg/s)^2, angular_velocity_covariance[8]
    yaw_variance: 3.046e-04      # [rad^2] (1 deg)^2, orientation_covariance[8] of imu/data
    configure_device: false      # true: send $MIA,I,B,<baud>,R,<rate_hz>,D,Y,N on open
    reset_on_start: false        # true: send $MIB,RESET on first open (robot must be still)
    command_terminator: cr       # what follows a command's *hh: cr, crlf or none
    read_rate: 10.0              # [Hz] port polling (reopen, safety-net reads)
    wake_on_data: true           # read as bytes arrive (false: poll at read_rate)
    reopen_timeout: 1.0          # [s] reopen the port after this long without a byte

# --- ekf_node ---
ekf_node:
  ros__parameters:
    mode: ekf                    # encoder, gyro, gyrodometry, kf (the paper's) or ekf
    gyro_input: auto             # auto: imu/data's orientation if it has one, else a rate (imu/data or imu/data_raw); angle; rate
    publish_tf: true             # odom -> base_link (needs tf2_ros; logged once if missing)
    publish_comparison: false    # true: also every other estimator on odom/<mode>
    publish_on_gyro: true        # also odom at every gyro sample (pose carried to its time)
    publish_rate: 50.0           # [Hz] at most this many odom + TF a second (0: every input)
    publish_timing: false        # debug: ~/timing for navkf_bench latency
    wheel_speed_limit: 30.0      # [rad/s] readings implying a faster wheel are dropped
    gyro_timeout: 0.2            # [s] gyro silent this long (stamps): encoder heading
    time_jump_threshold: 1.0     # [s] a stamp this much older resets (sim restart, bag loop)
    # What the filters are told about the sensors (data sheet figures, not the truth).
    slip_variance: 1.0e-8        # [m^2/m] wheel slip variance per metre rolled
    radius_scale_std: 0.1        # mean wheel radius on its floor (relative; 0.003 once measured there)
    wheel_diameter_ratio_std: 0.005  # prior of UMBmark E_d - 1
    wheelbase_scale_std: 0.02    # prior of the wheelbase/radius error (0.0005 after a spin test)
    gyro_noise_density: 8.727e-5 # [rad/sqrt(s)] 0.05 deg/s per 100 Hz sample
    gyro_bias_std: 1.454e-4      # [rad/s] prior of the gyro bias (30 deg/h: 3 x the drift)
    gyro_bias_walk: 2.424e-6     # [rad/s/sqrt(s)] bias random walk (3 x 10 deg/h/sqrt(h))
    gyro_scale_std: 0.005        # prior of the gyro scale factor error (0.5 %)
    zupt_hold: 0.5               # [s] wheels still this long: zero-velocity update
    compare_window: 0.25         # [s] EKF encoder-vs-gyro comparison window
    compare_window_max: 5.0      # [s] ... held open through a turn in place or a stop, up to this
    gate_chi2: 10.83             # Mahalanobis gate (chi-square 1 dof, 0.1 %)
    gyrodometry_threshold: 0.05  # [rad/s] Borenstein-Feng switching threshold
    kf_max_accel: 0.5            # [m/s^2] paper KF: a_max in G
    kf_max_yaw_rate: 2.0         # [rad/s] paper KF: W_max in G
    kf_heading_noise: 8.727e-3   # [rad] paper KF: measurement noise (0.5 deg)
    turn_slip_std: 0.2           # EKF: turn reading uncertainty (fraction; skid-steer)
    wheelbase_walk: 0.1          # [1/sqrt(rad)] EKF: effective wheelbase walk per turn
    max_jump: 0.01               # [m] EKF: largest position correction at once
    diagnostics_period: 1.0      # [s]

# --- quadratic_controller ---
quadratic_controller:
  ros__parameters:
    law: quadratic_curve         # quadratic_curve (the paper's 3.1) or pure_pursuit (baseline)
    max_linear_speed: 0.3        # [m/s] speed limit
    max_angular_speed: 1.5       # [rad/s] yaw-rate limit (turns in place use it)
    max_linear_accel: 0.5        # [m/s^2] acceleration and braking limit
    max_angular_accel: 2.0       # [rad/s^2] yaw acceleration limit
    lookahead_max: 0.5           # [m] S_max: target this far along the path ahead
    lookahead_gain: 0.5          # [m] rho of S = S_max / (1 + rho |A|), shrinks S on curves
    xy_goal_tolerance: 0.005     # [m] position reached (latched: then only the heading)
    yaw_goal_tolerance: 0.005    # [rad] heading reached (0.29 deg)
    control_rate: 20.0           # [Hz] wheel_commands rate while a goal is active
    odom_timeout: 0.5            # [s] odometry older than this -> zero wheel commands
    allow_reverse: false         # drive a goal path backwards when that needs less turning
    publish_cmd_vel: false       # also publish the command as cmd_vel (geometry_msgs/Twist)
    cmd_vel_stamped: false       # cmd_vel as TwistStamped (Jazzy's diff_drive_controller)
    navigate_to_pose_action: navigate_to_pose  # nav2_msgs NavigateToPose server ('': none)
    follow_path_action: follow_path  # nav2_msgs FollowPath server, as controller_server's ('': none)
    estop_reaction: abort        # emergency stop: abort the goal ('emergency stop') or pause
                                 # it until ~/resume (never resumes by itself)
    estop_state_topic: motor_bridge/estop_state  # the bridge's latched stop state
    # Speed floors: 0 derives them from the board, board_min_counts under /** (3: the
    # firmware's default gains do not start a wheel at 1-2 counts per frame) per frame of
    # 1000 // pid_rate ms: 0.0143 m/s and 0.178 rad/s with 1320 counts/rev, 33 mm wheels
    # 0.16 m apart and pid_rate 30. An explicit value below that exits 2.
    min_linear_speed: 0.0        # [m/s] speed floor toward a goal not reached (0: derived)
    min_angular_speed: 0.0       # [rad/s] yaw-rate floor of turns in place (0: derived)
    wheel_lag: 0.15              # [s] wheels' lag behind a decelerating command (firmware PID)
    standstill_linear_speed: 0.005   # [m/s] odometry speed that counts as standing still
    standstill_angular_speed: 0.02   # [rad/s] odometry yaw rate that counts as standing still
    standstill_dwell: 0.3        # [s] SUCCEEDED after standing still this long in tolerance
