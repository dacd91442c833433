"""Parameters of trajectory_streamer: declared specs, and named poses re-taught by parameter.

The defaults of the limits, tolerances and goal bounds come from the motion config
(config/motion.yaml), the one place the cell's trajectory limits are set; the named poses from
the geometry file.
"""

from typing import Tuple

from ppm_driver import kinematics, motion
from ppm_driver.motion.config import MAX_CONTROL_RATE_HZ
from ppm_driver.nodes.params.spec import GEOMETRY, ParamSpec, STATE_RATE
from ppm_driver.nodes.errors import ParameterError

NODE_NAME = 'trajectory_streamer'

BASE_PARAMETERS = (
    GEOMETRY,
    STATE_RATE,
    ParamSpec('motion_config', 'motion',
              'Motion configuration: a shipped name (config/<name>.yaml) or a path; task '
              'limits, tolerances and singularity policy, and the defaults of the limits '
              'below.'),
    ParamSpec('rates.feedback_hz', 20.0, 'Rate [Hz] of move_to feedback.',
              value_range=(0.5, 200.0)),
    ParamSpec('preemption_lookahead', 0.12,
              'Time [s] ahead of the running plan at which a preempting goal takes over; it is '
              'planned meanwhile, so setpoints keep flowing (0: plan holding the cycle, which '
              'stalls the setpoints for the planning time).', value_range=(0.0, 1.0)),
)


#: Default streaming rate [Hz]: the SYNC rate of the shipped servo configurations (cycle_time
#: 2 ms in servo.yaml and servo_sim.yaml), which bringup requires the streamer to match.
DEFAULT_STREAM_HZ = 500.0


def motion_parameters(config: 'motion.MotionConfig') -> Tuple[ParamSpec, ...]:
    """Return the parameters whose defaults come from the motion config."""
    limits = config.joint_limits
    return (
        ParamSpec('rates.stream_hz', DEFAULT_STREAM_HZ,
                  'Rate [Hz] of the setpoints streamed to the drives (the drives\' SYNC rate).',
                  value_range=(10.0, MAX_CONTROL_RATE_HZ)),
        ParamSpec('limits.max_velocity', [float(v) for v in limits.max_velocity],
                  'Slider velocity limits y1, y2, y3 [m/s] (at most the drives\' own).',
                  value_range=(1e-6, 100.0), length=3),
        ParamSpec('limits.max_acceleration', [float(v) for v in limits.max_acceleration],
                  'Slider acceleration limits y1, y2, y3 [m/s^2].',
                  value_range=(1e-6, 1e4), length=3),
        ParamSpec('limits.max_jerk', [float(v) for v in limits.max_jerk],
                  'Slider jerk limits y1, y2, y3 [m/s^3].', value_range=(1e-6, 1e6),
                  length=3),
        ParamSpec('tolerances.path', [float(v) for v in config.tolerances.path],
                  'Path tolerance per slider [m]: largest |actual - commanded| in motion before '
                  'a jerk-limited stop (0: not checked).', value_range=(0.0, 1.0), length=3),
        ParamSpec('tolerances.goal', [float(v) for v in config.tolerances.goal],
                  'Goal tolerance per slider [m]: a goal succeeds only with every slider this '
                  'close to its target.', value_range=(1e-6, 1.0), length=3),
        ParamSpec('tolerances.goal_time', float(config.tolerances.goal_time),
                  'Time [s] after the trajectory end to meet the goal tolerance (0: no limit).',
                  value_range=(0.0, 60.0)),
        ParamSpec('speed_scaling', float(config.speed_scaling),
                  'Default velocity scaling [1] of goals that give 0, in (0, 1] and at least '
                  'goals.min_velocity_scaling (time scaling: v*s, a*s^2, j*s^3).',
                  value_range=(1e-3, 1.0)),
        ParamSpec('goals.min_velocity_scaling', float(config.min_speed_scaling),
                  'Smallest velocity_scaling [1] a move_to goal may ask for (a slower goal '
                  'plans long): refused in the goal callback.', value_range=(1e-3, 1.0)),
        ParamSpec('goals.max_duration', float(config.max_plan_duration),
                  'Longest plan [s] a goal or joint_trajectory may need; a longer one is '
                  'refused before it is sampled.', value_range=(1.0, 3600.0)),
    )


def named_pose_parameters(geometry: 'kinematics.Geometry') -> Tuple[ParamSpec, ...]:
    """Return one ``named_poses.<name>`` parameter per named pose of the geometry."""
    return tuple(
        ParamSpec(f'named_poses.{name}', [float(pose.y), float(pose.z), float(pose.beta)],
                  f'Named pose {name!r}: y [m], z [m], beta [rad]; default from the geometry '
                  'file.', length=3)
        for name, pose in geometry.named_poses.items())


def with_named_poses(geometry: 'kinematics.Geometry', values: dict) -> 'kinematics.Geometry':
    """Return the geometry with the ``named_poses.*`` parameters (validated by the geometry)."""
    poses = {name: kinematics.Pose(*values[f'named_poses.{name}'])
             for name in geometry.named_poses}
    if poses == dict(geometry.named_poses):
        return geometry
    try:
        return kinematics.with_named_poses(geometry, poses)
    except kinematics.GeometryError as error:
        raise ParameterError(f'parameter {error}') from error
