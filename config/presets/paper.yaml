# Preset `paper`: the paper's Table 3 gains on the paper's own linear model (eq. 5), as published.
# No voltage limit: the paper gives none. Gains are in balancebot's sign convention
# (nodes/plant_sim/src/conventions.rs), which maps eq. 5's coordinates as x = x5, θ = −θ5, V = −V5.
plant_sim:
  ros__parameters:
    model: paper-linear
    voltage_saturation: false
    voltage_limit_v: 12.0         # unused while voltage_saturation is false
controller:
  ros__parameters:
    strategy: lqr
    control_period_s: 0.001       # 1 kHz
    run:                          # read by the controller node only
      design_model: paper-linear       # the linear model the LQR and SMC are designed on
    voltage_limit_v: 0.0          # 0 = no limit
    pd:                           # Table 3, eq. 7 without the integral: V = kp·e + kd·ė, e = −θ
      kp: 2.80                    # V/rad
      kd: 0.027                   # V·s/rad
      ki: 0.0
      position_loop:              # off: the paper's PD regulates the tilt alone
        kp_rad_per_m: 0.0
        kd_rad_s_per_m: 0.0
    lqr:
      # Table 3's row K1..K4 = (0.10, 0.38, 15.00, 1.00). The paper labels it K, the symbol of
      # the gain in eq. 9, so this preset uses it as the gain: V5 = −K·x5 in eq. 5's coordinates
      # is V = −K'·x here with K' = (−0.10, −0.38, 15.0, 1.00). `mode: weights` reads the same
      # row as Q = diag(0.10, 0.38, 15, 1), R = 1 instead (`balancebot model` prints both).
      mode: gain
      gain: [-0.10, -0.38, 15.0, 1.00]
      q_diagonal: [0.10, 0.38, 15.0, 1.00]
      r: 1.0
      discrete: false
    smc:                          # Table 3; eq. 26 surface, eq. 28-29 law (see controller/src/smc.rs)
      k1: 3.20
      k2: 220.0
      k3: 20.00
      k4: 1.20
      boundary_layer: 0.02        # δ
      # Not in Table 3 (see controller/src/smc.rs): with δ = 0.02 the 1 ms loop is stable only
      # for |k1·B4|·K_D/δ + k < 1000/s, so K_D stays tiny and a proportional reaching term k
      # brings a disturbed S back to the surface.
      switching_gain: 0.03        # K_D, V/s
      reaching_rate_per_s: 100.0  # k
      integral_limit_rad_s: 1.0
      start_on_surface: true
      position_loop:              # off, as in the paper
        kp_rad_per_m: 0.0
        kd_rad_s_per_m: 0.0
    flc:                          # Table 2 rules; sets and scales are not in the paper (see controller/src/flc.rs)
      rules: table2
      error_scale_per_rad: 5.0
      error_rate_scale_per_rad_s: 0.5
      output_scale_v: 12.0
      position_loop:              # off, as in the paper
        kp_rad_per_m: 0.0
        kd_rad_s_per_m: 0.0
    mpc:                          # not in the paper; Table 3's LQR row as weights. No limit here, so it is the discrete LQR
      horizon: 20
      prediction_step_s: 0.025
      q_diagonal: [0.10, 0.38, 15.0, 1.00]
      r: 1.0
      solver_time_limit_s: 0.0         # none: simulations repeat bit for bit; set one on a robot
      solver_max_iterations: 50
# How each controller's values were chosen; `balancebot compare` prints this in its report.
balancebot:
  ros__parameters:
    tuning:
      pd: "Table 3 as printed (Kp = 2.80, Kd = 0.027; the paper says it placed poles for a quarter-decay response); tilt only, no position loop"
      lqr: "Table 3's row K1..K4 used as the state-feedback gain, mapped into balancebot's sign convention"
      smc: "Table 3's surface (K1..K4, δ); the switching gain and reaching term, which the paper does not give, chosen for a stable 1 ms loop"
      flc: "Table 2's rule table; membership functions and scalings, which the paper does not give, chosen by hand"
      mpc: "not in the paper: Table 3's LQR row read as weights, 20 steps of 25 ms; with no voltage limit it is the discrete LQR for those weights"
