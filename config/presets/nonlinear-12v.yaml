# Preset `nonlinear-12v`: gains tuned for the Table-1 nonlinear plant (eq. 1-2, consistent form)
# with a 12 V motor limit. The paper's Table 3 values do not fit this plant (its unstable pole
# is at +13.8 rad/s, not +9.5, and the voltage reaches the tilt 21x more weakly than in eq. 5),
# so every controller is retuned, and each closes an outer position loop: on this plant, once
# the tilt is held, ẋ neither grows nor decays, so x only comes back if fed back.
# Sign convention: nodes/plant_sim/src/conventions.rs.
# Both presets set the same keys, so that one replaces the other whole when files are stacked
# (the controller node loads this one as its built-in defaults).
plant_sim:
  ros__parameters:
    model: nonlinear
    voltage_saturation: true
    voltage_limit_v: 12.0
controller:
  ros__parameters:
    strategy: lqr
    control_period_s: 0.001       # 1 kHz
    run:                          # read by the controller node only
      design_model: nonlinear          # the linear model the LQR and SMC are designed on
    voltage_limit_v: 12.0
    pd:                           # pole placement, tilt loop and a slower position loop (see `tuning`)
      kp: 142.5                   # V/rad
      kd: 7.800                   # V·s/rad
      ki: 0.0
      position_loop:
        kp_rad_per_m: -0.2490
        kd_rad_s_per_m: -0.2664
    lqr:
      mode: weights
      q_diagonal: [1000.0, 0.0, 15.0, 1.0]
      r: 1.0
      discrete: false
      gain: [0.0, 0.0, 0.0, 0.0]  # unused in weights mode
    smc:                          # surface roots −25, −12, −2 (s³ + 39 s² + 374 s + 600)
      k1: 1.0
      k2: 39.0
      k3: 374.0
      k4: 600.0
      boundary_layer: 5.0
      reaching_rate_per_s: 0.0   # no proportional reaching term: the switching gain suffices
      switching_gain: 150.0       # V/s; |k1·B4|·K_D/δ = 147/s keeps the Euler step stable down to 200 Hz control
      integral_limit_rad_s: 1.0
      start_on_surface: true
      position_loop:
        kp_rad_per_m: -0.1
        kd_rad_s_per_m: -0.15
    flc:                          # PD-like symmetric rule table; Table 2 is the paper preset's
      rules: symmetric
      error_scale_per_rad: 3.0
      error_rate_scale_per_rad_s: 0.2
      output_scale_v: 19.6
      position_loop:
        kp_rad_per_m: -0.1
        kd_rad_s_per_m: -0.27
    mpc:                          # horizon 20 × 25 ms = 0.5 s, the LQR's weights, |V| ≤ 12 V
      horizon: 20
      prediction_step_s: 0.025
      q_diagonal: [1000.0, 0.0, 15.0, 1.0]
      r: 1.0
      solver_time_limit_s: 0.0         # none: simulations repeat bit for bit; set one on a robot
      solver_max_iterations: 50
# How each controller's values were chosen; `balancebot compare` prints this in its report.
balancebot:
  ros__parameters:
    tuning:
      pd: "pole placement on the linearisation at upright (balancebot model): the tilt loop's pair at ωn = 20 rad/s, ζ = 0.7 (1.45× the open-loop unstable pole, 13.8 rad/s), the position loop's pair 8× slower at ωn = 2.5 rad/s, ζ = 0.8; Ackermann's formula gives K = (−35.48, −37.96, 142.50, 7.800), split as kp = K3, kd = K4 and the position loop K1/kp, K2/kp"
      lqr: "continuous-time LQR (CARE) on the linearisation at upright with Q = diag(1000, 0, 15, 1), R = 1, chosen by hand so that x returns within 2 s of the paper impulse without saturating the 12 V limit"
      smc: "surface roots chosen by hand at −25, −12 and −2 rad/s (s³ + 39 s² + 374 s + 600), switching gain 150 V/s (the largest for which the 1 ms Euler step stays stable down to 200 Hz), boundary layer 5, position loop by hand"
      flc: "PD-like, odd-symmetric rule table; input and output scalings and the position loop chosen by hand for a well-damped response to the paper impulse"
      mpc: "the LQR's weights Q = diag(1000, 0, 15, 1), R = 1 with a 20-step, 25 ms horizon (0.5 s: what it takes to plan through a saturated recovery; 0.2 s did not) and the DARE's terminal cost (not tuned separately): the LQR law with the 12 V limit planned for instead of clipped"
