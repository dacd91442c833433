# The three slider drives at one instant, as servo_interface publishes them on
# `servo/drive_states` (for nodes running in other processes; bringup shares them in-process).

std_msgs/Header header   # time of the snapshot
DriveState[] drives      # one entry per slider drive, in axis order (y1, y2, y3)
bool bus_ok              # false when the CAN bus is missing, bus-off or not open
bool enabled             # true when every drive is enabled for motion (operation enabled)
string[] faults          # latched faults since the last reset_fault, oldest first
