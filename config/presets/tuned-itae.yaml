# Preset `tuned-itae`: produced by
#   balancebot tune --controller all --cost itae --scenario paper-impulse --seed 1 --preset-out config/presets/tuned-itae.yaml
# (the same command writes this same file). How each controller was tuned is in
# `balancebot.tuning`, which `balancebot compare` prints; the rest is preset `nonlinear-12v`.
plant_sim:
  ros__parameters:
    model: nonlinear
    voltage_limit_v: 12.0
    voltage_saturation: true
controller:
  ros__parameters:
    control_period_s: 0.001
    flc:
      error_rate_scale_per_rad_s: 0.5584492722104631
      error_scale_per_rad: 8.96544685012104
      output_scale_v: 179.60283432276003
      position_loop:
        kd_rad_s_per_m: -1.082463785430562
        kp_rad_per_m: -9.978432847081086
      rules: symmetric
    lqr:
      discrete: false
      gain:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      mode: weights
      q_diagonal:
      - 76748925.58189239
      - 0.0001469185817640955
      - 0.02526934045577534
      - 0.07251524713322313
      r: 1.0
    mpc:
      horizon: 20
      prediction_step_s: 0.025
      q_diagonal:
      - 1910281.2662441412
      - 0.0002647749659304644
      - 12934.376033537028
      - 0.0006029661946020321
      r: 1.0
      solver_max_iterations: 50
      solver_time_limit_s: 0.0
    pd:
      kd: 142.60886622742953
      ki: 0.0
      kp: 1999.9863697091037
      position_loop:
        kd_rad_s_per_m: -1.2569405833459797
        kp_rad_per_m: -9.273128891902765
    run:
      design_model: nonlinear
    smc:
      boundary_layer: 4.579160596082678
      integral_limit_rad_s: 1.0
      k1: 1.0
      k2: 231.44665177255348
      k3: 6958.046314598278
      k4: 52938.36435982896
      position_loop:
        kd_rad_s_per_m: -0.4899988468978406
        kp_rad_per_m: -8.51923886914891
      reaching_rate_per_s: 0.0
      start_on_surface: true
      switching_gain: 884.3247242984733
    strategy: lqr
    voltage_limit_v: 12.0
balancebot:
  ros__parameters:
    tuning:
      flc: 'tuned by `balancebot tune` (CMA-ES, seed 1, 2,000 evaluations): cost `itae` = 1·theta.itae + 1·x.itae over `paper-impulse`, from preset `nonlinear-12v` (cost 0.021292 → 0.000616); constraints: never falls; |V| never reaches the limit; closed loop stable on the linearisation; delay margin ≥ 10 ms (at the optimum the delay margin is 10.01 ms, the constraint is active); tuned error_scale_per_rad, error_rate_scale_per_rad_s, output_scale_v, position_loop.kp_rad_per_m, position_loop.kd_rad_s_per_m; fixed the fuzzy sets, the rule table, inference, table_size'
      lqr: 'tuned by `balancebot tune` (CMA-ES, seed 1, 2,000 evaluations): cost `itae` = 1·theta.itae + 1·x.itae over `paper-impulse`, from preset `nonlinear-12v` (cost 0.002489 → 0.000794); constraints: never falls; |V| never reaches the limit; closed loop stable on the linearisation; delay margin ≥ 10 ms (at the optimum the delay margin is 11.25 ms); tuned q_diagonal[0], q_diagonal[1], q_diagonal[2], q_diagonal[3]; fixed r (the gain depends on Q/R only), mode, discrete'
      mpc: 'tuned by `balancebot tune` (CMA-ES, seed 1, 2,000 evaluations): cost `itae` = 1·theta.itae + 1·x.itae over `paper-impulse`, from preset `nonlinear-12v` (cost 0.002312 → 0.001294); constraints: never falls; |V| never reaches the limit; closed loop stable on the linearisation; delay margin ≥ 10 ms (at the optimum the delay margin is 24.62 ms); tuned q_diagonal[0], q_diagonal[1], q_diagonal[2], q_diagonal[3]; fixed r (the gain depends on Q/R only), horizon, prediction_step_s, solver settings'
      pd: 'tuned by `balancebot tune` (CMA-ES, seed 1, 2,000 evaluations): cost `itae` = 1·theta.itae + 1·x.itae over `paper-impulse`, from preset `nonlinear-12v` (cost 0.005024 → 0.000605); constraints: never falls; |V| never reaches the limit; closed loop stable on the linearisation; delay margin ≥ 10 ms (at the optimum the delay margin is 10.00 ms, the constraint is active); tuned kp, kd, position_loop.kp_rad_per_m, position_loop.kd_rad_s_per_m; fixed ki'
      smc: 'tuned by `balancebot tune` (CMA-ES, seed 1, 1,998 evaluations): cost `itae` = 1·theta.itae + 1·x.itae over `paper-impulse`, from preset `nonlinear-12v` (cost 0.063632 → 0.000553); constraints: never falls; |V| never reaches the limit; closed loop stable on the linearisation; delay margin ≥ 10 ms (at the optimum the delay margin is 10.13 ms, the constraint is active); tuned surface root p1 (rad/s), surface root p2 (rad/s), surface root p3 (rad/s), boundary_layer, switching_gain (fraction of the Euler-stable maximum), position_loop.kp_rad_per_m, position_loop.kd_rad_s_per_m; fixed k1 (it only scales S), reaching_rate_per_s, integral_limit_rad_s, start_on_surface'
