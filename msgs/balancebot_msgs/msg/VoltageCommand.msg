# Motor voltage commanded by the controller.

# stamp: the stamp of the StateEstimate this command answers
std_msgs/Header header
# motor voltage, positive drives forward (V)
float64 voltage
# true when the controller's output was clipped to the motor limit
bool saturated
