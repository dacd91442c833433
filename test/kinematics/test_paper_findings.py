"""The checkable notes of docs/paper_findings.md, asserted against the paper's own numbers.

Each test recomputes a figure of the paper (or of our reading of it) from the equations, with
code written here, and compares it with what the paper prints.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve

from ppm_driver.kinematics import (AssemblyMode, jacobians, Joints, load_geometry, Pose,
                                   singularity_margins, solve_forward, solve_forward_all,
                                   solve_inverse, solve_inverse_all)
from ppm_driver.kinematics.sorting_check import c3_budget
from ppm_driver.kinematics.workspace import evaluate_poses, LEVEL_OK

MM = 1e-3
A, L7 = 300.0, 2 * 300.0 * math.sqrt(2)      # Table 3 [mm]: a and l7 = 2a sqrt(2)
TASK = math.pi / 4                            # the +/-45 deg drop


def sin_theta(beta: float, l6: float, w: int = -1) -> float:
    """Return sin(theta), theta the angle E-F-C3, at tilt beta for C3F = l6 [mm] (Eq. (20))."""
    across = 2 * A - L7 * math.cos(beta)
    if across * across > l6 * l6:
        return -1.0
    drop = w * math.sqrt(l6 * l6 - across * across)             # zc3 - zF
    cross = L7 * math.cos(beta) * drop - L7 * math.sin(beta) * across   # FE x FC3
    return abs(cross) / (L7 * l6)


def smallest_sin_theta(l6: float, samples: int = 4001):
    """Return (min sin(theta), the beta [rad] of it) over beta in [-45, +45] deg."""
    betas = np.linspace(-TASK, TASK, samples)
    values = [sin_theta(beta, l6) for beta in betas]
    index = int(np.argmin(values))
    return values[index], float(betas[index])


def test_table2_comes_from_table1s_unrounded_z(paper) -> None:
    """Table 2's printed digits come from z = 428.7203 (FK of Table 1), beta = 0.3045."""
    z = solve_forward(paper, Joints(-0.24459, 0.30332, -0.25226)).z
    assert z / MM == pytest.approx(428.7203, abs=5e-5) and z != pytest.approx(0.42872, abs=1e-8)
    printed = {(1, -1, 1): (303.3200, 83.0989), (1, -1, -1): (303.3200, -252.2789),
               (-1, -1, 1): (-152.5000, 83.0989), (-1, -1, -1): (-152.5000, -252.2789)}
    for solution in solve_inverse_all(paper, Pose(-0.08459, z, 0.3045)):
        key = (solution.mode.u, solution.mode.w, solution.mode.v)
        if key in printed:
            assert solution.real
            y2, y3 = printed[key]
            assert round(solution.joints.y2 / MM, 4) == y2        # every printed digit
            assert round(solution.joints.y3 / MM, 4) == y3
    rounded = solve_inverse(paper, Pose(-0.08459, 0.42872, 0.3045))   # the caption's z
    assert round(rounded.y3 / MM, 4) == -252.2794


def test_eq22_is_sin_theta_at_least_one_fifth() -> None:
    """sin(theta) >= 1/5 with w = -1 gives Eq. (23)'s l6 = 255.885 at beta = +0.0854.

    theta >= 0.2 rad (as the text before Eq. (22) says) would give l6 = 255.78 instead.
    """
    l6 = brentq(lambda length: smallest_sin_theta(length)[0] - 0.2, 250.0, 300.0, xtol=1e-9)
    assert l6 == pytest.approx(255.8846, abs=1e-3)
    assert smallest_sin_theta(l6, 40001)[1] == pytest.approx(0.0854, abs=5e-4)
    by_angle = brentq(lambda length: smallest_sin_theta(length)[0] - math.sin(0.2), 250, 300)
    assert by_angle == pytest.approx(255.78, abs=0.01)
    assert math.asin(0.2) == pytest.approx(0.2014, abs=5e-5)


def printed_polynomial(t: float, l6: float) -> float:
    """Evaluate the polynomial in tan(beta/2) and l6 printed before Eq. (23), term by term."""
    return (36 * t**8 * l6**4 - 156 * t**6 * l6**4 - 36000 * l6**3 * t**7
            - 81000000 * t**8 * l6**2 + 241 * t**4 * l6**4 + 42000 * t**5 * l6**3
            + 220500000 * t**6 * l6**2 - 13500000000 * l6 * t**7 + 5062500000000 * t**8
            - 156 * t**2 * l6**4 + 42000 * t**3 * l6**3 - 225000000 * l6**2 * t**4
            + 67500000000 * t**5 * l6 - 60750000000000 * t**6 + 36 * l6**4
            - 36000 * l6**3 * t + 220500000 * l6**2 * t**2 + 67500000000 * t**3 * l6
            + 192375000000000 * t**4 - 81000000 * l6**2 - 13500000000 * l6 * t
            - 60750000000000 * t**2 + 5062500000000)


def test_printed_polynomial_peaks_at_negative_beta() -> None:
    """The polynomial's l6 root (one in 100..400 mm) peaks at beta = -0.0854, Eq. (23) +0.0854."""
    def root(beta: float) -> float:
        return brentq(lambda l6: printed_polynomial(math.tan(beta / 2), l6), 100.0, 400.0)
    betas = np.linspace(-0.2, 0.2, 801)
    roots = np.array([root(beta) for beta in betas])
    peak = int(np.argmax(roots))
    assert betas[peak] == pytest.approx(-0.0854, abs=1e-3)
    assert roots[peak] == pytest.approx(255.885, abs=5e-3)
    assert root(0.0854) < 250.0                                  # at +0.0854 far below


def test_f11_is_constant_and_m_changes_at_f22_zero(paper) -> None:
    """Section 5 a): f11 = 2 l3 never vanishes; the m branches meet where f22 = 2(z - l1) = 0."""
    for name in ('pick', 'chute_left', 'chute_right', 'home'):
        pose = paper.named_poses[name]
        parallel, _ = jacobians(paper, solve_inverse(paper, pose), pose)
        assert parallel[0, 0] == pytest.approx(2 * paper.l3, abs=1e-15)
    level = solve_inverse(paper, Pose(0.0, paper.l1, 0.3))       # E level with B2: f22 = 0
    poses = {solution.mode: solution.pose for solution in solve_forward_all(paper, level)}
    top, bottom = poses[AssemblyMode(1, 1, -1)], poses[AssemblyMode(-1, 1, -1)]
    assert top.z == pytest.approx(bottom.z, abs=1e-9) and top.beta == pytest.approx(bottom.beta)
    near = solve_inverse(paper, Pose(0.0, paper.l1 + 0.05, 0.3))
    poses = {solution.mode: solution.pose for solution in solve_forward_all(paper, near)}
    assert poses[AssemblyMode(1, 1, -1)].z - poses[AssemblyMode(-1, 1, -1)].z == \
        pytest.approx(0.1, abs=1e-9)


def test_the_offset_is_what_the_dimensioning_asks_for() -> None:
    """Eqs. (24)-(27) give each leg 599.76 mm; the task needs zc3 - z over 1200 mm around -l6."""
    travel = 2 * 335.0 * (math.cos(0.1) - math.sin(0.1))         # Eq. (24), l2 = 335
    assert travel == pytest.approx(599.76, abs=0.01)
    assert 670.0 * (math.cos(0.1) - math.sin(0.1)) == pytest.approx(travel)   # Eq. (26)
    needed = [L7 * math.sin(beta) - math.sqrt(256.0**2 - (2 * A - L7 * math.cos(beta))**2)
              for beta in (-TASK, TASK)]
    assert needed == pytest.approx([-856.0, 344.0], abs=1e-9)
    assert (needed[0] + needed[1]) / 2 == pytest.approx(-256.0)              # -l6
    printed, cell = load_geometry('sorting_cell_as_printed'), load_geometry('sorting_cell')
    assert (cell.l1 - cell.b3_height) / MM == pytest.approx(256.0)           # B3 l6 lower
    for geometry, fits in ((printed, False), (cell, True)):
        low, high = c3_budget(geometry)
        assert (low < needed[0] * MM and needed[1] * MM < high) is fits


def test_section6_slider_travels_need_the_offset() -> None:
    """y2 = 593.5 and y3 = 611.5 mm of travel from -45 to +45 deg exist only with B3 at l0."""
    cell = load_geometry('sorting_cell')
    l1, h3, l4, l5 = (value / MM for value in (cell.l1, cell.b3_height, cell.l4, cell.l5))
    offset = {sign: L7 * math.sin(sign * TASK) - 256.0 for sign in (-1, 1)}   # zc3 - z

    def travels(heights):
        low, high = heights                                  # z at -45 and at +45 deg [mm]
        return [math.sqrt(l4**2 - (high - l1)**2) - math.sqrt(l4**2 - (low - l1)**2) - 593.5,
                math.sqrt(l5**2 - (low + offset[-1] - h3)**2)
                - math.sqrt(l5**2 - (high + offset[1] - h3)**2) - 611.5]
    heights, info, found, _ = fsolve(travels, [932.0, 334.0], full_output=True)
    assert found == 1 and np.abs(info['fvec']).max() < 1e-6
    for z, beta in zip(heights, (-TASK, TASK)):              # a real configuration each
        pose = Pose(0.0, z * MM, beta)
        joints = solve_inverse(cell, pose)
        assert solve_forward(cell, joints).as_array() == pytest.approx(pose.as_array())
    assert heights == pytest.approx([932.0, 333.7], abs=0.1)
    printed = load_geometry('sorting_cell_as_printed')      # B3 at l1: no height at -45 deg
    assert offset[-1] * MM < c3_budget(printed)[0]


def test_largest_negative_tilt_of_the_printed_cell(printed) -> None:
    """With every margin above its warn threshold, Table 3 as printed tilts to -28.2 deg."""
    betas = np.radians(np.arange(-32.0, -24.0, 0.05))
    heights = np.linspace(0.80, 0.95, 601)
    grid_beta, grid_z = np.meshgrid(betas, heights)
    evaluation = evaluate_poses(printed, np.column_stack(
        [np.zeros(grid_beta.size), grid_z.ravel(), grid_beta.ravel()]))
    ok = (evaluation.level == LEVEL_OK).reshape(grid_beta.shape)
    column = int(np.flatnonzero(ok.any(axis=0))[0])
    assert math.degrees(betas[column]) == pytest.approx(-28.2, abs=0.06)
    assert heights[ok[:, column]].mean() == pytest.approx(0.906, abs=0.002)
    assert printed.named_poses['chute_right'].beta > betas[column]     # -0.45 rad is inside


def test_c3_level_with_b3_lets_the_platform_tilt(cell) -> None:
    """Parallel singularity parallel_leg3: sliders locked, the platform tilts 1/l7 rad per m.

    At beta = 0 with C3 level with B3, raising C3 by d (leg B3C3 horizontal: y3 moves only by
    d^2 / (2 l5)) turns the platform by d / l7 = 1.18 mrad per mm. The paper's f31 and g33
    divide by sqrt(l5^2 - (y - y3)^2) = 0 there, while its f11, f22 and f33 stay non-zero; our
    row 3 (multiplied by zc3 - h3) makes det A = 0.
    """
    drop = math.sqrt(cell.l6**2 - (2 * cell.a - cell.l7)**2)    # zF - zc3 at beta = 0, w = -1
    pose = Pose(0.0, cell.b3_height + drop, 0.0)                # zc3 = h3
    joints = solve_inverse(cell, pose)
    assert singularity_margins(cell, joints, pose).parallel_leg3 == pytest.approx(0.0, abs=1e-12)
    parallel, _ = jacobians(cell, joints, pose)
    assert parallel[2, 2] == pytest.approx(0.0, abs=1e-12)     # det A = f11 f22 f33 = 0
    paper_f33 = -2 * cell.l7 * (cell.b3_height - pose.z)        # Section 5's f33 at beta = 0
    paper_det = 2 * cell.l3 * 2 * (pose.z - cell.l1) * paper_f33
    assert abs(paper_det) > 1e-3                                # the paper sees no singularity
    assert cell.l5**2 - (pose.y - joints.y3)**2 == pytest.approx(0.0, abs=1e-12)  # its pole
    for rise in (1e-5, 1e-4):
        beta = brentq(lambda b: (2 * cell.a - cell.l7 * math.cos(b))**2
                      + (pose.z + cell.l7 * math.sin(b) - cell.b3_height - rise)**2
                      - cell.l6**2, -0.1, 0.1)                  # C3F = l6 with C3 raised
        assert beta / rise == pytest.approx(1 / cell.l7, rel=2 * rise / drop)
        slider_shift = cell.l5 - math.sqrt(cell.l5**2 - rise**2)   # y3 for the raised C3
        assert slider_shift == pytest.approx(rise**2 / (2 * cell.l5), rel=1e-6)
    assert MM / cell.l7 == pytest.approx(1.18e-3, abs=5e-6)     # rad per mm
