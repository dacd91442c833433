"""Vectorised batch FK/IK equal the scalar solvers row by row (configured and all 8 modes)."""

import numpy as np
import pytest

from ppm_driver.kinematics import (AssemblyMode, Joints, KinematicsError, Pose, solve_forward,
                                   solve_forward_all, solve_forward_batch,
                                   solve_forward_batch_all, solve_inverse, solve_inverse_all,
                                   solve_inverse_batch, solve_inverse_batch_all, WorkingMode)

ROWS = 300


def random_poses(geometry, seed: int) -> np.ndarray:
    """Poses over and beyond the workspace (about half reachable)."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.5, 0.5, ROWS),
                            geometry.l1 + rng.uniform(-1.1, 1.1, ROWS) * geometry.l4,
                            rng.uniform(-1.5, 1.5, ROWS)])


def test_inverse_batch_matches_scalar(geometry) -> None:
    """solve_inverse_batch (configured mode and each mode) and _all equal the scalar solver."""
    poses = random_poses(geometry, 1)
    joints_all, valid_all = solve_inverse_batch_all(geometry, poses)
    assert joints_all.shape == (ROWS, 8, 3) and valid_all.shape == (ROWS, 8)
    assert 0 < valid_all.sum() < valid_all.size
    for index, mode in enumerate(WorkingMode.all()):
        joints, valid = solve_inverse_batch(geometry, poses, mode)
        assert (valid == valid_all[:, index]).all()
        np.testing.assert_array_equal(np.isnan(joints), np.isnan(joints_all[:, index]))
    configured, valid = solve_inverse_batch(geometry, poses)
    for row in range(ROWS):
        pose = Pose.from_array(poses[row])
        for index, solution in enumerate(solve_inverse_all(geometry, pose)):
            assert solution.real == valid_all[row, index]
            if solution.real:
                assert joints_all[row, index] == pytest.approx(solution.joints.as_array(),
                                                               abs=1e-12)
        try:
            expected = solve_inverse(geometry, pose).as_array()
        except KinematicsError:
            assert not valid[row] and np.isnan(configured[row]).all()
        else:
            assert valid[row] and configured[row] == pytest.approx(expected, abs=1e-12)


def test_forward_batch_matches_scalar(geometry) -> None:
    """solve_forward_batch (configured mode and each mode) and _all equal the scalar solver."""
    joints = solve_inverse_batch_all(geometry, random_poses(geometry, 2))[0].reshape(-1, 3)
    joints = joints[~np.isnan(joints).any(axis=1)][:ROWS]
    joints = joints + np.random.default_rng(3).normal(scale=0.05, size=joints.shape)
    poses_all, valid_all = solve_forward_batch_all(geometry, joints)
    assert 0 < valid_all.sum() < valid_all.size
    for index, mode in enumerate(AssemblyMode.all()):
        poses, valid = solve_forward_batch(geometry, joints, mode)
        assert (valid == valid_all[:, index]).all()
    configured, valid = solve_forward_batch(geometry, joints)
    for row in range(len(joints)):
        joint = Joints.from_array(joints[row])
        for index, solution in enumerate(solve_forward_all(geometry, joint)):
            assert solution.real == valid_all[row, index]
            if solution.real:
                assert poses_all[row, index] == pytest.approx(solution.pose.as_array(),
                                                              abs=1e-12)
        try:
            expected = solve_forward(geometry, joint).as_array()
        except KinematicsError:
            assert not valid[row] and np.isnan(configured[row]).all()
        else:
            assert valid[row] and configured[row] == pytest.approx(expected, abs=1e-12)


def test_batch_round_trip(geometry) -> None:
    """FK batch of IK batch returns the poses that are in the configured assembly mode."""
    poses = random_poses(geometry, 4)
    joints, valid = solve_inverse_batch(geometry, poses)
    back, back_valid = solve_forward_batch(geometry, joints[valid])
    same = np.all(np.abs(back - poses[valid]) < 1e-9, axis=1)
    assert back_valid.all() and same.sum() > 0.2 * valid.sum()
    for pose, ok in zip(poses[valid], same):
        pose = Pose.from_array(pose)
        in_mode = np.allclose(solve_forward(geometry, solve_inverse(geometry, pose))
                              .as_array(), pose.as_array(), atol=1e-9)
        assert in_mode == ok
