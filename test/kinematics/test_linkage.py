"""linkage_points and rail_segments: the mechanism's points, checked link by link.

The expected lengths are Section 4's (A_iB_i = l1, A3B3 = b3_height, B1C1 = C1D = l2,
DE = EC2 = l3, B2C2 = l4, B3C3 = l5, C3F = l6, EF = l7), written here from the geometry's
fields, not from the module's list of links. Configurations are sampled in the configured modes
of every shipped geometry (solve_inverse_checked) and kept off the singularities on purpose
(every margin but the stroke above 1 mm or 1 mrad), so the knee's side and the modes' signs are
well defined.
"""

import dataclasses
import math

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from ppm_driver.kinematics import (InvalidInputError, Joints, KinematicsError, linkage_points,
                                   LINKS, load_geometry, Pose, rail_segments,
                                   singularity_margins, solve_inverse_all,
                                   solve_inverse_checked)

GEOMETRIES = {name: load_geometry(name)
              for name in ('paper_example', 'sorting_cell', 'sorting_cell_as_printed')}
TOLERANCE = 1e-9           # [m] an exact configuration: lengths hold to rounding
MIN_MARGIN = 1e-3          # [m] (and rad for parallel_theta) away from every singularity
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much])
POINT_NAMES = {'A1', 'A2', 'A3', 'B1', 'B2', 'B3', 'C1', 'D', 'E', 'C2', 'F', 'C3'}


def expected_lengths(geometry) -> dict:
    """Return {(point, point): length [m]} of every link, from Section 4's parameters."""
    g = geometry
    return {('A1', 'B1'): g.l1, ('A2', 'B2'): g.l1, ('A3', 'B3'): g.b3_height,
            ('B1', 'C1'): g.l2, ('C1', 'D'): g.l2, ('D', 'E'): g.l3, ('E', 'C2'): g.l3,
            ('B2', 'C2'): g.l4, ('B3', 'C3'): g.l5, ('C3', 'F'): g.l6, ('E', 'F'): g.l7}


def distance(points: dict, first: str, second: str) -> float:
    """Return the distance [m] between two named points."""
    return float(np.linalg.norm(points[first] - points[second]))


def sign(value: float) -> int:
    """+1 for positive values, -1 otherwise."""
    return 1 if value > 0 else -1


def clear_of_singularities(geometry, joints: Joints, pose: Pose) -> bool:
    """Return whether every margin but the stroke is above MIN_MARGIN."""
    margins = singularity_margins(geometry, joints, pose).as_dict()
    margins.pop('stroke')
    return min(margins.values()) > MIN_MARGIN


def configured_configuration(geometry, y: float, height: float, tilt: float):
    """Return (joints, pose) of a sampled pose in both configured modes, or reject the sample."""
    reach = min(geometry.l4, 2 * geometry.l2)
    sign_m = geometry.assembly_mode.m
    pose = Pose(y, geometry.l1 + sign_m * height * reach, tilt)
    try:
        joints = solve_inverse_checked(geometry, pose)
    except KinematicsError:
        assume(False)
    assume(clear_of_singularities(geometry, joints, pose))
    return joints, pose


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@SETTINGS
@given(y=st.floats(-0.5, 0.5), height=st.floats(0.02, 0.98), tilt=st.floats(-1.2, 1.2))
def test_every_link_has_its_length(name, y, height, tilt) -> None:
    """A_iB_i, B1C1 = C1D = l2, DE = EC2 = l3, B2C2 = l4, B3C3 = l5, C3F = l6, EF = l7."""
    geometry = GEOMETRIES[name]
    joints, pose = configured_configuration(geometry, y, height, tilt)
    points = linkage_points(geometry, joints, pose)
    assert set(points) == POINT_NAMES
    assert all(point.shape == (3,) for point in points.values())
    for (first, second), length in expected_lengths(geometry).items():
        assert distance(points, first, second) == pytest.approx(length, abs=TOLERANCE), (
            f'{first}{second}')


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@SETTINGS
@given(y=st.floats(-0.5, 0.5), height=st.floats(0.02, 0.98), tilt=st.floats(-1.2, 1.2))
def test_points_are_where_section_4_puts_them(name, y, height, tilt) -> None:
    """Rails, blocks, the horizontal bar D-E-C2, E and F of the pose, the knee outside."""
    geometry = GEOMETRIES[name]
    a = geometry.a
    joints, pose = configured_configuration(geometry, y, height, tilt)
    p = linkage_points(geometry, joints, pose)
    # Sliders on their rails (z = 0), chains A and B at x = +a, loop II at x = -a.
    assert p['A1'].tolist() == [a, joints.y1, 0.0]
    assert p['A2'].tolist() == [a, joints.y2, 0.0]
    assert p['A3'].tolist() == [-a, joints.y3, 0.0]
    assert all(p[point][0] == a for point in ('B1', 'B2', 'D', 'E', 'C2'))
    assert p['B3'][0] == p['C3'][0] == -a
    # The blocks stand upright; B3 at b3_height (below B1 and B2 in sorting_cell).
    assert p['B1'][2] == p['B2'][2] == geometry.l1
    assert p['B3'][2] == geometry.b3_height
    assert p['B3'][1] == joints.y3
    # D, E, C2 collinear and horizontal, E in the middle; E is the pose.
    assert p['D'][2] == p['E'][2] == p['C2'][2] == pose.z
    assert p['D'][1] < p['E'][1] < p['C2'][1]
    assert p['E'].tolist() == [a, pose.y, pose.z]
    # The bar EF is tilted by beta about the y axis through E; F and C3 at y.
    assert p['F'][1] == p['C3'][1] == pose.y
    tilt_of_bar = math.atan2(p['F'][2] - p['E'][2], p['E'][0] - p['F'][0])
    assert tilt_of_bar == pytest.approx(pose.beta, abs=TOLERANCE)
    # The knee: in the plane y = y1, outside the rails, sqrt(l2^2 - ((z - l1) / 2)^2) out.
    assert p['C1'][1] == pytest.approx(joints.y1, abs=TOLERANCE)
    assert p['C1'][2] == pytest.approx((geometry.l1 + pose.z) / 2, abs=TOLERANCE)
    knee_out = math.sqrt(geometry.l2 ** 2 - ((pose.z - geometry.l1) / 2) ** 2)
    assert p['C1'][0] - a == pytest.approx(knee_out, abs=TOLERANCE)
    assert p['C1'][0] > a


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@SETTINGS
@given(y=st.floats(-0.5, 0.5), height=st.floats(0.02, 0.98), tilt=st.floats(-1.2, 1.2))
def test_points_show_the_configured_modes(name, y, height, tilt) -> None:
    """The signs m, n, q, u, w, v read off the points are the geometry's configured modes."""
    geometry = GEOMETRIES[name]
    joints, pose = configured_configuration(geometry, y, height, tilt)
    p = linkage_points(geometry, joints, pose)
    e, f, c3 = p['E'], p['F'], p['C3']
    z_line_at_f = e[2] + (c3[2] - e[2]) * (e[0] - f[0]) / (e[0] - c3[0])   # line E-C3 at F
    read_off = {'m': sign(e[2] - p['B2'][2]),                  # E above B2
                'n': sign(c3[2] - p['B3'][2]),                 # C3 above B3
                'q': -1 if f[2] > z_line_at_f else 1,          # F above the line E-C3
                'u': sign(p['B2'][1] - p['C2'][1]),            # B2 beyond C2 along y
                'w': sign(c3[2] - f[2]),                       # C3 above F
                'v': sign(p['B3'][1] - e[1])}                  # B3 beyond E along y
    configured = {**geometry.assembly_mode.as_dict(), **geometry.working_mode.as_dict()}
    assert read_off == configured


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
def test_every_working_mode_keeps_the_links(name) -> None:
    """Joints of every real working mode of the named poses: lengths hold, u, w, v show."""
    geometry = GEOMETRIES[name]
    checked = 0
    for pose in geometry.named_poses.values():
        for solution in solve_inverse_all(geometry, pose):
            if not solution.real:
                continue
            points = linkage_points(geometry, solution.joints, pose)
            for (first, second), length in expected_lengths(geometry).items():
                assert distance(points, first, second) == pytest.approx(length, abs=TOLERANCE)
            assert sign(points['B2'][1] - points['C2'][1]) == solution.mode.u
            assert sign(points['C3'][2] - points['F'][2]) == solution.mode.w
            assert sign(points['B3'][1] - points['E'][1]) == solution.mode.v
            checked += 1
    assert checked > 2 * len(geometry.named_poses)     # not only the configured mode


def test_the_papers_configuration(paper) -> None:
    """Tables 1 and 2 (mm, rounded to 0.01 mm): Section 4.1's points and Eq. (11)'s zc3."""
    y1, y2, y3, y, z, beta = -244.59, 303.32, -252.26, -84.59, 428.72, 0.3045
    points = linkage_points(paper, Joints(y1 / 1e3, y2 / 1e3, y3 / 1e3),
                            Pose(y / 1e3, z / 1e3, beta))
    z_c3 = 100.0 + math.sqrt(320.0 ** 2 - (y - y3) ** 2)                # Eq. (11), n = +1
    printed = {'A1': (300, y1, 0), 'B2': (300, y2, 100), 'B3': (-300, y3, 100),
               'D': (300, y1, z), 'E': (300, y, z), 'C2': (300, y1 + 320, z),
               'F': (300 - 500 * math.cos(beta), y, z + 500 * math.sin(beta)),
               'C3': (-300, y, z_c3)}
    for name, millimetres in printed.items():
        assert points[name] * 1e3 == pytest.approx(np.array(millimetres), abs=0.05), name
    assert distance(points, 'C3', 'F') == pytest.approx(0.240, abs=5e-5)    # l6


PERTURBATIONS = [('joints', 'y1', 0.01), ('joints', 'y2', 0.01), ('joints', 'y3', 0.01),
                 ('pose', 'y', 0.01), ('pose', 'z', 0.01), ('pose', 'beta', 0.05)]


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
@pytest.mark.parametrize('which, field, step', PERTURBATIONS)
def test_refuses_joints_and_pose_of_two_configurations(name, which, field, step) -> None:
    """One coordinate off by 1 cm (0.05 rad): InvalidInputError naming the open loop."""
    geometry = GEOMETRIES[name]
    for pose_name, pose in geometry.named_poses.items():
        joints = solve_inverse_checked(geometry, pose)
        if which == 'joints':
            joints = dataclasses.replace(joints, **{field: getattr(joints, field) + step})
        else:
            pose = dataclasses.replace(pose, **{field: getattr(pose, field) + step})
        with pytest.raises(InvalidInputError, match='not one configuration') as caught:
            linkage_points(geometry, joints, pose)
        assert any(loop in str(caught.value) for loop in ('Eq. (9)', 'B2C2', 'B3C3', 'C3F',
                                                          '2 l2')), pose_name


def test_refuses_what_is_not_joints_and_a_pose(cell) -> None:
    """Tuples, or joints and pose swapped, are refused before anything is placed."""
    pose = cell.named_poses['pick']
    joints = solve_inverse_checked(cell, pose)
    for bad in ((tuple(joints.as_array()), pose), (joints, tuple(pose.as_array())),
                (pose, joints)):
        with pytest.raises(InvalidInputError, match='need Joints and a Pose'):
            linkage_points(cell, *bad)


def test_links_join_every_point_once() -> None:
    """LINKS joins all twelve points, into one connected mechanism, each link once."""
    assert len(set(map(frozenset, LINKS))) == len(LINKS) == 11
    joined = {name for link in LINKS for name in link}
    assert joined == POINT_NAMES
    reached, frontier = set(), {'A1'}
    while frontier:
        reached |= frontier
        frontier = {name for link in LINKS if set(link) & reached for name in link} - reached
    assert reached == POINT_NAMES
    every_length = expected_lengths(GEOMETRIES['paper_example'])
    assert set(map(frozenset, LINKS)) == set(map(frozenset, every_length))


@pytest.mark.parametrize('name', sorted(GEOMETRIES))
def test_rails_carry_every_slider_over_its_stroke(name) -> None:
    """Rail x = +a spans the strokes of sliders 1 and 2, rail x = -a that of slider 3; z = 0."""
    geometry = GEOMETRIES[name]
    (right_start, right_end), (left_start, left_end) = rail_segments(geometry)
    a = geometry.a
    strokes = geometry.joint_limits
    assert right_start.tolist() == [a, min(strokes[0][0], strokes[1][0]), 0.0]
    assert right_end.tolist() == [a, max(strokes[0][1], strokes[1][1]), 0.0]
    assert left_start.tolist() == [-a, strokes[2][0], 0.0]
    assert left_end.tolist() == [-a, strokes[2][1], 0.0]
