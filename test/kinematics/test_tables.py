"""Tables 1 and 2 of the paper reproduced from its inputs (Section 4.3).

The paper's inputs are rounded to 0.01 mm. Table 1 (direct kinematics) comes out to the printed
digits. In Table 2 (inverse kinematics) y3 = 83.0989 / -252.2789 are printed, while the
printed inputs give 83.0994 / -252.2794 (0.5 um off, the inputs' rounding; FINDINGS.md), so
Table 2 is asserted to 1e-3 mm, and the exact values from the inputs are asserted separately
against an independent evaluation of the loop-closure equations.
"""

import cmath
import math

import pytest

from ppm_driver.kinematics import (AssemblyMode, identify_modes, Joints, Pose, solve_forward,
                                   solve_forward_all, solve_inverse, solve_inverse_all,
                                   WorkingMode)

TABLE1_JOINTS = (-244.59, 303.32, -252.26)
TABLE2_POSE = (-84.59, 428.72, 0.3045)

#: Table 1 as printed: (y, z, beta) of each assembly mode, None for the imaginary ones.
TABLE1 = [(-84.59, 428.7203, 0.3045), (-84.59, 428.7203, -0.4912), None, None, None, None,
          (-84.59, -228.7203, 0.4912), (-84.59, -228.7203, -0.3045)]
#: Table 1's imaginary betas, rows 3-6.
TABLE1_COMPLEX_BETA = [complex(-0.7865, 0.3873), complex(-0.7865, -0.3873),
                       complex(0.7865, 0.3873), complex(0.7865, -0.3873)]
#: Table 2 as printed: (y1, y2, y3) of each working mode, None for the imaginary ones.
TABLE2 = [None, None, (-244.59, 303.32, 83.0989), (-244.59, 303.32, -252.2789), None, None,
          (-244.59, -152.5, 83.0989), (-244.59, -152.5, -252.2789)]

MM = 1e-3                  # one millimetre in metres (the tables are in mm)
LENGTH_TOL = 1e-3 * MM     # 1e-3 mm
ANGLE_TOL = 1e-4           # rad; the table prints 4 decimals (rounding error <= 5e-5)


def table1_joints() -> Joints:
    """Table 1's slider positions in metres."""
    return Joints(*(value * MM for value in TABLE1_JOINTS))


def table2_pose() -> Pose:
    """Table 2's pose in SI units."""
    return Pose(TABLE2_POSE[0] * MM, TABLE2_POSE[1] * MM, TABLE2_POSE[2])


def test_table1_assembly_modes(paper) -> None:
    """All 8 direct solutions match Table 1; rows 3-6 are the imaginary ones."""
    solutions = solve_forward_all(paper, table1_joints())
    assert [s.mode for s in solutions] == list(AssemblyMode.all())
    assert [s.real for s in solutions] == [row is not None for row in TABLE1]
    for solution, row in zip(solutions, TABLE1):
        if row is None:
            assert solution.pose is None and 'Eq. (12)' in solution.reason
            continue
        assert solution.pose.y == pytest.approx(row[0] * MM, abs=LENGTH_TOL)
        assert solution.pose.z == pytest.approx(row[1] * MM, abs=LENGTH_TOL)
        assert solution.pose.beta == pytest.approx(row[2], abs=ANGLE_TOL)


def test_table1_imaginary_betas_follow_eq12(paper) -> None:
    """Rows 3-6: Eq. (12) evaluated in complex numbers gives Table 1's imaginary betas."""
    k = paper
    y = TABLE1_JOINTS[0] * MM + k.l3
    root_z = math.sqrt(k.l4 ** 2 - (TABLE1_JOINTS[0] * MM + 2 * k.l3 - TABLE1_JOINTS[1] * MM) ** 2)
    root_c3 = math.sqrt(k.l5 ** 2 - (y - TABLE1_JOINTS[2] * MM) ** 2)
    computed = []
    for mode in AssemblyMode.all()[2:6]:
        dz = (k.l1 + mode.m * root_z) - (k.l1 + mode.n * root_c3)
        a_coef, b_coef = 2 * dz * k.l7, -4 * k.a * k.l7
        c_coef = k.l6 ** 2 - 4 * k.a ** 2 - k.l7 ** 2 - dz ** 2
        root = cmath.sqrt(a_coef ** 2 + b_coef ** 2 - c_coef ** 2)
        computed.append(2 * cmath.atan((a_coef + mode.q * root) / (b_coef + c_coef)))
    for value, printed in zip(computed, TABLE1_COMPLEX_BETA):
        assert abs(value.real - printed.real) < ANGLE_TOL
        assert abs(abs(value.imag) - abs(printed.imag)) < ANGLE_TOL
    assert sorted(round(v.imag, 4) for v in computed) == sorted(
        round(v.imag, 4) for v in TABLE1_COMPLEX_BETA)


def test_table2_working_modes(paper) -> None:
    """All 8 inverse solutions match Table 2 to 1e-3 mm; rows 1, 2, 5, 6 are imaginary."""
    solutions = solve_inverse_all(paper, table2_pose())
    assert [s.mode for s in solutions] == list(WorkingMode.all())
    assert [s.real for s in solutions] == [row is not None for row in TABLE2]
    for solution, row in zip(solutions, TABLE2):
        if row is None:
            assert solution.joints is None and 'Eq. (16)' in solution.reason
            continue
        for value, printed in zip(solution.joints.as_array(), row):
            assert value == pytest.approx(printed * MM, abs=LENGTH_TOL)


def test_table2_from_rounded_inputs_exactly(paper) -> None:
    """The y3 of Table 2 from the rounded inputs is 83.0994 / -252.2794 mm (not ...89).

    Independent check: F, C3 and B3 built from the pose and the solution close the loop
    C3F = l6 and B3C3 = l5 to 1e-12 m.
    """
    pose = table2_pose()
    for solution in solve_inverse_all(paper, pose):
        if not solution.real:
            continue
        y3 = solution.joints.y3
        assert y3 / MM == pytest.approx(83.0994 if solution.mode.v > 0 else -252.2794,
                                        abs=1e-4)
        x_f = paper.a - paper.l7 * math.cos(pose.beta)
        z_f = pose.z + paper.l7 * math.sin(pose.beta)
        z_c3 = z_f + solution.mode.w * math.sqrt(paper.l6 ** 2 - (x_f + paper.a) ** 2)
        assert math.hypot(x_f + paper.a, z_f - z_c3) == pytest.approx(paper.l6, abs=1e-12)
        assert math.hypot(pose.y - y3, z_c3 - paper.l1) == pytest.approx(paper.l5, abs=1e-12)


def test_table2_imaginary_y3(paper) -> None:
    """Rows 1, 2, 5, 6: Eq. (16) in complex numbers gives y3 = -84.59 +/- 605.3355i mm."""
    pose = table2_pose()
    z_f = pose.z + paper.l7 * math.sin(pose.beta)
    z_c3 = z_f + math.sqrt(paper.l6 ** 2 - (2 * paper.a - paper.l7 * math.cos(pose.beta)) ** 2)
    y3 = pose.y + cmath.sqrt(paper.l5 ** 2 - (z_c3 - paper.l1) ** 2)
    assert y3.real / MM == pytest.approx(-84.59, abs=1e-9)
    assert y3.imag / MM == pytest.approx(605.3355, abs=1e-3)


def test_starred_solutions_and_default_modes(paper) -> None:
    """The starred rows of Tables 1 and 2 are the configured modes; identify_modes finds them."""
    assert paper.assembly_mode == AssemblyMode(1, 1, -1)
    assert paper.working_mode == WorkingMode(1, -1, -1)
    pose = solve_forward(paper, table1_joints())
    assert pose.beta == pytest.approx(0.3045, abs=ANGLE_TOL)
    joints = solve_inverse(paper, table2_pose())
    assert joints.y3 == pytest.approx(-252.2789 * MM, abs=LENGTH_TOL)
    assert identify_modes(paper, table1_joints(), table2_pose()) == (
        AssemblyMode(1, 1, -1), WorkingMode(1, -1, -1))


def test_identify_modes_other_rows(paper) -> None:
    """Each real row of Table 2 is identified as its own working mode (with Table 1's FK)."""
    pose = table2_pose()
    for solution in solve_inverse_all(paper, pose):
        if solution.real:
            assembly, working = identify_modes(paper, solution.joints, pose)
            assert working == solution.mode
            assert assembly.m == 1    # z > l1 for every row of this pose
