# The robot of the paper (Table 1) and the plant_sim node's defaults.
# ROS 2 parameter file: `ros2 run balancebot plant_sim --ros-args --params-file config/robot.yaml`.
# SI units throughout; the unit is in each name. Sign convention: plant_sim/src/conventions.rs.
plant_sim:
  ros__parameters:
    model: nonlinear              # nonlinear (eq. 1-2, consistent form) | paper-linear (eq. 5 as published)
    integration_step_s: 0.001     # fixed RK4 step, (0, 0.01]
    voltage_saturation: false     # clip the motor voltage at ±voltage_limit_v
    voltage_limit_v: 12.0
    viscous_friction_n_s_per_m: 0.0
    initial_state:
      position_m: 0.0
      velocity_m_s: 0.0
      tilt_rad: 0.0               # positive = leaning forward
      tilt_rate_rad_s: 0.0
    robot:                        # Table 1
      motor_torque_constant_n_m_per_a: 0.3674   # Km
      back_emf_constant_v_s_per_rad: 0.7661     # Ke
      pendulum_mass_kg: 1.5                     # Mp
      wheel_mass_kg: 0.2                        # Mw (each wheel)
      armature_resistance_ohm: 14.0             # Ra
      wheel_radius_m: 0.06                      # r
      pendulum_length_m: 0.05                   # L, axle to the body's centre of mass
      gravity_m_s2: 9.81                        # g
      wheel_inertia_kg_m2: 0.00036              # Iw (each wheel)
      pendulum_inertia_kg_m2: 0.003278          # Ip, about the body's centre of mass
