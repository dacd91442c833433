"""Jacobians of Eq. (18) against finite differences (explicit tolerances, off singularities).

The constraint functions are written out again here, independently of the package, and
differentiated numerically by central differences with step H; IK and FK are differentiated
the same way to check joint_velocities and platform_twist.
"""

import math

import numpy as np
import pytest

from ppm_driver.kinematics import (conditioning, jacobians, joint_velocities, Joints,
                                   KinematicsError, platform_twist, Pose, singularity_margins,
                                   SingularityError, solve_forward, solve_inverse)

H = 1e-7                 # finite-difference step [m] / [rad]
RELATIVE_TOL = 1e-6      # central differences: error ~ H^2 * third derivative, well below this
MIN_MARGIN = 0.02        # [m] / [rad]: samples at least this far from every singularity


def constraints(geometry, twist_point, joint_point, n: int) -> np.ndarray:
    """f1, f2 and F3 of the module docstring, F3 with zc3 eliminated through Eq. (11)."""
    y, z, beta = twist_point
    y1, y2, y3 = joint_point
    f1 = (y - y1) ** 2 - geometry.l3 ** 2
    f2 = (y + geometry.l3 - y2) ** 2 + (z - geometry.l1) ** 2 - geometry.l4 ** 2
    z_c3 = geometry.b3_height + n * math.sqrt(geometry.l5 ** 2 - (y - y3) ** 2)
    z_f = z + geometry.l7 * math.sin(beta)
    f3 = ((2 * geometry.a - geometry.l7 * math.cos(beta)) ** 2 + (z_f - z_c3) ** 2
          - geometry.l6 ** 2)
    return np.array([f1, f2, f3])


def numeric_gradients(geometry, joints: Joints, pose: Pose, n: int):
    """Central-difference Jacobians of the constraints w.r.t. pose and joints."""
    point, rho = pose.as_array(), joints.as_array()
    d_pose, d_joints = np.zeros((3, 3)), np.zeros((3, 3))
    for column in range(3):
        step = np.zeros(3)
        step[column] = H
        d_pose[:, column] = (constraints(geometry, point + step, rho, n)
                             - constraints(geometry, point - step, rho, n)) / (2 * H)
        d_joints[:, column] = (constraints(geometry, point, rho + step, n)
                               - constraints(geometry, point, rho - step, n)) / (2 * H)
    return d_pose, d_joints


def sample_configurations(geometry, count: int = 40, seed: int = 7):
    """Random configurations in both configured modes, far from every singularity."""
    rng = np.random.default_rng(seed)
    found = []
    while len(found) < count:
        pose = Pose(rng.uniform(-0.3, 0.3), geometry.l1 + rng.uniform(0.02, 0.98) * geometry.l4,
                    rng.uniform(-1.0, 1.0))
        try:
            joints = solve_inverse(geometry, pose)
        except KinematicsError:
            continue
        margins = singularity_margins(geometry, joints, pose).as_dict()
        margins.pop('stroke')
        back = solve_forward(geometry, joints)
        in_assembly_mode = np.allclose(back.as_array(), pose.as_array(), atol=1e-9)
        if in_assembly_mode and min(margins.values()) > MIN_MARGIN:
            found.append((joints, pose))
    return found


def close(actual: np.ndarray, expected: np.ndarray) -> None:
    """Assert agreement to RELATIVE_TOL of the largest entry."""
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=RELATIVE_TOL * scale)


def test_jacobian_entries_match_finite_differences(geometry) -> None:
    """Rows 1, 2 are the gradients of f1, f2; row 3 is (zc3 - h3) times the gradient of F3.

    h3 is the height of B3: l1 in paper_example and sorting_cell_as_printed, l0 = l1 - l6 in
    sorting_cell, so the offset is covered.
    """
    for joints, pose in sample_configurations(geometry):
        parallel, serial = jacobians(geometry, joints, pose)
        n = geometry.assembly_mode.n
        z_c3 = geometry.b3_height + n * math.sqrt(geometry.l5 ** 2 - (pose.y - joints.y3) ** 2)
        assert constraints(geometry, pose.as_array(), joints.as_array(), n) == pytest.approx(
            np.zeros(3), abs=1e-12)
        d_pose, d_joints = numeric_gradients(geometry, joints, pose, n)
        scale = np.array([1.0, 1.0, z_c3 - geometry.b3_height])[:, None]
        close(parallel, d_pose * scale)
        close(serial, d_joints * scale)
        assert parallel[0, 1] == parallel[0, 2] == parallel[1, 2] == 0.0   # lower triangular
        assert np.count_nonzero(serial - np.diag(np.diag(serial))) == 0      # diagonal
        assert parallel[0, 0] == pytest.approx(2 * geometry.l3)              # f11 = 2 l3


def test_eq18_holds_along_inverse_kinematics(geometry) -> None:
    """A t + B rho_dot = 0 with rho_dot from finite differences of solve_inverse."""
    rng = np.random.default_rng(3)
    for joints, pose in sample_configurations(geometry):
        twist = rng.normal(size=3)
        plus = solve_inverse(geometry, Pose.from_array(pose.as_array() + H * twist))
        minus = solve_inverse(geometry, Pose.from_array(pose.as_array() - H * twist))
        rates = (plus.as_array() - minus.as_array()) / (2 * H)
        parallel, serial = jacobians(geometry, joints, pose)
        residual = parallel @ twist + serial @ rates
        assert np.abs(residual).max() < RELATIVE_TOL * max(1.0, np.abs(parallel @ twist).max())
        close(joint_velocities(geometry, joints, pose, twist), rates)


def test_platform_twist_matches_forward_differences(geometry) -> None:
    """platform_twist equals finite differences of solve_forward (configured mode)."""
    rng = np.random.default_rng(4)
    for joints, pose in sample_configurations(geometry):
        rates = rng.normal(size=3)
        plus = solve_forward(geometry, Joints.from_array(joints.as_array() + H * rates))
        minus = solve_forward(geometry, Joints.from_array(joints.as_array() - H * rates))
        expected = (plus.as_array() - minus.as_array()) / (2 * H)
        close(platform_twist(geometry, joints, pose, rates), expected)
        # And the two maps are inverse to each other.
        twist = platform_twist(geometry, joints, pose, rates)
        close(joint_velocities(geometry, joints, pose, twist), rates)


def test_conditioning_definition(geometry) -> None:
    """The conditioning is the 2-norm condition number of -B^-1 A diag(1, 1, 1/l7)."""
    for joints, pose in sample_configurations(geometry, count=10):
        parallel, serial = jacobians(geometry, joints, pose)
        mapping = -np.linalg.solve(serial, parallel) @ np.diag([1, 1, 1 / geometry.l7])
        value = conditioning(geometry, joints, pose)
        assert value >= 1.0
        assert value == pytest.approx(np.linalg.cond(mapping), rel=1e-9)


def approach(geometry, pose_at, distances):
    """Conditioning of the configurations pose_at(d) for decreasing distances d."""
    values = []
    for distance in distances:
        pose = pose_at(distance)
        values.append(conditioning(geometry, solve_inverse(geometry, pose), pose))
    return values


def test_conditioning_grows_towards_serial_and_parallel_singularities(paper) -> None:
    """Towards g22 = 0 (leg B2C2 vertical) and towards C3 level with B3 it grows without bound."""
    distances = [0.05, 0.01, 1e-3, 1e-5, 1e-8]
    top = paper.l1 + paper.l4
    serial = approach(paper, lambda d: Pose(0.0, top - d, 0.0), distances)
    # y2 - y - l3 = sqrt(l4^2 - (z - l1)^2) ~ sqrt(2 l4 d): the gain grows like 1/sqrt(d).
    assert serial == sorted(serial) and serial[-1] > 5e2 * serial[0]
    beta = 0.3045
    lift = paper.l7 * math.sin(beta) - math.sqrt(
        paper.l6 ** 2 - (2 * paper.a - paper.l7 * math.cos(beta)) ** 2)   # zc3 - z, w = -1
    parallel = approach(paper, lambda d: Pose(0.0, paper.l1 - lift + d, beta), distances)
    assert parallel == sorted(parallel) and parallel[-1] > 1e3 * parallel[0]


def test_velocity_maps_refuse_exact_singularities(paper) -> None:
    """Exactly singular B or A: SingularityError instead of infinities."""
    serial_pose = Pose(0.0, paper.l1 + paper.l4, 0.0)      # y2 = y + l3 exactly: g22 = 0
    joints = solve_inverse(paper, serial_pose)
    assert joints.y2 == pytest.approx(serial_pose.y + paper.l3, abs=1e-15)
    with pytest.raises(SingularityError, match='serial'):
        joint_velocities(paper, joints, serial_pose, [0.0, 1.0, 0.0])
    assert conditioning(paper, joints, serial_pose) == math.inf
    parallel_pose = Pose(0.0, paper.l1, 0.3)               # z = l1: f22 = 0
    joints = solve_inverse(paper, parallel_pose)
    with pytest.raises(SingularityError, match='parallel'):
        platform_twist(paper, joints, parallel_pose, [0.0, 1.0, 0.0])
    assert conditioning(paper, joints, parallel_pose) == math.inf


def test_velocity_inputs_are_checked(paper) -> None:
    """A twist or joint velocity that is not 3 finite numbers is refused."""
    pose = paper.named_poses['pick']
    joints = solve_inverse(paper, pose)
    for bad in ([0.0, math.nan, 0.0], [1.0, 2.0], 'abc', [0.0, math.inf, 0.0]):
        with pytest.raises(ValueError):
            joint_velocities(paper, joints, pose, bad)
        with pytest.raises(ValueError):
            platform_twist(paper, joints, pose, bad)
