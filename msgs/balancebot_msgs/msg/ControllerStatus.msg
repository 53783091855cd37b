# What the controller is doing, once per control step.

std_msgs/Header header
# active strategy: pd | lqr | smc | flc
string strategy
# false while a safety cutoff holds the output at zero
bool active
# why the cutoff holds (empty when active)
string cutoff_reason
# true when the output was clipped to the motor limit
bool saturated
# commanded voltage (V)
float64 voltage
# sliding-surface value s (NaN unless the strategy is smc)
float64 sliding_surface
# fuzzy rule activations in rule order (empty unless the strategy is flc)
float64[] fuzzy_activations
# tilt reference from the outer position loop (rad)
float64 tilt_reference
# measured period between the last two control steps (s)
float64 loop_period
# time spent computing the last command (s)
float64 compute_time
# inputs rejected so far (non-finite or out-of-order states)
uint32 rejected_inputs
# why the last input was rejected (empty if none was)
string last_rejection
# what else the active controller reports, as parallel arrays of names and values (e.g. the
# MPC's mpc_solves, mpc_fallbacks, mpc_last_solve_s); empty for the paper's four
string[] diagnostic_names
float64[] diagnostic_values
