# No disturbance, upright start: the controller should hold still.
balancebot:
  ros__parameters:
    duration_s: 10.0
    description: "upright start, no disturbance"
