"""Shared helpers of the motion tests (geometries, configs, checks on executed setpoints)."""

import dataclasses

import numpy as np

from ppm_driver.kinematics import (
    AssemblyMode, classify, identify_modes, Joints, load_geometry, Pose, singularity_margins,
    solve_forward, solve_inverse)
from ppm_driver.motion.config import load_motion_config

LIMIT_SLACK = 1e-6  # relative; the planner's own LIMIT_TOLERANCE


def config(rate: float = 250.0):
    """Return the shipped motion config at ``rate`` Hz."""
    return load_motion_config('motion').with_control_rate(rate)


def joints_of(geometry, name: str) -> np.ndarray:
    """Return the joints of a named pose."""
    return solve_inverse(geometry, geometry.named_poses[name]).as_array()


def lower_loop_geometry():
    """paper_example with loop II in its lower branch (C3 below B3, assembly mode n = -1).

    In the shipped modes (n = +1) the E-F-C3 angle theta stays above 0.2 rad over the whole
    workspace (Section 6's design rule); in this branch the platform can tilt through
    theta = 0, the parallel singularity f33 = 0, which the guards must refuse.
    """
    base = load_geometry('paper_example')
    y, z = -0.08459, 0.42872
    poses = {'home': Pose(y, z, -0.45), 'pick': Pose(y, z, -0.45),
             'chute_left': Pose(y, z, -0.40), 'chute_right': Pose(y, z, -0.48)}
    return dataclasses.replace(base, assembly_mode=AssemblyMode(1, -1, -1), named_poses=poses,
                               name='paper_example_lower_loop')


def rates(history, dt):
    """Return the first, second and third differences of setpoints over dt (N-k, 3)."""
    history = np.asarray(history, dtype=float)
    velocity = np.diff(history, axis=0) / dt
    acceleration = np.diff(velocity, axis=0) / dt
    jerk = np.diff(acceleration, axis=0) / dt
    return velocity, acceleration, jerk


def assert_within_joint_limits(history, motion_config, jerk_slack=LIMIT_SLACK):
    """Assert that the setpoints never exceed the drive's velocity, acceleration and jerk."""
    limits = motion_config.joint_limits
    velocity, acceleration, jerk = rates(history, motion_config.cycle_time)
    for name, values, limit, slack in (
            ('velocity', velocity, limits.max_velocity, LIMIT_SLACK),
            ('acceleration', acceleration, limits.max_acceleration, LIMIT_SLACK),
            ('jerk', jerk, limits.max_jerk, jerk_slack)):
        ratio = np.max(np.abs(values) / np.asarray(limit)) if len(values) else 0.0
        assert ratio <= 1.0 + slack, f'{name} reached {ratio:.9f} x its limit'


def assert_setpoints_pass_guards(geometry, history):
    """Assert every setpoint is in the stroke, in the configured modes, off every reject margin."""
    lower = np.array([lo for lo, _ in geometry.joint_limits])
    upper = np.array([hi for _, hi in geometry.joint_limits])
    for row in np.asarray(history, dtype=float):
        assert np.all(row >= lower) and np.all(row <= upper), row
        joints = Joints(*row)
        pose = solve_forward(geometry, joints)
        assert identify_modes(geometry, joints, pose) == geometry.modes, row
        report = classify(singularity_margins(geometry, joints, pose), geometry.thresholds)
        assert report.level != 'reject', (row, report)


def guard_report(geometry, space, start, target, motion_config=None):
    """Check a rest-to-rest Ruckig move from ``start`` to ``target`` (positions of ``space``).

    The planner refuses such targets before it samples anything (targets in other modes or
    outside the workspace); this runs the sampled guards on the move itself.
    """
    from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
    from ppm_driver.motion.guards import check_trajectory
    from ppm_driver.motion.spaces import MotionSpace
    motion_config = motion_config or config()
    space = MotionSpace.parse(space)
    limits = (motion_config.joint_limits if space is MotionSpace.JOINT
              else motion_config.task_limits)
    generator = JerkLimitedGenerator(motion_config.cycle_time)
    generator.set_position_target(MotionState.at_rest(np.asarray(start, dtype=float)),
                                  np.asarray(target, dtype=float), limits)
    start_joints = (np.asarray(start, dtype=float) if space is MotionSpace.JOINT
                    else solve_inverse(geometry, Pose(*start)).as_array())
    report, _, _ = check_trajectory(geometry, motion_config, space, generator.calculate(),
                                    np.tile(start_joints, (3, 1)))
    return report
