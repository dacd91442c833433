"""The per-cycle re-check of each setpoint while a goal moves (the rules of the guards)."""

import dataclasses
from typing import Optional

import numpy as np

from ppm_driver.kinematics import (
    classify, Geometry, Joints, KinematicsError, Pose, singularity_margins, SingularityMargins,
    solve_forward, solve_inverse)
from ppm_driver.motion.guards import pose_weights, ROUND_TRIP_TOLERANCE, ViolationKind, wrapped
from ppm_driver.motion.position_limits import PositionLimits
from ppm_driver.motion.spaces import MotionSpace


@dataclasses.dataclass(frozen=True)
class CycleCheck:
    """Per-cycle guard outcome: both spaces of the setpoint, its margins and any violation.

    ``joints`` is None only if a Cartesian setpoint has no inverse solution (nothing to send).
    ``level`` is classify()'s 'ok', 'warn' or 'reject'.
    """

    joints: Optional[np.ndarray]
    pose: Optional[np.ndarray]
    margins: Optional[SingularityMargins]
    level: str
    violation: Optional[str]


class CycleGuard:
    """Per-cycle re-check of one setpoint while moving (the rules of :func:`check_path`).

    Rate limits are not re-checked: they hold by construction of the checked plan.
    """

    def __init__(self, geometry: Geometry, limits: Optional[PositionLimits] = None):
        self._geometry = geometry
        self.limits = limits or PositionLimits.of(geometry)

    def evaluate(self, space: MotionSpace, position: np.ndarray) -> CycleCheck:
        """Complete ``position`` of ``space`` with the other space and check it."""
        geometry = self._geometry
        joints = pose = None
        try:
            if space is MotionSpace.JOINT:
                joints = np.asarray(position, dtype=float)
                pose = solve_forward(geometry, Joints(*map(float, joints))).as_array()
                back = solve_inverse(geometry, Pose(*map(float, pose))).as_array()
                mode_error = float(np.max(np.abs(back - joints)))
                mode_kind = ViolationKind.WORKING_MODE
            else:
                pose = np.asarray(position, dtype=float)
                joints = solve_inverse(geometry, Pose(*map(float, pose))).as_array()
                back = solve_forward(geometry, Joints(*map(float, joints))).as_array()
                mode_error = float(np.max(np.abs(wrapped(back - pose)) * pose_weights(
                    geometry)))
                mode_kind = ViolationKind.ASSEMBLY_MODE
        except KinematicsError as error:
            return CycleCheck(joints, None if space is MotionSpace.JOINT else pose, None,
                              'reject', f'{ViolationKind.WORKSPACE.value}: {error}')
        if np.any(self.limits.outside(joints)):
            return CycleCheck(joints, pose, None, 'reject',
                              f'{ViolationKind.JOINT_POSITION.value}: '
                              f'{self.limits.describe(joints)}')
        margins = singularity_margins(geometry, Joints(*map(float, joints)),
                                      Pose(*map(float, pose)))
        report = classify(margins, geometry.thresholds)
        if report.level == 'reject':
            names = ', '.join(report.violations) or report.nearest
            return CycleCheck(joints, pose, margins, report.level,
                              f'{ViolationKind.SINGULARITY.value}: {names} below reject')
        if not mode_error <= ROUND_TRIP_TOLERANCE:
            return CycleCheck(joints, pose, margins, 'reject',
                              f'{mode_kind.value} (round trip off by {mode_error:.3g})')
        return CycleCheck(joints, pose, margins, report.level, None)
