# Motion limits and streaming settings of ppm_driver.motion (SI units: m, rad, s).
# Load with ppm_driver.motion.load_motion_config('motion') or pass a path.
# `length_unit: mm` would scale every length below by 1e-3 (angles stay in radians).
length_unit: m

# Rate of the cyclic position setpoints handed to the drives [Hz]. 250 Hz = 4 ms cycle;
# 500 Hz and more work if the drives' SYNC period matches.
control_rate: 250.0

# Per-slider drive limits for y1, y2, y3 (assumed: belt-driven linear axes of a parcel
# sorter, about 2 m/s, 2 g, 400 m/s^3). Position limits come from the geometry file.
joint_limits:
  max_velocity: [2.0, 2.0, 2.0]          # m/s
  max_acceleration: [20.0, 20.0, 20.0]   # m/s^2
  max_jerk: [400.0, 400.0, 400.0]        # m/s^3

# Platform limits for Cartesian motion: y [m], z [m], beta [rad]. Joint limits are still
# enforced in Cartesian motion: the planner slows a segment down (time scaling) until the
# sliders, through the Jacobian, stay within joint_limits.
task_limits:
  max_velocity: [2.0, 2.0, 6.0]          # m/s, m/s, rad/s
  max_acceleration: [20.0, 20.0, 60.0]   # m/s^2, m/s^2, rad/s^2
  max_jerk: [400.0, 400.0, 1200.0]       # m/s^3, m/s^3, rad/s^3

# Default speed scaling in (0, 1]: time scaling (v * s, a * s^2, j * s^3).
speed_scaling: 1.0

# joint_trajectory_controller semantics, per slider [m]; 0 disables a check.
tolerances:
  path: [0.005, 0.005, 0.005]            # |actual - commanded| during motion
  goal: [0.0005, 0.0005, 0.0005]         # |actual - goal| at the end
  goal_time: 0.1                         # s after the trajectory end to meet `goal`; 0 = no limit
  feedback_delay_cycles: 1               # measured position = setpoint of this many cycles ago

# Use of the geometry's singularity_thresholds (warn, reject):
#   margin < reject          -> the plan is rejected (always);
#   reject <= margin < warn  -> the segment is slowed down so that no joint (Cartesian motion)
#                               and no platform coordinate (joint motion) exceeds its velocity
#                               limit, or rejected if slow_down_in_warn_band is false.
singularity:
  slow_down_in_warn_band: true
  slowdown_safety: 0.98                  # extra factor on the computed slowdown

guards:
  # Forward kinematics must stay continuous in joint motion: a platform step between two
  # samples faster than this factor times task_limits.max_velocity counts as a jump.
  max_platform_speed_factor: 10.0
