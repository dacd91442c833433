# State of one CiA 402 slider drive.

string name           # axis name from the servo configuration
uint8 node_id         # CANopen node id (1..127)
string state          # CiA 402 state, e.g. 'OPERATION ENABLED', 'FAULT'
bool fault            # true when the drive is faulted
string fault_message  # description of the last fault (decoded EMCY code); empty when none
bool heartbeat_ok     # false when the drive's heartbeat has been lost
float64 position      # [m] actual slider position
float64 velocity      # [m/s] actual slider velocity
