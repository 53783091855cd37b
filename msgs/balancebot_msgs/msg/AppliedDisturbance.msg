# A disturbance as the plant applied it, for logging and replay.

std_msgs/Header header
# name of the disturbance profile (e.g. paper-impulse)
string profile
# injection point: body-force | pitch-torque | voltage | position-offset
string injection
# the profile's value at this instant, in the unit of the injection point
float64 value
# horizontal force on the body, forward positive (N)
float64 body_force
# torque about the wheel axle, positive tilts forward (N*m)
float64 pitch_torque
# voltage added to the motor command (V)
float64 voltage
# step added to the measured position (m)
float64 position_offset
