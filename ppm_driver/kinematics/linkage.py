"""The mechanism's points (Section 4.1, Fig. 4) of one configuration, and its rails.

Frame: the paper's base frame o-xyz (Sections 3.1 and 4), in metres: x across the rails, y
along them (the sliders' axis), z up; the rails lie in z = 0, chains A and B on the rail at
x = +a, loop II on the rail at x = -a. :func:`linkage_points` places, for joints and pose that
are one configuration of the geometry (``singularities.loop_two_point`` checks it):

* A1 = (a, y1, 0), A2 = (a, y2, 0), A3 = (-a, y3, 0): the sliders P11, P21, P31 (Section 4.1).
* B1 = (a, y1, l1), B2 = (a, y2, l1): rail blocks A1B1 = A2B2 = l1 (Section 4.1);
  B3 = (-a, y3, h3): rail block A3B3 = h3 = ``Geometry.b3_height`` (the paper's l1).
* E = O' = (a, y, z): the pose (Section 4.1; y = y1 + l3 is Eq. (9)).
* D = (a, y - l3, z), C2 = (a, y + l3, z): the bar D-E-C2, horizontal (Section 4.1, Eq. (14)).
* C1: the knee of chain A, B1C1 = C1D = l2, outside the rails (x >= a; not in the paper, below).
* F = (a - l7 cos(beta), y, z + l7 sin(beta)): the far end of the platform bar EF = l7
  (Section 4.1, Fig. 4(B)).
* C3 = (-a, y, zc3): zc3 is the root of Eq. (17) for which B3C3 = l5 (Eq. (11)).

The knee C1 of chain A turns about axes parallel to the rails (P11 || R12 || R13 || R14), so it
moves in the x-z plane of B1 and D, ``sqrt(l2^2 - |B1D|^2 / 4)`` from the middle of B1D. No
equation of the paper sees which side of B1D it is on: it is placed outside the rails (x > a,
away from loop II), and could only change sides through the ``knee`` singularity (B1, C1, D
aligned, x = a).

The sliders' points come from the joints and the platform's from the pose, so each link has its
length up to the loop-closure residual the check accepts (``CONSISTENCY_TOLERANCE``, 0.1 mm);
the bar D-E-C2 and B1C1 = C1D = l2 (while |B1D| <= 2 l2) hold to rounding.
"""

import math
from typing import Dict, List, Tuple

import numpy as np

from ppm_driver.kinematics.geometry import Geometry
from ppm_driver.kinematics.singularities import loop_two_point
from ppm_driver.kinematics.types import Joints, Pose

#: The links as pairs of point names, in the order they are drawn.
LINKS: Tuple[Tuple[str, str], ...] = (
    ('A1', 'B1'), ('A2', 'B2'), ('A3', 'B3'),          # rail blocks
    ('B1', 'C1'), ('C1', 'D'),                          # knee of chain A: l2, l2
    ('D', 'E'), ('E', 'C2'),                            # bar D-E-C2: l3, l3
    ('B2', 'C2'),                                       # leg of chain B: l4
    ('B3', 'C3'), ('C3', 'F'),                          # loop II: l5, l6
    ('E', 'F'),                                         # platform bar: l7
)


def linkage_points(geometry: Geometry, joints: Joints, pose: Pose) -> Dict[str, np.ndarray]:
    """Return the points A1 .. C3 [m] (arrays of shape (3,), base frame) of a configuration.

    ``joints`` [m] and ``pose`` [m, rad] must be one configuration of ``geometry``; else
    InvalidInputError names the loop that does not close (see the module docstring).
    """
    z_c3, z_f = loop_two_point(geometry, joints, pose)             # C3: Eqs. (17), (11)
    a, l1, l3 = geometry.a, geometry.l1, geometry.l3
    y, z = pose.y, pose.z
    b1 = np.array([a, joints.y1, l1])
    d = np.array([a, y - l3, z])                                   # Eq. (14): y1 = y - l3
    half_b1d = float(np.linalg.norm(d - b1)) / 2.0
    knee_out = math.sqrt(max(0.0, geometry.l2 ** 2 - half_b1d ** 2))
    return {
        'A1': np.array([a, joints.y1, 0.0]),
        'A2': np.array([a, joints.y2, 0.0]),
        'A3': np.array([-a, joints.y3, 0.0]),
        'B1': b1,
        'B2': np.array([a, joints.y2, l1]),
        'B3': np.array([-a, joints.y3, geometry.b3_height]),
        'C1': (b1 + d) / 2.0 + np.array([knee_out, 0.0, 0.0]),   # outside the rails
        'D': d,
        'E': np.array([a, y, z]),                                  # E = O', Eq. (9)
        'C2': np.array([a, y + l3, z]),
        'F': np.array([a - geometry.l7 * math.cos(pose.beta), y, z_f]),
        'C3': np.array([-a, y, z_c3]),
    }


def rail_segments(geometry: Geometry) -> List[Tuple[np.ndarray, np.ndarray]]:
    """Return the two rails [m] as (start, end) points in the base frame, z = 0.

    The rail at x = +a spans the strokes of sliders 1 and 2 (``joint_limits`` of y1 and y2),
    the rail at x = -a the stroke of slider 3.
    """
    (low1, high1), (low2, high2), (low3, high3) = geometry.joint_limits
    a = geometry.a
    return [(np.array([a, min(low1, low2), 0.0]), np.array([a, max(high1, high2), 0.0])),
            (np.array([-a, low3, 0.0]), np.array([-a, high3, 0.0]))]
