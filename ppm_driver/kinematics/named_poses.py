"""Kinematic checks of a geometry's named poses (destinations included).

A Geometry checks that its named poses are there and are Poses; whether the solvers accept
them needs the solvers, which take a Geometry, so these checks run where geometries are built
from a file or a mapping (:mod:`ppm_driver.kinematics.geometry_file`) and where named poses
are replaced (:func:`with_named_poses`). Each named pose must be

* reachable in the configured working mode,
* mapped back onto itself by the configured assembly mode (solve_inverse_checked: the two
  modes describe the same configuration), and
* not below any reject threshold of the singularity margins (the strokes included).
"""

import dataclasses
from typing import Mapping

from ppm_driver.kinematics.errors import AssemblyModeError, GeometryError, KinematicsError
from ppm_driver.kinematics.geometry import Geometry
from ppm_driver.kinematics.singularities import classify, singularity_margins
from ppm_driver.kinematics.solvers import solve_inverse_checked
from ppm_driver.kinematics.types import Pose


def check_named_poses(geometry: Geometry) -> Geometry:
    """Return ``geometry`` if the solvers accept every named pose; raise GeometryError.

    The error names the pose's key (``named_poses.<name>`` or ``destinations[<i>]``).
    """
    for name, pose in geometry.named_poses.items():
        key = geometry.pose_key(name)
        try:
            joints = solve_inverse_checked(geometry, pose)
        except AssemblyModeError as error:
            raise GeometryError(f'{name}: {error}', key=key) from None
        except KinematicsError as error:
            raise GeometryError(f'{pose} [SI] is not reachable: {error}', key=key) from None
        report = classify(singularity_margins(geometry, joints, pose), geometry.thresholds)
        if report.level == 'reject':
            raise GeometryError(
                f'{pose} [SI] (joints {joints}) is too close to a singularity: '
                f'{", ".join(report.violations)} below the reject threshold '
                f'(nearest {report.nearest}, ratio {report.ratio:.3g})', key=key)
    return geometry


def with_named_poses(geometry: Geometry, poses: Mapping[str, Pose]) -> Geometry:
    """Return ``geometry`` with ``poses`` as its named poses, checked; raise GeometryError."""
    return check_named_poses(dataclasses.replace(geometry, named_poses=poses))
