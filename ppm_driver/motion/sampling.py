"""Samples of a trajectory completed in both spaces, with their singularity margins.

A commanded sample in joint space gets its pose from the forward kinematics of the configured
assembly mode, one in Cartesian space its joints from the inverse kinematics of the configured
working mode; the platform tilt beta is unwrapped so that it stays continuous along the path.
"""

import dataclasses
from typing import Dict, Optional

import numpy as np

from ppm_driver.kinematics import (
    Geometry, MARGIN_FIELDS, singularity_margins_batch, solve_forward_batch, solve_inverse_batch)
from ppm_driver.motion.spaces import MotionSpace


@dataclasses.dataclass
class SampledPath:
    """One sample per control cycle of a segment in both spaces.

    ``times`` [s] from the segment start (N,), ``joints`` [m] (N, 3), ``poses`` (N, 3) with
    beta unwrapped, ``valid`` (N,) True where the kinematics has a real solution,
    ``margins`` field name -> (N,) (NaN where not valid). The commanded space keeps its
    values where ``valid`` is False; the derived space holds NaN there.
    """

    space: MotionSpace
    times: np.ndarray
    joints: np.ndarray
    poses: np.ndarray
    valid: np.ndarray
    margins: Dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


def sample_path(geometry: Geometry, space: MotionSpace, times: np.ndarray,
                positions: np.ndarray, beta_before: Optional[float] = None) -> SampledPath:
    """Complete samples of ``space`` with the other space and the singularity margins.

    ``beta_before`` [rad], the tilt of the sample before these (previous chunk), keeps the
    unwrapped beta continuous across chunks.
    """
    positions = np.asarray(positions, dtype=float)
    if space is MotionSpace.JOINT:
        joints = positions
        poses, valid = solve_forward_batch(geometry, joints)
        poses = np.array(poses, dtype=float)
    else:
        poses = positions
        joints, valid = solve_inverse_batch(geometry, poses)
        joints = np.array(joints, dtype=float)
    valid = np.asarray(valid, dtype=bool) & np.all(np.isfinite(joints), axis=1) \
        & np.all(np.isfinite(poses), axis=1)
    derived = poses if space is MotionSpace.JOINT else joints
    derived[~valid] = np.nan
    if beta_before is None or not np.isfinite(beta_before):
        poses[:, 2] = _unwrap(poses[:, 2])
    else:
        poses[:, 2] = _unwrap(np.concatenate([[beta_before], poses[:, 2]]))[1:]
    margins = {name: np.full(len(times), np.nan) for name in MARGIN_FIELDS}
    if np.any(valid):
        computed = singularity_margins_batch(geometry, joints[valid], poses[valid])
        for name in MARGIN_FIELDS:
            margins[name][valid] = np.asarray(computed[name], dtype=float)
    return SampledPath(space, np.asarray(times, dtype=float), joints, poses, valid, margins)


def _unwrap(beta: np.ndarray) -> np.ndarray:
    result = beta.copy()
    finite = np.isfinite(result)
    if np.count_nonzero(finite) > 1:
        result[finite] = np.unwrap(result[finite])
    return result
