"""Singularity margins (Section 5, Fig. 7, Section 6) and their classification.

Each margin is a distance from one singular configuration, 0 = singular (see SingularityMargins
for the list). The margins need the height ``zc3`` of C3, which neither joints nor pose give
alone: of the two roots of Eq. (17) the one that also satisfies B3C3 = l5 for the given ``y3``
is used, and the configuration is checked to close every loop (InvalidInputError otherwise).
"""

import math
from typing import TYPE_CHECKING, Dict, Tuple

import numpy as np

from ppm_driver.kinematics.errors import InvalidInputError
from ppm_driver.kinematics.types import (Joints, Pose, SingularityMargins, SingularityReport,
                                         SingularityThresholds)

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.geometry import Geometry

#: [m] largest loop-closure residual accepted between given joints and pose (the paper's
#: Tables are rounded to 0.01 mm, which leaves residuals of about 0.02 mm).
CONSISTENCY_TOLERANCE = 1e-4


def loop_two_point(geometry: 'Geometry', joints: Joints, pose: Pose) -> Tuple[float, float]:
    """Return ``(zc3, zF)`` [m] of a configuration, checking that it closes every loop.

    Raises InvalidInputError when ``joints`` and ``pose`` are not one configuration of the
    geometry (a residual above CONSISTENCY_TOLERANCE).
    """
    if not isinstance(joints, Joints) or not isinstance(pose, Pose):
        raise InvalidInputError(f'need Joints and a Pose, got {joints!r} and {pose!r}')
    k = geometry.constants
    y, z, beta = pose.y, pose.z, pose.beta
    cb, sb = math.cos(beta), math.sin(beta)
    z_f = z + k.l7 * sb
    h = k.two_a - k.l7 * cb
    root6 = math.sqrt(max(0.0, k.l6sq - h * h))
    e3 = y - joints.y3
    candidates = [z_f + sign * root6 for sign in (1.0, -1.0)]
    z_c3 = min(candidates, key=lambda c: abs(math.hypot(e3, c - k.b3_height) - k.l5))
    residuals = (
        ('Eq. (9) y = y1 + l3', abs(y - joints.y1 - k.l3)),
        ('B2C2 = l4', abs(math.hypot(y + k.l3 - joints.y2, z - k.l1) - k.l4)),
        ('|z - l1| <= 2 l2', max(0.0, abs(z - k.l1) - k.two_l2)),
        ('C3F = l6', abs(math.hypot(h, z_f - z_c3) - k.l6)),
        ('B3C3 = l5', abs(math.hypot(e3, z_c3 - k.b3_height) - k.l5)),
    )
    name, worst = max(residuals, key=lambda item: item[1])
    if worst > CONSISTENCY_TOLERANCE:
        raise InvalidInputError(
            f'{joints} and {pose} are not one configuration of geometry {geometry.name!r}: '
            f'{name} is off by {worst:.3g} m (tolerance {CONSISTENCY_TOLERANCE:.3g} m)')
    return z_c3, z_f


def _theta_margin(k, cb: float, sb: float, z_c3: float, z_f: float) -> float:
    """Distance [rad] of the angle E-F-C3 (at F, Section 6) from 0 and pi."""
    # FE = (l7 cos b, -l7 sin b), FC3 = (-(2a - l7 cos b), zc3 - zF) in the x-z plane.
    fe_x, fe_z = k.l7 * cb, -k.l7 * sb
    fc_x, fc_z = -(k.two_a - k.l7 * cb), z_c3 - z_f
    theta = math.atan2(abs(fe_x * fc_z - fe_z * fc_x), fe_x * fc_x + fe_z * fc_z)
    return min(theta, math.pi - theta)


def singularity_margins(geometry: 'Geometry', joints: Joints, pose: Pose) -> SingularityMargins:
    """Return the distances of the configuration (joints, pose) from every singularity."""
    z_c3, z_f = loop_two_point(geometry, joints, pose)
    k = geometry.constants
    dz = abs(pose.z - k.l1)
    stroke = min(joints.y1 - k.lower[0], k.upper[0] - joints.y1,
                 joints.y2 - k.lower[1], k.upper[1] - joints.y2,
                 joints.y3 - k.lower[2], k.upper[2] - joints.y3)
    return SingularityMargins(
        serial_leg2=abs(joints.y2 - pose.y - k.l3),
        serial_leg3=abs(pose.y - joints.y3),
        serial_c3f=abs(z_c3 - z_f),
        parallel_leg2=dz,
        parallel_theta=_theta_margin(k, math.cos(pose.beta), math.sin(pose.beta), z_c3, z_f),
        knee=max(0.0, min(dz, k.two_l2 - dz)),
        stroke=max(0.0, stroke),
        parallel_leg3=abs(z_c3 - k.b3_height))


def _as_rows(name: str, values) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be a numeric array of shape (N, 3)') from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidInputError(f'{name} must have shape (N, 3), got {array.shape}')
    return array


def singularity_margins_batch(geometry: 'Geometry', joints, poses) -> Dict[str, np.ndarray]:
    """Vectorised singularity_margins over rows: joints and poses of shape (N, 3).

    Returns ``{field name: array (N,)}``. Rows where joints or pose contain NaN (e.g. the
    invalid rows of solve_inverse_batch) give NaN margins; any other row that does not close
    the loops raises InvalidInputError naming the first such row.
    """
    joints = _as_rows('joints', joints)
    poses = _as_rows('poses', poses)
    if joints.shape != poses.shape:
        raise InvalidInputError(
            f'joints {joints.shape} and poses {poses.shape} need the same shape')
    if np.isinf(joints).any() or np.isinf(poses).any():
        raise InvalidInputError('joints and poses must not contain infinities')
    k = geometry.constants
    y1, y2, y3 = joints.T
    y, z, beta = poses.T
    cb, sb = np.cos(beta), np.sin(beta)
    z_f = z + k.l7 * sb
    h = k.two_a - k.l7 * cb
    root6 = np.sqrt(np.maximum(0.0, k.l6sq - h * h))
    e3 = y - y3
    upper_c3, lower_c3 = z_f + root6, z_f - root6
    error_upper = np.abs(np.hypot(e3, upper_c3 - k.b3_height) - k.l5)
    error_lower = np.abs(np.hypot(e3, lower_c3 - k.b3_height) - k.l5)
    z_c3 = np.where(error_upper <= error_lower, upper_c3, lower_c3)
    dz = np.abs(z - k.l1)
    residual = np.maximum.reduce([
        np.abs(y - y1 - k.l3),
        np.abs(np.hypot(y + k.l3 - y2, z - k.l1) - k.l4),
        np.maximum(0.0, dz - k.two_l2),
        np.abs(np.hypot(h, z_f - z_c3) - k.l6),
        np.minimum(error_upper, error_lower)])
    bad = residual > CONSISTENCY_TOLERANCE
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InvalidInputError(
            f'row {row}: joints {joints[row].tolist()} and pose {poses[row].tolist()} are not '
            f'one configuration of geometry {geometry.name!r} (residual {residual[row]:.3g} m)')
    fe_x, fe_z = k.l7 * cb, -k.l7 * sb
    fc_x, fc_z = -(k.two_a - k.l7 * cb), z_c3 - z_f
    theta = np.arctan2(np.abs(fe_x * fc_z - fe_z * fc_x), fe_x * fc_x + fe_z * fc_z)
    lower, upper = np.asarray(k.lower), np.asarray(k.upper)
    stroke = np.minimum(joints - lower, upper - joints).min(axis=1)
    return {
        'serial_leg2': np.abs(y2 - y - k.l3),
        'serial_leg3': np.abs(e3),
        'serial_c3f': np.abs(z_c3 - z_f),
        'parallel_leg2': dz,
        'parallel_theta': np.minimum(theta, np.pi - theta),
        'knee': np.maximum(0.0, np.minimum(dz, k.two_l2 - dz)),
        'stroke': np.maximum(0.0, stroke),
        'parallel_leg3': np.abs(z_c3 - k.b3_height),
    }


def classify(margins: SingularityMargins,
             thresholds: SingularityThresholds) -> SingularityReport:
    """Compare margins with the warn and reject thresholds (see SingularityReport)."""
    ratios = []
    level = 'ok'
    violations = []
    for name, warn, reject in thresholds.fields():
        margin = getattr(margins, name)
        ratio = margin / reject
        ratios.append((ratio, name))
        if margin < warn:
            violations.append((ratio, name))
            if margin < reject:
                level = 'reject'
            elif level == 'ok':
                level = 'warn'
    ratio, nearest = min(ratios)
    return SingularityReport(level=level, nearest=nearest, ratio=ratio,
                             violations=tuple(name for _, name in sorted(violations)))


def classify_batch(margins: Dict[str, np.ndarray],
                   thresholds: SingularityThresholds) -> Tuple[np.ndarray, np.ndarray]:
    """Vectorised classify: return ``(level, ratio)`` arrays (N,) for singularity_margins_batch.

    ``level`` is 0 (ok), 1 (warn) or 2 (reject); a row with NaN margins is 2 with NaN ratio.
    """
    first = next(iter(margins.values()))
    level = np.zeros(first.shape, dtype=np.int8)
    ratio = np.full(first.shape, np.inf)
    for name, warn, reject in thresholds.fields():
        margin = margins[name]
        level[~(margin >= warn) & (level < 1)] = 1
        level[~(margin >= reject)] = 2
        ratio = np.minimum(ratio, margin / reject)
    return level, ratio
