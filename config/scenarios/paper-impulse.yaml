# The paper's impulse interruption ("an amplitude of 1 cm for 0.2 s", Fig. 10), as this project
# reads it: a forward push on the body for 0.2 s, of the force that would move the robot's
# translational mass α = 2·Mw + 2·Iw/r² + Mp = 2.1 kg by 1 cm in 0.2 s if nothing resisted,
# F = 2·d·α/T² = 2·0.01·2.1/0.2² = 1.05 N. Why a push and not a position pulse: see the
# disturbance crate's documentation (nodes/disturbance/src/lib.rs).
disturbance:
  ros__parameters:
    profile: pulse
    injection: body-force
    amplitude: 1.05        # N
    start_s: 1.0
    duration_s: 0.2
plant_sim:
  ros__parameters:
    initial_state:
      tilt_rad: 0.0
balancebot:
  ros__parameters:
    duration_s: 10.0
    description: "paper impulse: 1.05 N forward push on the body for 0.2 s at t = 1 s, upright start"
