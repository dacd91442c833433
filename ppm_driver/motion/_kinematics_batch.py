"""Temporary: batch solvers until ppm_driver.kinematics exports them (contract names)."""

import numpy as np

from ppm_driver import kinematics as _k

try:
    solve_inverse_batch = _k.solve_inverse_batch
    solve_forward_batch = _k.solve_forward_batch
except AttributeError:
    def _batch(function, make, values):
        values = np.asarray(values, dtype=float).reshape(-1, 3)
        out = np.full_like(values, np.nan)
        valid = np.zeros(len(values), dtype=bool)
        for index, row in enumerate(values):
            try:
                out[index] = function(make(*row)).as_array()
                valid[index] = True
            except _k.KinematicsError:
                pass
        return out, valid

    def solve_inverse_batch(geometry, poses, mode=None):
        """Loop over solve_inverse."""
        return _batch(lambda p: _k.solve_inverse(geometry, p, mode), _k.Pose, poses)

    def solve_forward_batch(geometry, joints, mode=None):
        """Loop over solve_forward."""
        return _batch(lambda j: _k.solve_forward(geometry, j, mode), _k.Joints, joints)
