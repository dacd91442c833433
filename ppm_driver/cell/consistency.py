"""Checks that the geometry, the motion configuration and the servo configuration agree.

Each part is valid on its own (its loader checks it); these checks refuse a combination that
cannot work in one cell, before anything moves. They raise :class:`CellConfigError` with a
message that names the setting (as the nodes' parameters call it where one sets it).
"""

from ppm_driver import kinematics, motion, servo
from ppm_driver.cell.errors import CellConfigError

#: Relative tolerance of the comparison of the streaming rate with the SYNC rate.
RATE_TOLERANCE = 1e-6
#: Largest difference [m] between the homing offsets and the joints of their direct-inverse
#: round trip that still counts as the configured working mode.
ROUND_TRIP_TOLERANCE_M = 1e-6


def check_consistency(geometry: 'kinematics.Geometry', motion_config: 'motion.MotionConfig',
                      servo_config: 'servo.ServoConfig') -> None:
    """Refuse a configuration whose parts disagree (CellConfigError naming the setting).

    * the streaming rate must be the SYNC rate (cyclic synchronous position mode takes one
      setpoint per SYNC: at a lower rate the drives see a staircase and fall behind);
    * the trajectory limits must not exceed the drives' own;
    * the homing positions (each axis at its home offset) must be a configuration of the
      geometry's modes, clear of its singularities: where homing ends, motion starts;
    * every named pose and destination must lie within the drives' software limits (a goal to
      it would be rejected every time).
    """
    sync_rate = 1.0 / servo_config.cycle_time
    if abs(motion_config.control_rate - sync_rate) > RATE_TOLERANCE * sync_rate:
        raise CellConfigError(
            f"parameter 'rates.stream_hz': {motion_config.control_rate:g} Hz must equal the "
            f'drives\' SYNC rate {sync_rate:g} Hz (cycle_time in {servo_config.source})')
    limits = motion_config.joint_limits
    for index, axis in enumerate(servo_config.axes):
        for name, planned, allowed in (
                ('limits.max_velocity', limits.max_velocity[index], axis.max_velocity),
                ('limits.max_acceleration', limits.max_acceleration[index],
                 axis.max_acceleration)):
            if planned > allowed:
                raise CellConfigError(
                    f'parameter {name!r}: {planned} for {axis.name} exceeds the drive\'s '
                    f'{allowed} in {servo_config.source}')
    check_homing_positions(geometry, servo_config)
    check_named_poses_within_limits(geometry, servo_config)


def check_named_poses_within_limits(geometry: 'kinematics.Geometry',
                                    servo_config: 'servo.ServoConfig') -> None:
    """Refuse named poses whose joints [m] lie outside the drives' software limits."""
    for name, pose in geometry.named_poses.items():
        joints = kinematics.solve_inverse_checked(geometry, pose).as_array()
        for axis, joint in zip(servo_config.axes, joints):
            if not axis.lower_limit <= joint <= axis.upper_limit:
                raise CellConfigError(
                    f'named pose {name!r} of geometry {geometry.name!r} needs {axis.name} = '
                    f'{joint:.4f} m, outside the drive\'s software limits [{axis.lower_limit:g}, '
                    f'{axis.upper_limit:g}] m in {servo_config.source}')


def check_homing_positions(geometry: 'kinematics.Geometry',
                           servo_config: 'servo.ServoConfig') -> None:
    """Refuse homing offsets [m] that do not form a usable configuration (CellConfigError)."""
    axes = servo_config.axes
    offsets = [axis.homing_offset for axis in axes]
    listed = ', '.join(f'{axis.name}={axis.homing_offset:g} m' for axis in axes)
    where = f'the homing offsets {listed} in {servo_config.source}'
    try:
        joints = kinematics.Joints(*offsets)
        pose = kinematics.solve_forward(geometry, joints)
        back = kinematics.solve_inverse(geometry, pose)
        margins = kinematics.singularity_margins(geometry, joints, pose)
    except kinematics.KinematicsError as error:
        raise CellConfigError(f'{where} are no configuration of geometry {geometry.name!r}: '
                              f'{error}') from None
    if max(abs(a - b) for a, b in zip(back.as_array(), joints.as_array())) \
            > ROUND_TRIP_TOLERANCE_M:
        raise CellConfigError(f'{where} are not in the working mode {geometry.working_mode} '
                              f'of geometry {geometry.name!r}')
    report = kinematics.classify(margins, geometry.thresholds)
    if report.level == 'reject':
        raise CellConfigError(f'{where} are too close to a singularity of geometry '
                              f'{geometry.name!r}: {", ".join(report.violations)}')
