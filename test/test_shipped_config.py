"""The shipped configuration files agree with each other (motion limits, drives, geometry)."""

import numpy as np

from ppm_driver.kinematics import load_geometry, solve_inverse_checked
from ppm_driver.motion import load_motion_config
from ppm_driver.servo import load_servo_config

SERVO_CONFIGS = ('servo', 'servo_sim')


def test_the_motion_limits_stay_below_the_drive_ceiling():
    """One source of truth: config/motion.yaml's slider limits, 10 % or more under the drives'."""
    limits = load_motion_config('motion').joint_limits
    for name in SERVO_CONFIGS:
        for index, axis in enumerate(load_servo_config(name).axes):
            assert limits.max_velocity[index] <= 0.9 * axis.max_velocity
            assert limits.max_acceleration[index] <= 0.9 * axis.max_acceleration


def test_software_limits_lie_inside_the_strokes_around_every_shipped_pose():
    """+-1.45 m software limits inside the +-1.5 m strokes; every pose within +-1.40 m."""
    cell = load_geometry('sorting_cell')
    for name in SERVO_CONFIGS:
        for axis, (lower, upper) in zip(load_servo_config(name).axes, cell.joint_limits):
            assert (axis.lower_limit, axis.upper_limit) == (-1.45, 1.45)
            assert lower < axis.lower_limit and axis.upper_limit < upper
    for pose in cell.named_poses.values():
        assert np.all(np.abs(solve_inverse_checked(cell, pose).as_array()) <= 1.40)
