# Servo configuration of the sorting cell: three linear slider drives (CiA 402) on one CAN bus.
# Units: metres, seconds (length_unit: mm would switch the lengths to millimetres).
# Check every value against the drives' manuals and the cell's geometry (joint_limits) before
# the first enable.  Loaded by ppm_driver.servo.load_servo_config('servo').
interface: socketcan        # python-can interface: socketcan on the cell PC
channel: can0
bitrate: 1000000            # bit/s; set on the interface with `ip link set can0 type can bitrate`
cycle_time: 0.002           # s, SYNC period (500 Hz)
master_node_id: 127         # node ID of this driver's heartbeat (0x77F)
heartbeat_period: 0.1       # s, drives' heartbeat producer time (0x1017)
heartbeat_loss_periods: 2.5 # silent for this many periods => heartbeat lost (<= 3)
master_heartbeat_period: 0.1   # s, the driver's own heartbeat
drive_consumer_timeout: 0.35   # s, drives stop when the driver's heartbeat is missing (0x1016)
pdo_timeout: 0.1            # s without a TPDO while SYNC runs => fault (0 = off)
velocity_pdo: true          # TPDO2 with velocity actual value (adds 3 frames per cycle)
homing_required: true       # enable() refuses axes that are not homed
cycle_process: true         # SYNC + RPDOs from a process of their own (socketcan, ppm_ipc)
cycle_thread_priority: 50   # 1..99: SCHED_FIFO of the SYNC cycle (CAP_SYS_NICE; else normal)
master_thread_priority: 40  # 1..99: SCHED_FIFO of CAN receive, supervision, bringup's streamer
python_switch_interval: 0.0005  # s, sys.setswitchinterval of the processes running the master
eds: ppm_fake_drive.eds     # object dictionary with the standard CiA 402 objects used
# drive_preset: maxon_epos4   # the drives' velocity/acceleration units (config/drives/);
#                             # none: counts/s and counts/s^2 (velocity_unit and
#                             # acceleration_unit per axis win over a preset)
latched_emcy_codes: []      # EMCY codes that stop the cell even while the drive stays operational
timeouts:                   # s
  boot: 10.0                # NMT reset -> boot-up message
  sdo: 0.5                  # one SDO request
  state: 1.0                # one CiA 402 state change
  enable: 2.0               # switched on -> operation enabled, all axes
  homing: 60.0              # homing start -> homing attained
  master_listen: 0.25       # listen for another CANopen master before starting
axes:
  - name: y1                # slider of chain A (joint y1)
    node_id: 1
    counts_per_metre: 1000000     # encoder counts per metre of slider travel (1 um)
    direction: 1                  # +1: counts grow towards +y
    lower_limit: -1.45            # m, software limits (also written to 0x607D), 50 mm inside
    upper_limit: 1.45             # the +-1.5 m strokes of the sorting_cell geometry
    homing_offset: -0.160       # m, axis position once homed (0x607C): the joints of sorting_cell's home pose
    homing_method: 17             # CiA 402: negative limit switch
    homing_speed: 0.01            # m/s
    homing_acceleration: 0.1      # m/s^2
    max_velocity: 2.5             # m/s (0x607F): the ceiling of config/motion.yaml (2.0)
    max_acceleration: 6.0         # m/s^2 (0x60C5): the ceiling of config/motion.yaml (5.0)
    quick_stop_deceleration: 10.0 # m/s^2 (0x6085)
    following_error_limit: 0.005  # m (0x6065 and the driver's own check)
    following_error_timeout: 0.01 # s (0x6066)
  - name: y2                # slider of chain B (joint y2)
    node_id: 2
    counts_per_metre: 1000000
    direction: 1
    lower_limit: -1.45
    upper_limit: 1.45
    homing_offset: 0.670435
    homing_method: 17
    homing_speed: 0.01
    homing_acceleration: 0.1
    max_velocity: 2.5
    max_acceleration: 6.0
    quick_stop_deceleration: 10.0
    following_error_limit: 0.005
    following_error_timeout: 0.01
  - name: y3                # slider of loop II (joint y3)
    node_id: 3
    counts_per_metre: 1000000
    direction: 1
    lower_limit: -1.45
    upper_limit: 1.45
    homing_offset: -0.231862
    homing_method: 17
    homing_speed: 0.01
    homing_acceleration: 0.1
    max_velocity: 2.5
    max_acceleration: 6.0
    quick_stop_deceleration: 10.0
    following_error_limit: 0.005
    following_error_timeout: 0.01
