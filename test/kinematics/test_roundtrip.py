"""FK(IK(p)) == p and IK(FK(q)) == q in every mode, property-based, every shipped geometry.

The expected partner mode is computed here from the documented geometric meaning of each
sign (AssemblyMode, WorkingMode), so these tests also pin the branch conventions. Samples are
kept off the singularities on purpose (every margin above 1 mm or 1 mrad), where the closed
forms lose accuracy like any root near a double root. sorting_cell has B3 below B1 and B2
(b3_height = l0), the other two have it at l1.
"""

import math

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import pytest

from ppm_driver.kinematics import (AssemblyMode, identify_modes, Joints, KinematicsError,
                                   load_geometry, Pose, singularity_margins, solve_forward,
                                   solve_inverse, WorkingMode)

GEOMETRIES = {name: load_geometry(name)
              for name in ('paper_example', 'sorting_cell', 'sorting_cell_as_printed')}
TOLERANCE = 1e-9           # m and rad
MIN_MARGIN = 1e-3          # m (and rad for parallel_theta), away from every singularity
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much])
FRACTION = st.floats(0.02, 0.98)


def sign(value: float) -> int:
    """+1 for positive values, -1 otherwise."""
    return 1 if value > 0 else -1


def loop_points(geometry, pose: Pose, w: int):
    """Return (zc3, x_f, z_f) of a pose for the C3 branch ``w`` (Eq. (17))."""
    x_f = geometry.a - geometry.l7 * math.cos(pose.beta)
    z_f = pose.z + geometry.l7 * math.sin(pose.beta)
    root = math.sqrt(geometry.l6 ** 2 - (x_f + geometry.a) ** 2)
    return z_f + w * root, x_f, z_f


def expected_assembly_mode(geometry, pose: Pose, z_c3: float, x_f: float,
                           z_f: float) -> AssemblyMode:
    """Assembly mode from its documented meaning: m, n by heights; q by F above line E-C3."""
    # Line E = (a, z) to C3 = (-a, zc3) in the x-z plane, evaluated at x_f.
    z_line = pose.z + (z_c3 - pose.z) * (geometry.a - x_f) / (2 * geometry.a)
    return AssemblyMode(sign(pose.z - geometry.l1), sign(z_c3 - geometry.b3_height),
                        -1 if z_f > z_line else 1)


def clear_of_singularities(geometry, joints: Joints, pose: Pose) -> bool:
    """Return whether every margin but the stroke is above MIN_MARGIN."""
    margins = singularity_margins(geometry, joints, pose).as_dict()
    margins.pop('stroke')
    return min(margins.values()) > MIN_MARGIN


def beta_limit(geometry) -> float:
    """Largest |beta| for which link C3F reaches the rail plane x = -a (Eq. (17))."""
    return math.acos(max(-1.0, (2 * geometry.a - geometry.l6) / geometry.l7))


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@pytest.mark.parametrize('mode', WorkingMode.all(), ids=str)
@SETTINGS
@given(y=st.floats(-0.5, 0.5), height=FRACTION, below=st.booleans(), tilt=st.floats(-1, 1))
def test_forward_of_inverse_is_identity(name, mode, y, height, below, tilt) -> None:
    """Every working mode: FK of IK(p), in the assembly mode p actually has, gives p back."""
    geometry = GEOMETRIES[name]
    reach = min(geometry.l4, 2 * geometry.l2)
    pose = Pose(y, geometry.l1 + (-1 if below else 1) * height * reach,
                tilt * beta_limit(geometry))
    try:
        joints = solve_inverse(geometry, pose, mode)
    except KinematicsError:
        assume(False)
    assume(clear_of_singularities(geometry, joints, pose))
    assembly = expected_assembly_mode(geometry, pose, *loop_points(geometry, pose, mode.w))
    back = solve_forward(geometry, joints, assembly)
    assert back.y == pytest.approx(pose.y, abs=TOLERANCE)
    assert back.z == pytest.approx(pose.z, abs=TOLERANCE)
    assert back.beta == pytest.approx(pose.beta, abs=TOLERANCE)
    assert identify_modes(geometry, joints, pose) == (assembly, mode)
    # The documented meaning of the working mode's signs.
    z_c3, _, z_f = loop_points(geometry, pose, mode.w)
    assert mode == WorkingMode(sign(joints.y2 - pose.y - geometry.l3), sign(z_c3 - z_f),
                               sign(joints.y3 - pose.y))


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@pytest.mark.parametrize('mode', AssemblyMode.all(), ids=str)
@SETTINGS
@given(y1=st.floats(-0.5, 0.5), reach2=st.floats(-0.98, 0.98), reach3=st.floats(-0.98, 0.98))
def test_inverse_of_forward_is_identity(name, mode, y1, reach2, reach3) -> None:
    """Every assembly mode: IK of FK(q), in the working mode q actually has, gives q back."""
    geometry = GEOMETRIES[name]
    y = y1 + geometry.l3
    joints = Joints(y1, y1 + 2 * geometry.l3 - reach2 * geometry.l4, y - reach3 * geometry.l5)
    try:
        pose = solve_forward(geometry, joints, mode)
    except KinematicsError:
        assume(False)
    assume(clear_of_singularities(geometry, joints, pose))
    z_c3 = geometry.b3_height + mode.n * math.sqrt(geometry.l5 ** 2 - (y - joints.y3) ** 2)
    z_f = pose.z + geometry.l7 * math.sin(pose.beta)
    working = WorkingMode(sign(joints.y2 - y - geometry.l3), sign(z_c3 - z_f),
                          sign(joints.y3 - y))
    back = solve_inverse(geometry, pose, working)
    for value, expected in zip(back.as_array(), joints.as_array()):
        assert value == pytest.approx(expected, abs=TOLERANCE)
    assert identify_modes(geometry, joints, pose) == (mode, working)
    # The documented meaning of the assembly mode's signs.
    x_f = geometry.a - geometry.l7 * math.cos(pose.beta)
    assert mode == expected_assembly_mode(geometry, pose, z_c3, x_f, z_f)
