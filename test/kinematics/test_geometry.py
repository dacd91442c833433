"""Geometry files: the shipped ones load, mm and m agree, and every validation rule bites.

Each bad file must raise GeometryError whose message names the file and the offending key.
"""

import copy
import dataclasses
import math

import numpy as np
import pytest
import yaml

from ppm_driver.config_paths import resolve_named_or_path
from ppm_driver.kinematics import (AssemblyMode, Geometry, GeometryError, load_geometry, Pose,
                                   solve_forward, solve_inverse, solve_inverse_checked,
                                   WorkingMode)


def shipped(name: str) -> dict:
    """Return the parsed YAML of a shipped geometry."""
    with open(resolve_named_or_path(name, 'geometry'), encoding='utf-8') as stream:
        return yaml.safe_load(stream)


def write(tmp_path, data, name: str = 'bad.yaml'):
    """Write a mapping as YAML and return its path."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


def test_paper_example_values(paper) -> None:
    """Section 4.3's lengths in metres, the starred modes and strokes of at least +/-600 mm."""
    assert (paper.a, paper.l1, paper.l2, paper.l3, paper.l4, paper.l5, paper.l6, paper.l7) == \
        pytest.approx((0.3, 0.1, 0.2, 0.16, 0.4, 0.32, 0.24, 0.5))
    assert paper.modes == (AssemblyMode(1, 1, -1), WorkingMode(1, -1, -1))
    assert all(lower <= -0.6 and upper >= 0.6 for lower, upper in paper.joint_limits)
    pick = paper.named_poses['pick']
    assert (pick.y, pick.z, pick.beta) == pytest.approx((-84.59e-3, 428.72e-3, 0.3045))
    assert paper.thresholds.reject.parallel_theta == 0.2
    assert paper.named_poses['chute_left'].beta > 0 > paper.named_poses['chute_right'].beta


def test_sorting_cell_values(cell, printed) -> None:
    """Table 3 with its relations l1 = l0 + l6, l5 = l4, l7 = 2a sqrt(2); B3 at l0 or at l1."""
    for geometry in (cell, printed):
        assert geometry.l1 == pytest.approx(0.010 + 0.256)
        assert geometry.l5 == geometry.l4 == pytest.approx(0.670)
        assert geometry.l7 == pytest.approx(2 * 0.3 * math.sqrt(2), abs=1e-15)
        assert (geometry.a, geometry.l2, geometry.l3, geometry.l6) == pytest.approx(
            (0.3, 0.335, 0.16, 0.256))
        assert geometry.named_poses['pick'].beta == 0.0
        assert geometry.named_poses['chute_left'].beta == pytest.approx(math.pi / 4)
    assert cell.b3_height == pytest.approx(0.010) and printed.b3_height == printed.l1
    assert cell.named_poses['chute_right'].beta == pytest.approx(-math.pi / 4)
    assert printed.named_poses['chute_right'].beta == -0.45
    assert cell.thresholds.reject.parallel_theta == pytest.approx(math.asin(0.2), abs=1e-4)
    assert cell.thresholds.reject.parallel_theta >= math.asin(0.2)    # Eq. (22)
    assert printed.thresholds.reject.parallel_theta == 0.2


def test_sorting_cell_destinations_stay_inside_the_drive_limits(cell) -> None:
    """Three chutes per side along the rail, each a named pose, sliders within +-1.40 m."""
    assert len(cell.destinations) == 6 and {'chute_left', 'chute_right'} <= set(
        cell.destinations)
    for side, sign in (('left', 1), ('right', -1)):
        poses = [cell.named_poses[name] for name in cell.destinations if side in name]
        assert len({pose.y for pose in poses}) == 3
        assert all(pose.beta == pytest.approx(sign * math.pi / 4) for pose in poses)
    for name, pose in cell.named_poses.items():
        joints = solve_inverse_checked(cell, pose)
        assert np.all(np.abs(joints.as_array()) <= 1.40), (name, joints)


def test_millimetres_and_metres_agree(tmp_path, paper) -> None:
    """The same geometry written in metres loads to the identical Geometry."""
    data = shipped('paper_example')
    metres = copy.deepcopy(data)
    metres['length_unit'] = 'm'
    metres['links'] = {key: value / 1000 for key, value in data['links'].items()}
    metres['joint_limits'] = {key: [v / 1000 for v in pair]
                              for key, pair in data['joint_limits'].items()}
    metres['named_poses'] = {name: {'y': p['y'] / 1000, 'z': p['z'] / 1000, 'beta': p['beta']}
                             for name, p in data['named_poses'].items()}
    for level in ('warn', 'reject'):
        metres['singularity_thresholds'][level] = {
            key: value if key == 'parallel_theta' else value / 1000
            for key, value in data['singularity_thresholds'][level].items()}
    loaded = load_geometry(str(write(tmp_path, metres, 'paper_example.yaml')))
    assert loaded.l4 == pytest.approx(paper.l4, rel=1e-15)
    assert loaded.thresholds.reject.knee == pytest.approx(paper.thresholds.reject.knee)
    assert loaded.named_poses['pick'].z == pytest.approx(paper.named_poses['pick'].z)
    assert sum(loaded.joint_limits, ()) == pytest.approx(sum(paper.joint_limits, ()))


def edit(data: dict, path: str, value) -> dict:
    """Return a copy of ``data`` with the dotted ``path`` set to ``value`` (None deletes)."""
    data = copy.deepcopy(data)
    *parents, last = path.split('.')
    node = data
    for part in parents:
        node = node[part]
    if value is None:
        del node[last]
    else:
        node[last] = value
    return data


BAD_PAPER = [
    ('links.l4', -400.0, 'links.l4'),
    ('links.l3', 0.0, 'links.l3'),
    ('links.l2', '.nan', 'links.l2'),
    ('links.l5', float('inf'), 'links.l5'),
    ('links.l7', 'long', 'links.l7'),
    ('links.l6', None, 'links.l6'),
    ('links.l9', 5.0, 'links'),
    ('links.l6', 1200.0, 'links.l6'),                       # l6 >= 2a + l7
    ('length_unit', 'inch', 'length_unit'),
    ('joint_limits.y2', [600.0, -600.0], 'joint_limits.y2'),
    ('joint_limits.y1', [-600.0], 'joint_limits.y1'),
    ('joint_limits.y3', None, 'joint_limits.y3'),
    ('assembly_mode.q', 0, 'assembly_mode.q'),
    ('working_mode.w', 2, 'working_mode.w'),
    ('working_mode.u', True, 'working_mode.u'),
    ('named_poses.home', None, 'named_poses'),
    ('named_poses.pick.beta', float('nan'), 'named_poses.pick.beta'),
    ('named_poses.pick.z', 900.0, 'named_poses.pick'),     # unreachable
    ('named_poses.chute_left.y', 700.0, 'named_poses.chute_left'),   # slider past its stroke
    ('named_poses.home', {'y': 0.0, 'z': 495.0, 'beta': 0.0}, 'named_poses.home'),  # singular
    ('named_poses.home', {'y': 0.0, 'z': 300.0, 'beta': -0.55}, 'named_poses.home'),  # n = -1
    ('singularity_thresholds.reject.knee', -1.0, 'singularity_thresholds.reject.knee'),
    ('singularity_thresholds.warn.knee', 5.0, 'singularity_thresholds.knee'),  # warn < reject
    ('singularity_thresholds.reject.bogus', 1.0, 'singularity_thresholds.reject'),
    ('extra_key', 1, '(top level)'),
]


@pytest.mark.parametrize('path, value, key', BAD_PAPER, ids=[case[0] + '=' + str(case[1])
                                                             for case in BAD_PAPER])
def test_bad_paper_files(tmp_path, path, value, key) -> None:
    """Each broken rule raises GeometryError naming the file and the key."""
    value = float('nan') if value == '.nan' else value
    path_on_disk = write(tmp_path, edit(shipped('paper_example'), path, value))
    with pytest.raises(GeometryError) as caught:
        load_geometry(str(path_on_disk))
    assert caught.value.key == key
    assert str(path_on_disk) in str(caught.value) and key in str(caught.value)


BAD_CELL = [
    ('links.l1', 300.0, 'derived.l1'),                        # contradicts l1 = l0 + l6
    ('links.l7', 848.0, 'derived.l7'),                        # contradicts 2a sqrt(2)
    ('derived.l5', 'l4 +', 'derived.l5'),                     # syntax
    ('derived.l5', '__import__("os")', 'derived.l5'),         # not arithmetic
    ('derived.l5', 'l99 * 2', 'derived.l5'),                  # unknown name
    ('derived.l5', 'l4 - 2 * l4', 'derived.l5'),              # not positive
    ('derived.l9', 'l4', 'derived'),                          # not a link
]


@pytest.mark.parametrize('path, value, key', BAD_CELL, ids=[c[0] for c in BAD_CELL])
def test_bad_derived_values(tmp_path, path, value, key) -> None:
    """Table 3's relations are enforced; expressions are arithmetic only."""
    path_on_disk = write(tmp_path, edit(shipped('sorting_cell'), path, value))
    with pytest.raises(GeometryError) as caught:
        load_geometry(str(path_on_disk))
    assert caught.value.key == key and str(path_on_disk) in str(caught.value)


def test_l0_implies_l1(tmp_path) -> None:
    """Given l0 (Table 3), l1 = l0 + l6 holds even without a derived entry for it."""
    data = edit(shipped('sorting_cell'), 'derived.l1', None)
    assert load_geometry(str(write(tmp_path, data))).l1 == pytest.approx(0.266)
    data['links']['l1'] = 300.0
    with pytest.raises(GeometryError, match='l0 \\+ l6') as caught:
        load_geometry(str(write(tmp_path, data)))
    assert caught.value.key == 'links.l0'


def test_derived_relations_in_order_and_circular(tmp_path) -> None:
    """Relations may use each other in any order; a cycle is reported."""
    data = edit(shipped('sorting_cell'), 'links.l4', None)
    data['derived']['l4'] = '2 * l2'                         # l5 = l4 = 2 l2 = 670 mm
    assert load_geometry(str(write(tmp_path, data))).l5 == pytest.approx(0.670)
    data['derived']['l4'] = 'l5'
    with pytest.raises(GeometryError, match='circular') as caught:
        load_geometry(str(write(tmp_path, data)))
    assert caught.value.key == 'derived'


def test_unreadable_and_missing_files(tmp_path) -> None:
    """Missing names, bad YAML and non-mapping documents give GeometryError with the source."""
    with pytest.raises(GeometryError, match='no_such_cell'):
        load_geometry('no_such_cell')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('links: [unclosed', encoding='utf-8')
    with pytest.raises(GeometryError, match='broken.yaml'):
        load_geometry(str(broken))
    scalar = tmp_path / 'scalar.yaml'
    scalar.write_text('42\n', encoding='utf-8')
    with pytest.raises(GeometryError, match='scalar.yaml'):
        load_geometry(str(scalar))


def test_direct_construction_validates(paper) -> None:
    """Geometry(...) itself validates (not only the YAML loader)."""
    fields = dict(a=paper.a, l1=paper.l1, l2=paper.l2, l3=paper.l3, l4=paper.l4, l5=paper.l5,
                  l6=paper.l6, l7=paper.l7, joint_limits=paper.joint_limits,
                  assembly_mode=paper.assembly_mode, working_mode=paper.working_mode,
                  named_poses=dict(paper.named_poses), thresholds=paper.thresholds)
    assert Geometry(**fields) == Geometry(**fields)
    with pytest.raises(GeometryError, match='links.l2'):
        Geometry(**dict(fields, l2=-1.0))
    with pytest.raises(GeometryError, match='joint_limits.y1'):
        Geometry(**dict(fields, joint_limits=((1.0, -1.0),) * 3))
    with pytest.raises(GeometryError, match='named_poses'):
        Geometry(**dict(fields, named_poses={}))
    geometry = Geometry(**fields)
    with pytest.raises(TypeError):
        geometry.named_poses['new'] = Pose(0.0, 0.4, 0.0)     # read-only
    hash(geometry)


def _with_destinations(extra):
    """Return the shipped sorting_cell mapping with ``extra`` destinations appended."""
    data = shipped('sorting_cell')
    data['destinations'] = data['destinations'] + list(extra)
    return data


LEFT = {'y': 250.0, 'z': 316.0, 'beta': 0.7853981633974483}
BAD_DESTINATIONS = [
    ('not a list', dict(shipped('sorting_cell'), destinations={'x': LEFT}), 'destinations'),
    ('no name', _with_destinations([LEFT]), 'destinations[6].name'),
    ('clash', _with_destinations([dict(LEFT, name='pick')]), 'destinations[6].name'),
    ('twice', _with_destinations([dict(LEFT, name='chute_left')]), 'destinations[6].name'),
    ('unknown key', _with_destinations([dict(LEFT, name='x', w=1)]), 'destinations[6]'),
    ('missing z', _with_destinations([{'name': 'x', 'y': 0.0, 'beta': 0.0}]),
     'destinations[6].z'),
    ('unreachable', _with_destinations([dict(LEFT, name='x', z=600.0)]), 'destinations[6]'),
    ('past the stroke', _with_destinations([dict(LEFT, name='x', y=1400.0)]),
     'destinations[6]'),
    ('singular', _with_destinations([dict(LEFT, name='x', z=270.0)]), 'destinations[6]'),
    ('b3 negative', edit(shipped('sorting_cell'), 'derived.b3_height', 'l0 - l6'),
     'derived.b3_height'),
    ('b3 text', edit(edit(shipped('sorting_cell'), 'derived.b3_height', None),
                     'links.b3_height', 'low'), 'links.b3_height'),
]


@pytest.mark.parametrize('data, key', [case[1:] for case in BAD_DESTINATIONS],
                         ids=[case[0] for case in BAD_DESTINATIONS])
def test_bad_destinations_and_b3_height(tmp_path, data, key) -> None:
    """Destinations are validated like named poses; names are unique; B3's height positive."""
    path_on_disk = write(tmp_path, data)
    with pytest.raises(GeometryError) as caught:
        load_geometry(str(path_on_disk))
    assert caught.value.key == key and str(path_on_disk) in str(caught.value)


def test_destinations_are_named_poses_in_file_order(tmp_path, cell) -> None:
    """Geometry.destinations keeps the file order; each is a named pose; none by default."""
    data = shipped('sorting_cell')
    assert cell.destinations == tuple(entry['name'] for entry in data['destinations'])
    for entry in data['destinations']:
        pose = cell.named_poses[entry['name']]
        assert (pose.y, pose.z, pose.beta) == pytest.approx(
            (entry['y'] * 1e-3, entry['z'] * 1e-3, entry['beta']))
    assert load_geometry('paper_example').destinations == ()
    data['destinations'].reverse()
    reordered = load_geometry(str(write(tmp_path, data)))
    assert reordered.destinations == tuple(reversed(cell.destinations))
    moved = dict(cell.named_poses, chute_left_2=Pose(0.45, 0.316, math.pi / 4))
    assert dataclasses.replace(cell, named_poses=moved).destinations == cell.destinations
    with pytest.raises(GeometryError, match='has no pose') as caught:
        dataclasses.replace(cell, destinations=cell.destinations + ('chute_nowhere',))
    assert caught.value.key == 'destinations[6].name'


def test_b3_height_defaults_to_l1(paper, cell) -> None:
    """Without b3_height B3 sits at l1 (the paper's model); given, it is used by the solvers."""
    assert paper.b3_height == paper.l1
    lowered = dataclasses.replace(paper, b3_height=paper.l1 - 0.01)
    pose = Pose(-0.08459, 0.42872, 0.3045)               # Table 2's pose
    down = Pose(pose.y, pose.z - 0.01, pose.beta)        # platform and B3 10 mm lower
    assert solve_inverse_checked(lowered, down).y3 == pytest.approx(
        solve_inverse_checked(paper, pose).y3, abs=1e-12)
    assert solve_forward(lowered, solve_inverse(lowered, down)).as_array() == pytest.approx(
        down.as_array(), abs=1e-12)
    with pytest.raises(GeometryError, match='links.b3_height'):
        dataclasses.replace(paper, b3_height=float('nan'))
