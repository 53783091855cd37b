# What the hardware bridge (hw_bridge) is doing: arming, link, faults, counters.
# Published at a fixed rate and at once when a fault is raised.

std_msgs/Header header
# true while the bridge drives the motors (armed and not cut off)
bool armed
# serial link: up | connecting | down
string link
# estimator: calibrating | kalman | complementary
string estimator
# fault bits raised since the previous status message:
# 1 link timeout, 2 link closed, 4 command timeout, 8 tilt cutoff, 16 voltage limited,
# 32 estimate stale, 64 bad frame, 128 MCU fault, 256 MCU disarmed itself, 512 arm refused,
# 1024 non-finite command
uint32 faults
# the most recent fault, as logged (empty before the first)
string last_fault
# active fault bits of the MCU's last heartbeat (docs/protocol.md, section 7)
uint32 mcu_faults
# frames received and dropped as bad, since start
uint64 bad_frames
# valid frames received since start
uint64 frames_ok
# age of the newest voltage command (s; NaN before the first)
float64 command_age
# voltage sent to the motors now, mean of both wheels (V)
float64 voltage
# reconnect attempts since start
uint32 reconnects
