"""Samples completed in the other space: kinematics, NaN where there is none, beta unwrapped."""

import math

import numpy as np
import pytest

from ppm_driver.kinematics import Joints, MARGIN_FIELDS, solve_forward
from ppm_driver.motion.sampling import sample_path
from ppm_driver.motion.spaces import MotionSpace

from .motion_fixtures import joints_of


def test_joint_samples_get_their_poses_and_margins(sorting):
    """Each joint sample gets the forward kinematics' pose and every margin."""
    joints = np.array([joints_of(sorting, 'pick'), joints_of(sorting, 'chute_left')])
    path = sample_path(sorting, MotionSpace.JOINT, np.array([0.0, 0.004]), joints)
    assert path.valid.all() and set(path.margins) == set(MARGIN_FIELDS)
    for row, pose in zip(joints, path.poses):
        assert np.allclose(pose, solve_forward(sorting, Joints(*row)).as_array(), atol=1e-12)
    assert all(np.all(np.isfinite(values)) for values in path.margins.values())


def test_an_unreachable_pose_keeps_its_value_and_gets_nan_joints(sorting):
    """Cartesian samples without inverse kinematics: valid False, joints and margins NaN."""
    reachable = sorting.named_poses['pick'].as_array()
    poses = np.array([reachable, (0.0, 5.0, 0.0)])
    path = sample_path(sorting, MotionSpace.CARTESIAN, np.array([0.0, 0.004]), poses.copy())
    assert path.valid.tolist() == [True, False]
    assert np.all(np.isnan(path.joints[1])) and np.allclose(path.poses[1], (0.0, 5.0, 0.0))
    assert math.isnan(path.margins[MARGIN_FIELDS[0]][1])


def test_beta_continues_from_the_sample_before(sorting):
    """A tilt a turn away from the previous chunk's last sample is unwrapped next to it."""
    pose = sorting.named_poses['pick'].as_array()
    path = sample_path(sorting, MotionSpace.CARTESIAN, np.array([0.0]), pose[None, :].copy(),
                       beta_before=pose[2] + 2 * math.pi - 0.01)
    assert path.valid.all()
    assert path.poses[0, 2] == pytest.approx(pose[2] + 2 * math.pi, abs=1e-12)
