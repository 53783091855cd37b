# The default uncertainty of `balancebot montecarlo` (and of `balancebot robustness`): how far a
# real robot built to Table 1 may be from it, what its sensor and loop add, and how its pushes vary.
# Each key is a parameter-file key (NODE.KEY, as `--param` takes it); each value the distribution its
# value is drawn from, once per run (sample), the same for every controller:
#   uniform: min..max        normal: mean, std (truncated to min..max when given)        integer: min..max
#   choice: one of values
#   relative: true           the numbers are fractions of the nominal value (the preset's / scenario's)
# Run i draws from PCG64 seeded by (--seed, i), key by key in this file's order.

# The robot (Table 1), ±10–20 %
plant_sim.robot.pendulum_mass_kg: {distribution: uniform, min: 0.85, max: 1.15, relative: true}      # Mp ±15 %
plant_sim.robot.wheel_mass_kg: {distribution: uniform, min: 0.9, max: 1.1, relative: true}           # Mw ±10 %
plant_sim.robot.pendulum_length_m: {distribution: normal, mean: 1.0, std: 0.1, min: 0.8, max: 1.2, relative: true}  # L, the CoM height, σ 10 %, within ±20 %
plant_sim.robot.pendulum_inertia_kg_m2: {distribution: uniform, min: 0.8, max: 1.2, relative: true}  # Ip ±20 %
plant_sim.robot.wheel_radius_m: {distribution: uniform, min: 0.9, max: 1.1, relative: true}          # r ±10 %
plant_sim.robot.motor_torque_constant_n_m_per_a: {distribution: uniform, min: 0.85, max: 1.15, relative: true}  # Km ±15 %
plant_sim.robot.back_emf_constant_v_s_per_rad: {distribution: uniform, min: 0.85, max: 1.15, relative: true}    # Ke ±15 %
plant_sim.robot.armature_resistance_ohm: {distribution: uniform, min: 0.8, max: 1.2, relative: true} # Ra ±20 % (winding temperature)
plant_sim.viscous_friction_n_s_per_m: {distribution: uniform, min: 0.0, max: 0.5}                    # b, N·s/m (none in Table 1)
controller.voltage_limit_v: {distribution: uniform, min: 0.85, max: 1.0, relative: true}             # what the driver delivers (a sagging battery), as the controller clips it: 10.2–12 V

# The IMU and the loop
lab.sensor.tilt_bias_rad: {distribution: normal, mean: 0.0, std: 0.003, min: -0.01, max: 0.01}      # mounting / accelerometer offset, σ 0.17°
lab.sensor.tilt_rate_bias_rad_s: {distribution: normal, mean: 0.0, std: 0.005, min: -0.02, max: 0.02}  # gyro bias left after calibration
lab.sensor.tilt_noise_std_rad: {distribution: uniform, min: 0.0, max: 0.0005}                       # white noise of the tilt estimate, per sample
lab.sensor.tilt_rate_noise_std_rad_s: {distribution: uniform, min: 0.0, max: 0.005}                 # white gyro noise, per sample
plant_sim.input_delay_s: {distribution: choice, values: [0.0, 0.001, 0.002]}               # 0–2 control periods (1 kHz) from measurement to motor

# The push (the paper's impulse: 1.05 N for 0.2 s at t = 1 s)
disturbance.amplitude: {distribution: uniform, min: 0.5, max: 2.0, relative: true}                  # 0.53–2.1 N
disturbance.duration_s: {distribution: uniform, min: 0.75, max: 1.25, relative: true}               # 0.15–0.25 s
disturbance.start_s: {distribution: uniform, min: 0.5, max: 2.0}                                    # when, s
