"""Kinematic checks of named poses: reachable, in the configured modes, clear of singularities."""

import ast
import math
import pathlib

import pytest

from ppm_driver.kinematics import (check_named_poses, GeometryError, Pose, solve_inverse,
                                   with_named_poses)
import ppm_driver.kinematics.geometry as geometry_module


def test_accepted_poses_return_the_same_geometry(geometry) -> None:
    """A shipped geometry passes, and the check hands back the very same object."""
    assert check_named_poses(geometry) is geometry


@pytest.mark.parametrize('pose, reason', [
    (Pose(0.0, 0.9, 0.0), 'not reachable'),                # beyond the legs
    (Pose(0.0, 0.495, 0.0), 'too close to a singularity'),
    (Pose(0.0, 0.300, -0.55), 'home: '),                   # another assembly branch (n = -1)
])
def test_a_bad_pose_is_refused_naming_its_key(paper, pose, reason) -> None:
    """Unreachable, singular or other-branch poses raise GeometryError with the pose's key."""
    poses = dict(paper.named_poses, home=pose)
    with pytest.raises(GeometryError) as caught:
        with_named_poses(paper, poses)
    assert caught.value.key == 'named_poses.home'
    assert reason in str(caught.value)


def test_a_bad_destination_is_named_by_its_list_index(cell) -> None:
    """A destination's error names ``destinations[i]``, its place in the file."""
    name = cell.destinations[1]
    poses = dict(cell.named_poses, **{name: Pose(0.0, 5.0, 0.0)})
    with pytest.raises(GeometryError) as caught:
        with_named_poses(cell, poses)
    assert caught.value.key == 'destinations[1]'


def test_with_named_poses_replaces_the_poses(paper) -> None:
    """The returned geometry holds the new poses; the original is unchanged."""
    home = paper.named_poses['home']
    moved = Pose(home.y + 0.01, home.z, home.beta)
    changed = with_named_poses(paper, dict(paper.named_poses, home=moved))
    assert changed.named_poses['home'] == moved and paper.named_poses['home'] == home
    assert math.isfinite(solve_inverse(changed, moved).y1)


def test_geometry_imports_no_solver() -> None:
    """geometry.py stands below the solvers: it imports none of them (no import circle)."""
    tree = ast.parse(pathlib.Path(geometry_module.__file__).read_text(encoding='utf-8'))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                 for alias in node.names}
    kinematics = {name for name in imported if name and name.startswith('ppm_driver')}
    assert kinematics <= {'ppm_driver.kinematics.errors', 'ppm_driver.kinematics.types'}
