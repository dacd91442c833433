"""Jacobians of Eq. (18), ``A t + B rho_dot = 0``, derived from the three constraint equations.

``t = (dy, dz, dbeta)/dt`` is the platform twist [m/s, m/s, rad/s] and ``rho_dot`` the slider
velocities ``(dy1, dy2, dy3)/dt`` [m/s]. The constraints (SI, zF = z + l7 sin(beta)):

* f1 = (y - y1)^2 - l3^2 = 0                                  (chain A, Eq. (9))
* f2 = (y + l3 - y2)^2 + (z - l1)^2 - l4^2 = 0                (leg B2C2, Eq. (10))
* f3 = (2a - l7 cos(beta))^2 + (zF - zc3)^2 - l6^2 = 0        (link C3F, Eq. (12))
  with zc3 = h3 + n sqrt(l5^2 - (y - y3)^2)                    (leg B3C3, Eq. (11))

where h3 is the height of B3 (``Geometry.b3_height``; l1 in the paper). Differentiating f3
through zc3 gives the paper's row, whose f31 and g33 carry the denominator
``sqrt(l5^2 - (y - y3)^2) = |zc3 - h3|``. Row 3 here is that row multiplied by ``zc3 - h3``
(the same equation, no denominator)::

    A = [[2(y - y1),             0,                     0  ],
         [2(y + l3 - y2),        2(z - l1),             0  ],
         [2(zF - zc3)(y - y3),   2(zF - zc3)(zc3 - h3), f33]]
    f33 = 2 (zc3 - h3) l7 ((2a - l7 cos b) sin b + (zF - zc3) cos b)
        = 2 (zc3 - h3) (EF x FC3),  |EF x FC3| = l6 l7 sin(theta),  theta = angle E-F-C3
    B = diag(-2(y - y1), -2(y + l3 - y2), -2(zF - zc3)(y - y3))

A is lower triangular: ``det A = f11 f22 f33`` with ``f11 = 2 l3`` constant (no singularity),
``f22 = 0`` when E is level with B2, and ``f33 = 0`` when theta is 0 or pi *or* when C3 is level
with B3 (the factor ``zc3 - h3``, margin ``parallel_leg3``). ``det B = 0`` when leg B2C2 is
vertical (g22) or when C3 is level with F or leg B3C3 is vertical (g33), Fig. 7.
"""

import math
from typing import TYPE_CHECKING, Tuple

import numpy as np

from ppm_driver.kinematics.errors import InvalidInputError, SingularityError
from ppm_driver.kinematics.singularities import loop_two_point
from ppm_driver.kinematics.types import Joints, Pose

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.geometry import Geometry


def jacobians(geometry: 'Geometry', joints: Joints, pose: Pose) -> Tuple[np.ndarray, np.ndarray]:
    """Return the parallel Jacobian A and the serial Jacobian B (3x3) of Eq. (18).

    Units: A's columns are per m, per m and per rad of the twist; B's per m of slider travel
    (entries in m and m^2 as the constraints are squared lengths, see the module docstring).
    """
    z_c3, z_f = loop_two_point(geometry, joints, pose)
    k = geometry.constants
    y, z, beta = pose.y, pose.z, pose.beta
    cb, sb = math.cos(beta), math.sin(beta)
    d1 = 2.0 * (y - joints.y1)
    d2 = 2.0 * (y + k.l3 - joints.y2)
    gap = z_f - z_c3
    lift = z_c3 - k.b3_height
    d3 = 2.0 * gap * (y - joints.y3)
    f33 = 2.0 * lift * k.l7 * ((k.two_a - k.l7 * cb) * sb + gap * cb)
    parallel = np.array([[d1, 0.0, 0.0],
                         [d2, 2.0 * (z - k.l1), 0.0],
                         [d3, 2.0 * gap * lift, f33]])
    serial = np.diag([-d1, -d2, -d3])
    return parallel, serial


def _vector(name: str, values) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} needs 3 real numbers, got {values!r}') from None
    if array.shape != (3,) or not np.isfinite(array).all():
        raise InvalidInputError(f'{name} must be 3 finite numbers, got {values!r}')
    return array


def joint_velocities(geometry: 'Geometry', joints: Joints, pose: Pose, twist) -> np.ndarray:
    """Return the slider velocities [m/s] for a twist (dy, dz, dbeta) [m/s, m/s, rad/s].

    ``rho_dot = -B^-1 A t``. Raises SingularityError at a serial singularity (det B = 0).
    """
    twist = _vector('twist', twist)
    parallel, serial = jacobians(geometry, joints, pose)
    diagonal = np.diag(serial)
    if not np.all(diagonal != 0.0):
        raise SingularityError(f'serial singularity at {pose}: B = diag{tuple(diagonal)}')
    return -(parallel @ twist) / diagonal


def platform_twist(geometry: 'Geometry', joints: Joints, pose: Pose,
                   joint_velocities) -> np.ndarray:
    """Return the twist (dy, dz, dbeta) [m/s, m/s, rad/s] for slider velocities [m/s].

    ``t = -A^-1 B rho_dot``. Raises SingularityError at a parallel singularity (det A = 0).
    """
    rates = _vector('joint_velocities', joint_velocities)
    parallel, serial = jacobians(geometry, joints, pose)
    if not np.all(np.diag(parallel) != 0.0):
        raise SingularityError(
            f'parallel singularity at {pose}: A diagonal {tuple(np.diag(parallel))}')
    rhs = -(serial @ rates)
    twist = np.empty(3)
    twist[0] = rhs[0] / parallel[0, 0]        # A is lower triangular: forward substitution
    twist[1] = (rhs[1] - parallel[1, 0] * twist[0]) / parallel[1, 1]
    twist[2] = (rhs[2] - parallel[2, 0] * twist[0] - parallel[2, 1] * twist[1]) / parallel[2, 2]
    return twist


def conditioning(geometry: 'Geometry', joints: Joints, pose: Pose) -> float:
    """Return the condition number (>= 1, inf when singular) of the joint-from-twist map.

    Definition: the 2-norm condition number ``sigma_max / sigma_min`` of
    ``J = -B^-1 A diag(1, 1, 1/l7)``, the map from the scaled twist ``(dy, dz, l7 dbeta)``
    [m/s] to the slider velocities [m/s] (beta is scaled by the platform length l7 so that all
    columns are speeds). It grows without bound at both kinds of singularity: at a serial one
    ``sigma_max`` (a slider speed per platform speed) diverges, at a parallel one ``sigma_min``
    vanishes (platform motion that the sliders do not see). The motion layer slows down when
    it rises above its own threshold. Dimensionless.
    """
    parallel, serial = jacobians(geometry, joints, pose)
    diagonal = np.diag(serial)
    if not np.all(diagonal != 0.0):
        return math.inf
    jacobian = -(parallel / diagonal[:, None])
    jacobian[:, 2] /= geometry.constants.l7
    singular_values = np.linalg.svd(jacobian, compute_uv=False)
    if singular_values[-1] <= singular_values[0] * np.finfo(float).eps:
        return math.inf
    return float(singular_values[0] / singular_values[-1])
