"""solve_inverse_checked: joints only for poses the configured assembly mode gives back.

Two poses of another assembly mode: with Table 3 as printed, {y: 0, z: 0.7, beta: -0.785398}
has real joints in the configured working mode, but those joints put the platform at
beta = 0.0667 in the configured assembly mode; paper_example's {0, 0, 0} lies below the rail
blocks (m = -1) and the configured m = +1 gives z = 0.2. Also the bound on coordinates far
outside the mechanism.
"""

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from ppm_driver.kinematics import (AssemblyMode, AssemblyModeError, identify_modes, Joints,
                                   InvalidInputError, KinematicsError, load_geometry,
                                   MODE_ROUND_TRIP_TOLERANCE, Pose, pose_distance,
                                   solve_forward, solve_forward_all, solve_forward_batch,
                                   solve_forward_batch_all, solve_inverse, solve_inverse_all,
                                   solve_inverse_batch, solve_inverse_batch_all,
                                   solve_inverse_checked, UnreachableError)

GEOMETRIES = {name: load_geometry(name)
              for name in ('paper_example', 'sorting_cell', 'sorting_cell_as_printed')}
SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much])


def test_printed_cell_pose_of_another_assembly_mode(printed) -> None:
    """-45 deg at z = 0.7 m: real joints, but another assembly mode; the error names it."""
    pose = Pose(0.0, 0.7, -0.785398)
    joints = solve_inverse(printed, pose)                         # real in the working mode
    assert solve_forward(printed, joints).beta == pytest.approx(0.0667, abs=5e-5)
    with pytest.raises(AssemblyModeError) as caught:
        solve_inverse_checked(printed, pose)
    error = caught.value
    assert isinstance(error, UnreachableError)
    assert error.required_mode == AssemblyMode(1, -1, -1)         # C3 below B3: n = -1
    assert '(m=+1, n=-1, q=-1)' in str(error) and 'configured assembly mode' in str(error)
    back = solve_forward(printed, joints, error.required_mode)
    assert pose_distance(printed, back, pose) <= MODE_ROUND_TRIP_TOLERANCE


def test_paper_example_pose_below_the_rail_blocks(paper) -> None:
    """{0, 0, 0} is below B2 (m = -1): the configured m = +1 would end at z = 0.2 m."""
    pose = Pose(0.0, 0.0, 0.0)
    back = solve_forward(paper, solve_inverse(paper, pose))
    assert (back.z, back.beta) == pytest.approx((0.200, 0.6975), abs=5e-5)
    with pytest.raises(AssemblyModeError) as caught:
        solve_inverse_checked(paper, pose)
    assert caught.value.required_mode.m == -1
    assert f'(m={caught.value.required_mode.m:+d}' in str(caught.value)


def test_accepts_the_named_poses_and_matches_solve_inverse(geometry) -> None:
    """For poses in both configured modes it returns exactly solve_inverse's joints."""
    for pose in geometry.named_poses.values():
        assert solve_inverse_checked(geometry, pose) == solve_inverse(geometry, pose)


def test_unreachable_stays_unreachable(paper) -> None:
    """No real root in the working mode: UnreachableError, not AssemblyModeError."""
    with pytest.raises(UnreachableError) as caught:
        solve_inverse_checked(paper, Pose(0.0, 0.6, 0.0))
    assert not isinstance(caught.value, AssemblyModeError) and 'Eq. (15)' in str(caught.value)


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@SETTINGS
@given(y=st.floats(-0.5, 0.5), z=st.floats(-0.6, 1.2), beta=st.floats(-1.4, 1.4))
def test_no_accepted_pose_fails_the_round_trip(name, y, z, beta) -> None:
    """Property: every accepted pose comes back through FK; every refusal names a true mode."""
    geometry = GEOMETRIES[name]
    pose = Pose(y, z, beta)
    try:
        joints = solve_inverse_checked(geometry, pose)
    except AssemblyModeError as error:
        joints = solve_inverse(geometry, pose)
        try:
            back = solve_forward(geometry, joints)
            assert pose_distance(geometry, back, pose) > MODE_ROUND_TRIP_TOLERANCE
        except UnreachableError:
            pass
        if error.required_mode is not None:
            assert error.required_mode != geometry.assembly_mode
            found = solve_forward(geometry, joints, error.required_mode)
            assert pose_distance(geometry, found, pose) <= MODE_ROUND_TRIP_TOLERANCE
        return
    except UnreachableError:
        assume(False)
    back = solve_forward(geometry, joints)
    assert pose_distance(geometry, back, pose) <= MODE_ROUND_TRIP_TOLERANCE
    assert joints == solve_inverse(geometry, pose)


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(y1=st.floats(-0.5, 0.5), reach2=st.floats(-0.99, 0.99), reach3=st.floats(-0.99, 0.99))
def test_no_configuration_of_the_configured_modes_is_refused(name, y1, reach2, reach3) -> None:
    """Property: a pose that FK of the configured mode gives for joints of both modes passes."""
    geometry = GEOMETRIES[name]
    joints = Joints(y1, y1 + 2 * geometry.l3 - reach2 * geometry.l4,
                    y1 + geometry.l3 - reach3 * geometry.l5)
    try:
        pose = solve_forward(geometry, joints)
        assume(identify_modes(geometry, joints, pose) == geometry.modes)
    except KinematicsError:
        assume(False)
    assert solve_inverse_checked(geometry, pose).as_array() == pytest.approx(
        joints.as_array(), abs=1e-6)


def test_the_required_mode_is_one_of_the_real_branches(printed) -> None:
    """required_mode is a real branch of the joints that gives the pose (table order)."""
    pose = Pose(0.0, 0.7, -0.785398)
    with pytest.raises(AssemblyModeError) as caught:
        solve_inverse_checked(printed, pose)
    joints = solve_inverse(printed, pose)
    matching = [solution.mode for solution in solve_forward_all(printed, joints)
                if solution.real and pose_distance(printed, solution.pose, pose) < 1e-6]
    assert matching[:1] == [caught.value.required_mode]


# ------------------------------------------------------------------ far outside the workspace

def test_coordinate_bound_scales_with_the_geometry(paper, cell) -> None:
    """10 x (largest stroke end + a + l1 + ... + l7): 30.2 m for paper_example, 50.1 m cell."""
    assert paper.coordinate_bound == pytest.approx(10 * (0.8 + 2.22))
    assert cell.coordinate_bound == pytest.approx(
        10 * (1.5 + 0.3 + 0.266 + 0.335 + 0.16 + 0.67 + 0.67 + 0.256 + cell.l7))


@pytest.mark.parametrize('pose', [Pose(1e17, 0.6, 0.0), Pose(0.0, -1e3, 0.0),
                                  Pose(0.0, 0.6, 7.0), Pose(0.0, 0.6, -1e9)], ids=str)
def test_poses_far_outside_are_refused(cell, pose) -> None:
    """IK (all of its forms) refuses them naming the bound; batch rows have no solution."""
    for solve in (solve_inverse, solve_inverse_all, solve_inverse_checked):
        with pytest.raises(InvalidInputError, match='far outside the workspace') as caught:
            solve(cell, pose)
        assert '50.0553 m' in str(caught.value) and '2 pi' in str(caught.value)
    rows = np.array([cell.named_poses['pick'].as_array(), pose.as_array()])
    joints, valid = solve_inverse_batch(cell, rows)
    assert valid.tolist() == [True, False] and np.isnan(joints[1]).all()
    assert joints[0] == pytest.approx(solve_inverse(cell, cell.named_poses['pick']).as_array())
    every, valid_all = solve_inverse_batch_all(cell, rows)
    assert not valid_all[1].any() and valid_all[0].any() and np.isnan(every[1]).all()


def test_joints_far_outside_are_refused(cell) -> None:
    """FK refuses a slider at 1e17 m; the batch marks it invalid; the bound itself passes."""
    far = Joints(-0.16, 1e17, -0.4)
    for solve in (solve_forward, solve_forward_all):
        with pytest.raises(InvalidInputError, match=r'\|y1\|, \|y2\|, \|y3\| must be at most'):
            solve(cell, far)
    inside = solve_inverse(cell, cell.named_poses['pick']).as_array()
    rows = np.array([inside, far.as_array()])
    poses, valid = solve_forward_batch(cell, rows)
    assert valid.tolist() == [True, False] and np.isnan(poses[1]).all()
    _, valid_all = solve_forward_batch_all(cell, rows)
    assert valid_all[0].any() and not valid_all[1].any()
    bound = cell.coordinate_bound
    with pytest.raises(UnreachableError):                  # at the bound: solved (no root)
        solve_forward(cell, Joints(bound, bound, bound - 1.0))
    assert solve_inverse(cell, Pose(bound - 1.0, 0.6, 0.0)).y1 == pytest.approx(
        bound - 1.0 - cell.l3)
