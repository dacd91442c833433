"""Bad inputs (NaN, inf, text, wrong shapes or modes) give clear errors.

Unreachable poses name the equation that has no real root.
"""

import math

import numpy as np
import pytest

from ppm_driver.kinematics import (AssemblyMode, InvalidInputError, Joints, Pose, solve_forward,
                                   solve_forward_all, solve_forward_batch, solve_inverse,
                                   solve_inverse_all, solve_inverse_batch,
                                   solve_inverse_batch_all, UnreachableError, WorkingMode)

BAD_NUMBERS = [math.nan, math.inf, -math.inf, 'abc', None]


@pytest.mark.parametrize('bad', BAD_NUMBERS, ids=repr)
def test_pose_and_joints_refuse_bad_numbers(bad) -> None:
    """Pose and Joints are finite by construction."""
    with pytest.raises(InvalidInputError, match='Pose.z'):
        Pose(0.0, bad, 0.0)
    with pytest.raises(InvalidInputError, match='Joints.y3'):
        Joints(0.0, 0.0, bad)


def test_from_array_shapes() -> None:
    """from_array needs exactly 3 numbers; as_array round-trips."""
    assert Pose.from_array(np.array([1.0, 2.0, 3.0])) == Pose(1.0, 2.0, 3.0)
    assert Joints.from_array([1, 2, 3]).as_array().tolist() == [1.0, 2.0, 3.0]
    for bad in ([1.0, 2.0], [[1.0, 2.0, 3.0]], 'xyz', [1.0, 'a', 3.0]):
        with pytest.raises(InvalidInputError):
            Pose.from_array(bad)


def test_modes_refuse_other_values() -> None:
    """Mode signs must be +1 or -1."""
    for bad in (0, 2, True, 0.5, 'x'):
        with pytest.raises(InvalidInputError):
            WorkingMode(1, bad, -1)
        with pytest.raises(InvalidInputError):
            AssemblyMode(bad, 1, 1)
    assert len(set(WorkingMode.all())) == len(set(AssemblyMode.all())) == 8


def test_solvers_refuse_wrong_types(paper) -> None:
    """Non-Pose / non-Joints arguments and swapped mode types are refused."""
    with pytest.raises(InvalidInputError):
        solve_inverse(paper, (0.0, 0.4, 0.0))
    with pytest.raises(InvalidInputError):
        solve_inverse(paper, Pose(0.0, 0.4, 0.0), AssemblyMode(1, 1, 1))
    with pytest.raises(InvalidInputError):
        solve_forward(paper, [0.0, 0.1, 0.0])
    with pytest.raises(InvalidInputError):
        solve_inverse_all(paper, None)
    with pytest.raises(InvalidInputError):
        solve_forward_all(paper, None)


@pytest.mark.parametrize('pose, equation', [
    (Pose(0.0, 0.6, 0.0), 'Eq. (15)'),        # z - l1 > l4
    (Pose(0.0, 0.4, 1.2), 'Eq. (17)'),        # C3F cannot reach x = -a
    (Pose(0.0, 0.45, 0.7), 'Eq. (16)'),       # C3 out of reach of B3C3
])
def test_unreachable_inverse_names_equation(paper, pose, equation) -> None:
    """The error says which equation has no real root, and in which mode."""
    with pytest.raises(UnreachableError, match=r'u=\+1, w=-1, v=-1') as caught:
        solve_inverse(paper, pose)
    assert equation in str(caught.value)


def test_unreachable_forward_names_equation(paper) -> None:
    """Direct problem: Eq. (10), Eq. (11) and Eq. (12) failures are named."""
    with pytest.raises(UnreachableError, match=r'Eq\. \(10\)'):
        solve_forward(paper, Joints(0.0, 1.0, 0.0))
    with pytest.raises(UnreachableError, match=r'Eq\. \(11\)'):
        solve_forward(paper, Joints(0.0, 0.3, 0.9))
    with pytest.raises(UnreachableError, match=r'Eq\. \(12\).*m = \+1, n = -1'):
        solve_forward(paper, Joints(-0.24459, 0.30332, -0.25226), AssemblyMode(1, -1, -1))


def test_knee_limit_applies_to_both_solvers() -> None:
    """Chain A cannot close when |z - l1| > 2 l2 even if B2C2 = l4 could (a short knee)."""
    from ppm_driver.kinematics import Geometry, load_geometry
    paper = load_geometry('paper_example')
    fields = {name: getattr(paper, name) for name in
              ('a', 'l1', 'l3', 'l4', 'l5', 'l6', 'l7', 'joint_limits', 'assembly_mode',
               'working_mode', 'thresholds')}
    poses = {name: Pose(0.0, 0.3, 0.15) for name in ('home', 'pick', 'chute_left',
                                                     'chute_right')}
    short = Geometry(l2=0.15, named_poses=poses, **fields)
    with pytest.raises(UnreachableError, match='knee'):
        solve_inverse(short, Pose(0.0, 0.45, 0.15))
    joints = solve_inverse(paper, Pose(0.0, 0.45, 0.15))
    with pytest.raises(UnreachableError, match='knee'):
        solve_forward(short, joints)


def test_batch_inputs_are_checked(paper) -> None:
    """Batch solvers refuse non-finite rows (naming the row), wrong shapes and wrong modes."""
    poses = np.array([[0.0, 0.4, 0.1], [0.0, math.nan, 0.1]])
    with pytest.raises(InvalidInputError, match='row 1'):
        solve_inverse_batch(paper, poses)
    with pytest.raises(InvalidInputError, match='row 0'):
        solve_forward_batch(paper, [[math.inf, 0.0, 0.0]])
    for bad in (np.zeros((4, 2)), np.zeros(3), 'text', [[0.0, 'a', 0.0]]):
        with pytest.raises(InvalidInputError):
            solve_inverse_batch(paper, bad)
        with pytest.raises(InvalidInputError):
            solve_inverse_batch_all(paper, bad)
    with pytest.raises(InvalidInputError):
        solve_inverse_batch(paper, np.zeros((1, 3)), AssemblyMode(1, 1, 1))
    assert poses[1, 1] != poses[1, 1]        # the input was not modified (still NaN)


def test_batch_handles_empty_and_unreachable(paper) -> None:
    """Zero rows give zero rows; unreachable rows are NaN and not valid."""
    joints, valid = solve_inverse_batch(paper, np.zeros((0, 3)))
    assert joints.shape == (0, 3) and valid.shape == (0,)
    joints, valid = solve_inverse_batch(paper, [[0.0, 0.6, 0.0], [0.0, 0.4, 0.1]])
    assert valid.tolist() == [False, True] and np.isnan(joints[0]).all()
    assert joints[1] == pytest.approx(solve_inverse(paper, Pose(0.0, 0.4, 0.1)).as_array())
