# The robot's estimated state [x, x_dot, theta, theta_dot] (SI units, REP-103).

# stamp: the time at which this state holds
std_msgs/Header header
# wheel-axle position along the ground, forward positive (m)
float64 position
# wheel-axle velocity, forward positive (m/s)
float64 velocity
# body tilt from upright, positive when leaning forward (REP-103 pitch) (rad)
float64 tilt
# tilt rate (rad/s)
float64 tilt_rate
