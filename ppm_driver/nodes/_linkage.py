"""Points of the mechanism for drawing it (RViz markers), from joints and pose.

The kinematics layer has no public "linkage points" function yet; this module places the
points the way FINDINGS.md and the kinematics layer describe the mechanism, for display only
(nothing is computed from them), using the layer's own ``loop_two_point`` for the height of C3.

Frame: x across the rails (chain A and B at x = +a, loop II at x = -a), y along the rails,
z up; the rails at z = 0, the slider blocks A1B1, A2B2 of height l1 and A3B3 of b3_height.
"""

import math
from typing import Dict, List, Tuple

import numpy as np

from ppm_driver import kinematics
from ppm_driver.kinematics.singularities import loop_two_point

Point = np.ndarray

#: Links drawn as lines, by point names.
LINKS: Tuple[Tuple[str, str], ...] = (
    ('A1', 'B1'), ('A2', 'B2'), ('A3', 'B3'),          # slider blocks
    ('B1', 'C1'), ('C1', 'D'),                          # knee of chain A
    ('D', 'E'), ('E', 'C2'),                            # bar D-E-C2 (horizontal)
    ('B2', 'C2'),                                       # leg of chain B
    ('B3', 'C3'), ('C3', 'F'),                          # loop II
    ('E', 'F'),                                         # platform bar
)


def linkage_points(geometry: 'kinematics.Geometry', joints: 'kinematics.Joints',
                   pose: 'kinematics.Pose') -> Dict[str, Point]:
    """Return the named points [m] of one configuration (joints and pose must match)."""
    g = geometry
    y1, y2, y3 = joints.y1, joints.y2, joints.y3
    y, z, beta = pose.y, pose.z, pose.beta
    z_c3, z_f = loop_two_point(geometry, joints, pose)
    half = (z - g.l1) / 2.0
    knee_out = math.sqrt(max(0.0, g.l2 ** 2 - half ** 2))
    return {
        'A1': np.array([g.a, y1, 0.0]), 'A2': np.array([g.a, y2, 0.0]),
        'A3': np.array([-g.a, y3, 0.0]),
        'B1': np.array([g.a, y1, g.l1]), 'B2': np.array([g.a, y2, g.l1]),
        'B3': np.array([-g.a, y3, g.b3_height]),
        'C1': np.array([g.a + knee_out, y1, g.l1 + half]),
        'D': np.array([g.a, y1, z]), 'E': np.array([g.a, y, z]),
        'C2': np.array([g.a, y1 + 2.0 * g.l3, z]),
        'F': np.array([g.a - g.l7 * math.cos(beta), y, z_f]),
        'C3': np.array([-g.a, y, z_c3]),
    }


def rail_segments(geometry: 'kinematics.Geometry') -> List[Tuple[Point, Point]]:
    """Return the three rails [m] over the slider strokes, as (start, end) points."""
    (low1, high1), (low2, high2), (low3, high3) = geometry.joint_limits
    a = geometry.a
    return [(np.array([a, min(low1, low2), 0.0]), np.array([a, max(high1, high2), 0.0])),
            (np.array([-a, low3, 0.0]), np.array([-a, high3, 0.0]))]
