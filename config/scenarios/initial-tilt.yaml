# Recovery from a 0.1 rad forward lean (the paper starts from "0.0-1.0 rad"), no disturbance.
plant_sim:
  ros__parameters:
    initial_state:
      tilt_rad: 0.1
balancebot:
  ros__parameters:
    duration_s: 10.0
    description: "0.1 rad initial forward tilt, no disturbance"
