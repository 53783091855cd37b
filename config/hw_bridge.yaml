# hw_bridge: the node that talks to the robot's microcontroller (docs/protocol.md) and stands in
# for plant_sim. ROS 2 parameter file; every value here is the built-in default, SI units in the
# names. Use: hw_bridge --ros-args --params-file config/hw_bridge.yaml -p port:=/dev/ttyACM0
hw_bridge:
  ros__parameters:
    port: ""                       # serial device or symlink (mcu_emulator --link PATH); required
    baud: 921600                   # 1 kHz IMU + encoders need ~48 kB/s (protocol section 6)
    estimator: kalman              # kalman | complementary
    arm_on_start: false            # true: arm once (first time only) when calibrated, upright
                                   # and voltage commands are arriving
    status_period_s: 0.05          # hw_bridge/status, besides one message per fault
    heartbeat_period_s: 0.05       # HostHeartbeat; the MCU disarms after 0.5 s without host frames
    hil:
      forward_disturbance: false   # send /disturbance as the HIL-only ExternalInput frame
    telemetry:                     # imu and joint_states go out with a state, at most every period
      imu_rate_hz: 0.0             # /imu rate, Hz; 0 (or ≥ 1/run.control_period_s): every state
      joint_states_rate_hz: 0.0    # /joint_states rate, Hz, as imu_rate_hz (both 100: 5,000 syscalls/s fewer)
    run:                           # the keys a launcher gives plant_sim in realtime mode
      time_mode: realtime          # lockstep is refused: hardware runs on the wall clock
      control_period_s: 0.001      # state publication and motor-command refresh period
      duration_s: 0.0              # run length once connected (0 = until stopped)
      wait_for_disturbance: false  # accepted, ignored
      trajectory_csv: ""           # estimated t,x,x_dot,theta,theta_dot,voltage (empty: none)
      realtime_priority: 0         # SCHED_FIFO 1..99 for the node's threads (0: default scheduler)
      lock_memory: false           # mlockall: no page of the node is ever swapped out
    safety:
      arm_max_tilt_rad: 0.15       # an arm request is granted only this close to upright
      cutoff_tilt_rad: 0.6         # beyond: disarm (needs a new arm)
      command_timeout_s: 0.05      # no voltage_command for this long: 0 V (stays armed)
      link_timeout_s: 0.1          # no valid frame for this long: disarm, reconnect
      estimate_timeout_s: 0.05     # armed with a tilt estimate older than this: disarm
      voltage_limit_v: 12.0        # |V| sent to either wheel
      reconnect_initial_backoff_s: 0.1
      reconnect_max_backoff_s: 5.0  # each failed reopen doubles the wait up to this
      mcu_arm_grace_s: 0.2         # the MCU may report "disarmed" this long after an Arm
    estimation:
      imu:
        accel_range: g4            # g2 | g4 | g8 | g16 (must match the firmware's imu_config)
        gyro_range: dps1000        # dps250 | dps500 | dps1000 | dps2000
      kalman:
        gyro_noise_density_rad_s_sqrt_hz: 0.0003
        bias_random_walk_rad_s2_sqrt_hz: 0.0001
        accel_tilt_noise_rad: 0.05
        acceleration_gate_m_s2: 0.5
        initial_bias_std_rad_s: 0.002
        initial_tilt_std_rad: 0.005
        innovation_gate_sigma: 5.0
      complementary:
        time_constant_s: 0.5       # below 1/(2πτ) the accelerometer wins, above it the gyro
      odometry:
        encoder:
          counts_per_revolution: 1320.0   # of the wheel: 11 lines × 4 edges × 30:1
          wheel_radius_m: 0.06
        velocity_cutoff_hz: 10.0
      calibration:
        sample_count: 500          # still samples averaged for the gyro bias (0.5 s at 1 kHz)
        max_abs_rate_rad_s: 0.5
        max_rate_std_rad_s: 0.02
        max_accel_norm_error_m_s2: 1.0
      max_sample_gap_s: 0.05       # longer IMU gaps restart the filter from the accelerometer
