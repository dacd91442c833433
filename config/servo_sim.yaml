# Servo configuration for simulation: the fake drives (ppm-fake-drive / FakeDriveSet).
# interface: virtual is python-can's in-process bus (tests, `bringup --sim`); use
# `--interface socketcan --channel vcan0` (or edit here) to talk to a ppm-fake-drive process
# over a virtual SocketCAN interface.  Units: metres, seconds.
interface: virtual
channel: ppm_sim
bitrate: 1000000
cycle_time: 0.002
master_node_id: 127
heartbeat_period: 0.2     # generous: a loaded simulation machine stalls at times
heartbeat_loss_periods: 2.5
master_heartbeat_period: 0.1
drive_consumer_timeout: 1.0
pdo_timeout: 0.5
velocity_pdo: true
homing_required: false     # the fake drives start at known positions
cycle_thread_priority: 0
python_switch_interval: 0.0005  # s, sys.setswitchinterval that ppm-servo applies (0: Python's 5 ms)
eds: ppm_fake_drive.eds
latched_emcy_codes: []      # EMCY codes that stop the cell even while the drive stays operational
timeouts:
  boot: 2.0
  sdo: 0.5
  state: 1.0
  enable: 2.0
  homing: 10.0
  master_listen: 0.25       # listen for another CANopen master before starting
axes:
  - name: y1
    node_id: 1
    counts_per_metre: 1000000
    direction: 1
    lower_limit: -1.45
    upper_limit: 1.45
    homing_offset: 0.0
    homing_method: 35          # current position: instant in the fake
    max_velocity: 2.5
    max_acceleration: 6.0
    quick_stop_deceleration: 10.0
    following_error_limit: 0.02   # wider than the cell: the fakes share a loaded CPU
    following_error_timeout: 0.05
    velocity_unit: counts/s       # unit of 0x606C/0x607F/0x6099 (rpm, 0.1 counts/s, ...: see docs)
    acceleration_unit: counts/s^2 # unit of 0x609A/0x60C5/0x6085
  - name: y2
    node_id: 2
    counts_per_metre: 1000000
    direction: -1              # one reversed axis, so the sign handling is exercised
    lower_limit: -1.45
    upper_limit: 1.45
    homing_offset: 0.0
    homing_method: 35
    max_velocity: 2.5
    max_acceleration: 6.0
    quick_stop_deceleration: 10.0
    following_error_limit: 0.02   # wider than the cell: the fakes share a loaded CPU
    following_error_timeout: 0.05
    velocity_unit: counts/s
    acceleration_unit: counts/s^2
  - name: y3
    node_id: 3
    counts_per_metre: 1000000
    direction: 1
    lower_limit: -1.45
    upper_limit: 1.45
    homing_offset: 0.0
    homing_method: 35
    max_velocity: 2.5
    max_acceleration: 6.0
    quick_stop_deceleration: 10.0
    following_error_limit: 0.02   # wider than the cell: the fakes share a loaded CPU
    following_error_timeout: 0.05
    velocity_unit: counts/s
    acceleration_unit: counts/s^2
