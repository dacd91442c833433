# State of one CiA 402 slider drive.

string name           # axis name from the servo configuration
uint8 node_id         # CANopen node id (1..127)
string state          # CiA 402 state, e.g. 'OPERATION ENABLED', 'FAULT'
bool fault            # true when the drive is faulted
string fault_cause    # why it is stopped by a latched fault: drive_fault, following_error,
                      # heartbeat_lost, bus_off, ... ('stopped': healthy, stopped by another
                      # drive's fault); empty when nothing is latched
string warning        # an active emergency that is no fault (e.g. CAN error passive); or empty
string fault_message  # description of the last fault (decoded EMCY code); empty when none
bool heartbeat_ok     # false when the drive's heartbeat has been lost
float64 position      # [m] actual slider position
float64 velocity      # [m/s] actual slider velocity
