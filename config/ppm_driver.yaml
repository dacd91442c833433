# ROS 2 parameters of the ppm_driver nodes. SI units: m, rad, s; rates in Hz.
#
# One section for every node (`/**`): each node declares only its own parameters and ignores
# the others; `bringup` refuses a name that no node declares (a typo). bringup's flags
# (--geometry, --sim) override these values, and `-p name:=value` after --ros-args overrides
# both. Run a single node with this file:
#   ros2 run ppm_driver kinematics --ros-args -r __ns:=/ppm --params-file config/ppm_driver.yaml
/**:
  ros__parameters:
    # Mechanism (kinematics, state_publisher, trajectory_streamer, servo_interface in sim):
    # a shipped name (config/geometry/<name>.yaml) or a path.
    geometry: sorting_cell

    # Drives (servo_interface). The servo configuration (config/servo.yaml: bus, scaling,
    # software limits, homing, timeouts, supervision) is the one source of the drives'
    # settings; servo_config names another file, bus.* and drives.* below override it:
    # servo_config: servo      # default; with sim.enabled: servo_sim
    # bus: {interface: socketcan, channel: can0, bitrate: 1000000}
    drives:
      node_ids: [1, 2, 3]      # CANopen node IDs of the drives of y1, y2, y3
    autostart: false           # true: configure and enable the drives at start

    rates:
      state_hz: 50.0           # joint_states, platform_pose, platform_state (+ drive snapshots)
      markers_hz: 10.0         # markers (RViz)
      diagnostics_hz: 2.0      # /diagnostics
      feedback_hz: 20.0        # move_to feedback
      stream_hz: 500.0         # setpoints to the drives: the SYNC rate (servo cycle_time)

    speed_scaling: 1.0         # default velocity scaling of move_to goals that give 0
    tolerances:                # joint_trajectory_controller's meaning, per slider
      path: [0.01, 0.01, 0.01]         # m, |actual - commanded| in motion (0: off): 2 x the drives' window
      goal: [0.0005, 0.0005, 0.0005]   # m, |actual - goal| at the end (0: off)
      goal_time: 0.1                   # s after the trajectory end to meet `goal`

    frame_id: ppm_base         # frame of platform_pose, platform_state and markers

    # Named poses come from the geometry file (pick, chute_left, chute_right, home). A cell
    # can re-teach one here, [y, z, beta] in m, m, rad; it is checked like the geometry file's:
    # named_poses:
    #   pick: [0.0, 0.6, 0.0]
