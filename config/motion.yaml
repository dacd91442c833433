# Motion limits and streaming settings of ppm_driver.motion (SI units: m, rad, s).
# Load with ppm_driver.motion.load_motion_config('motion') or pass a path.
# `length_unit: mm` would scale every length below by 1e-3 (angles stay in radians).
length_unit: m

# Rate of the cyclic position setpoints handed to the drives [Hz]. 250 Hz = 4 ms cycle;
# 500 Hz and more work if the drives' SYNC period matches.
control_rate: 250.0

# Trajectory limits of the sliders y1, y2, y3: the ONE place the cell's limits are set (the
# trajectory_streamer's limits.* parameters default to these; bringup refuses values above
# the drives' max_velocity / max_acceleration in config/servo.yaml, 2.5 m/s and 6 m/s^2,
# which leaves 20 % for the drives' own tracking). Belt-driven linear axes reach 3-5 m/s and
# 20-50 m/s^2, but the platform carries loose parcels: y1 moves with the platform (y = y1 +
# l3), and a cardboard box on the flat platform (friction about 0.5) slides above about
# 5 m/s^2; 50 m/s^3 builds that up in 0.1 s. Position limits: the geometry's strokes and the
# drives' software limits.
joint_limits:
  max_velocity: [2.0, 2.0, 2.0]          # m/s
  max_acceleration: [5.0, 5.0, 5.0]      # m/s^2
  max_jerk: [50.0, 50.0, 50.0]           # m/s^3

# Platform limits for Cartesian motion: y [m], z [m], beta [rad]. Joint limits are still
# enforced in Cartesian motion: the planner slows a segment down (time scaling) until the
# sliders, through the Jacobian, stay within joint_limits. y as slider 1; a 45 deg tilt
# from rest to rest in about 0.45 s.
task_limits:
  max_velocity: [2.0, 1.0, 3.0]          # m/s, m/s, rad/s
  max_acceleration: [5.0, 5.0, 20.0]     # m/s^2, m/s^2, rad/s^2
  max_jerk: [50.0, 50.0, 200.0]          # m/s^3, m/s^3, rad/s^3

# Default speed scaling in (0, 1]: time scaling (v * s, a * s^2, j * s^3). Goals that give
# none (ROS: velocity_scaling 0) always get this one.
speed_scaling: 1.0

# What a goal may ask: the smallest speed scaling, and the longest plan [s]. A plan is
# sampled once per control cycle before it moves; these bound its planning time (sampling
# memory is bounded anyway: the guards check 2048 cycles at a time).
min_speed_scaling: 0.05
max_plan_duration: 60.0                  # s

# joint_trajectory_controller semantics, per slider [m]; 0 disables a check.
tolerances:
  # |actual - commanded| during motion: a backstop at twice the drives' following-error
  # window (servo.yaml, 5 mm), which is the primary guard; a CSP drive tracks about one
  # SYNC behind its target (4 mm at 2 m/s), so 5 mm here tripped full-speed moves.
  path: [0.01, 0.01, 0.01]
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
