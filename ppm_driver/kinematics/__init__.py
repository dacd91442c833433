"""Kinematics of the 3-DOF 2T1R parallel mechanism (Shen, Du, Chablat, Li, Wu), numpy only.

Closed-form direct kinematics (Eqs. (9)-(12), 8 assembly modes) and inverse kinematics
(Eqs. (14)-(17), 8 working modes), Jacobians of Eq. (18), singularity margins (Section 5,
Section 6), vectorised batch versions and the mechanism's points (linkage_points, for drawing
it). SI units throughout: metres and radians.
"""

from ppm_driver.kinematics.batch import (solve_forward_batch, solve_forward_batch_all,
                                         solve_inverse_batch, solve_inverse_batch_all)
from ppm_driver.kinematics.errors import (AssemblyModeError, GeometryError, InvalidInputError,
                                          KinematicsError, SingularityError, UnreachableError)
from ppm_driver.kinematics.geometry import Geometry
from ppm_driver.kinematics.geometry_file import geometry_from_mapping, load_geometry
from ppm_driver.kinematics.jacobians import (conditioning, jacobians, joint_velocities,
                                             platform_twist)
from ppm_driver.kinematics.linkage import LINKS, linkage_points, rail_segments
from ppm_driver.kinematics.named_poses import check_named_poses, with_named_poses
from ppm_driver.kinematics.singularities import (classify, classify_batch, singularity_margins,
                                                 singularity_margins_batch)
from ppm_driver.kinematics.solvers import (identify_modes, MODE_ROUND_TRIP_TOLERANCE,
                                           pose_distance, solve_forward, solve_forward_all,
                                           solve_inverse, solve_inverse_all,
                                           solve_inverse_checked)
from ppm_driver.kinematics.types import (AssemblyMode, DEFAULT_THRESHOLDS, ForwardSolution,
                                         InverseSolution, Joints, MARGIN_FIELDS, Pose,
                                         SingularityMargins, SingularityReport,
                                         SingularityThresholds, WorkingMode)

__all__ = [
    'AssemblyMode', 'AssemblyModeError', 'DEFAULT_THRESHOLDS', 'ForwardSolution', 'Geometry',
    'GeometryError', 'InvalidInputError', 'InverseSolution', 'Joints', 'KinematicsError',
    'LINKS', 'MARGIN_FIELDS', 'Pose', 'SingularityError', 'SingularityMargins',
    'SingularityReport', 'SingularityThresholds', 'UnreachableError', 'WorkingMode', 'classify',
    'check_named_poses', 'classify_batch', 'conditioning', 'geometry_from_mapping',
    'identify_modes', 'jacobians', 'joint_velocities',
    'linkage_points', 'load_geometry', 'MODE_ROUND_TRIP_TOLERANCE', 'platform_twist',
    'pose_distance', 'rail_segments', 'singularity_margins', 'singularity_margins_batch',
    'solve_forward', 'solve_forward_all', 'solve_forward_batch', 'solve_forward_batch_all',
    'solve_inverse', 'solve_inverse_all', 'solve_inverse_batch', 'solve_inverse_batch_all',
    'solve_inverse_checked', 'with_named_poses',
]
