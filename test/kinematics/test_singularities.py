"""Singular configurations of Section 5 (Fig. 7) and Section 6 detected with the right class.

Serial singularities make B singular (det B = 0), parallel ones make A singular (det A = 0);
the knee and the stroke ends are in neither Jacobian. Each configuration is built exactly and
must come out with its margin at 0, classified 'reject' with that margin as a violation.
"""

import copy
import math

import numpy as np
import pytest
import yaml

from ppm_driver.config_paths import resolve_named_or_path
from ppm_driver.kinematics import (classify, classify_batch, geometry_from_mapping, jacobians,
                                   Joints, MARGIN_FIELDS, Pose, singularity_margins,
                                   singularity_margins_batch, SingularityMargins,
                                   solve_inverse, solve_inverse_batch, WorkingMode)

W_BELOW = WorkingMode(1, -1, -1)    # C3 below F, as configured


def paper_mapping() -> dict:
    """Return the parsed paper_example.yaml."""
    with open(resolve_named_or_path('paper_example', 'geometry'), encoding='utf-8') as stream:
        return yaml.safe_load(stream)


def c3_offset(geometry, beta: float, w: int) -> float:
    """zc3 - z for tilt beta and branch w (Eq. (17))."""
    return geometry.l7 * math.sin(beta) + w * math.sqrt(
        max(0.0, geometry.l6 ** 2 - (2 * geometry.a - geometry.l7 * math.cos(beta)) ** 2))


def check(geometry, pose: Pose, field: str, kind: str, mode: WorkingMode = W_BELOW) -> None:
    """Assert that the configuration of ``pose`` is singular in ``field`` and of ``kind``."""
    joints = solve_inverse(geometry, pose, mode)
    margins = singularity_margins(geometry, joints, pose)
    assert getattr(margins, field) == pytest.approx(0.0, abs=1e-9)
    report = classify(margins, geometry.thresholds)
    assert report.level == 'reject'
    assert field in report.violations
    parallel, serial = jacobians(geometry, joints, pose)
    scale_a = np.abs(parallel).max() ** 3
    scale_b = np.abs(serial).max() ** 3
    det_a, det_b = abs(np.linalg.det(parallel)), abs(np.linalg.det(serial))
    if kind == 'serial':
        assert det_b < 1e-8 * scale_b and det_a > 1e-4 * scale_a
    elif kind == 'parallel':
        assert det_a < 1e-8 * scale_a and det_b > 1e-4 * scale_b
    else:   # not visible in the Jacobians
        assert det_a > 1e-4 * scale_a and det_b > 1e-4 * scale_b


def test_fig7a_leg_b2c2_vertical(paper) -> None:
    """g22 = 0: y2 = y + l3 (B2 under C2). 2 l2 = l4 here, so the knee is stretched too."""
    check(paper, Pose(0.0, paper.l1 + paper.l4, 0.0), 'serial_leg2', 'serial')


def test_fig7b_c3_level_with_f(paper) -> None:
    """g33 = 0 by zc3 = zF: |2a - l7 cos(beta)| = l6, both w branches meet."""
    beta = math.acos((2 * paper.a - paper.l6) / paper.l7)
    pose = Pose(0.0, 0.2, -beta)
    check(paper, pose, 'serial_c3f', 'serial')
    assert solve_inverse(paper, pose, WorkingMode(1, 1, -1)) == pytest.approx(
        solve_inverse(paper, pose, WorkingMode(1, -1, -1)))


def test_fig7c_leg_b3c3_vertical(paper) -> None:
    """g33 = 0 by y3 = y: C3 straight above B3, zc3 = l1 + l5."""
    beta = 0.3045
    pose = Pose(0.0, paper.l1 + paper.l5 - c3_offset(paper, beta, -1), beta)
    check(paper, pose, 'serial_leg3', 'serial')


def test_parallel_e_level_with_b2(paper) -> None:
    """f22 = 0: z = l1 (where the knee is folded too, as the paper notes)."""
    pose = Pose(0.0, paper.l1, 0.3045)
    check(paper, pose, 'parallel_leg2', 'parallel')
    assert 'knee' in classify(singularity_margins(paper, solve_inverse(paper, pose), pose),
                              paper.thresholds).violations


def test_parallel_theta_e_f_c3_aligned(paper) -> None:
    """f33 = 0 by theta = 0 or pi (Section 6): F on the line E-C3, found by bisection."""
    def cross(beta: float) -> float:
        """EF x FC3 in the x-z plane for branch w = -1."""
        fe = (paper.l7 * math.cos(beta), -paper.l7 * math.sin(beta))
        fc = (-(2 * paper.a - paper.l7 * math.cos(beta)),
              c3_offset(paper, beta, -1) - paper.l7 * math.sin(beta))
        return fe[0] * fc[1] - fe[1] * fc[0]

    low, high = -0.7, -0.5
    assert cross(low) * cross(high) < 0
    for _ in range(200):
        middle = (low + high) / 2
        low, high = (middle, high) if cross(low) * cross(middle) > 0 else (low, middle)
    pose = Pose(0.0, paper.l1 + 0.3, (low + high) / 2)
    check(paper, pose, 'parallel_theta', 'parallel')


def test_parallel_c3_level_with_b3(paper) -> None:
    """f33 = 0 by zc3 = l1 (leg B3C3 horizontal): the parallel singularity the paper misses."""
    beta = 0.3045
    pose = Pose(0.0, paper.l1 - c3_offset(paper, beta, -1), beta)
    check(paper, pose, 'parallel_leg3', 'parallel')


def test_knee_stretched_is_not_in_the_jacobians() -> None:
    """B1, C1, D aligned (|z - l1| = 2 l2 < l4): margin 0 but A and B both regular."""
    data = paper_mapping()
    data['links']['l2'] = 150.0          # 2 l2 = 300 mm < l4 = 400 mm
    data['named_poses'] = {name: {'y': 0.0, 'z': 300.0, 'beta': 0.15}
                           for name in ('home', 'pick', 'chute_left', 'chute_right')}
    geometry = geometry_from_mapping(data, source='short_knee.yaml')
    check(geometry, Pose(0.0, geometry.l1 + 2 * geometry.l2, 0.15), 'knee', 'none')


def test_stroke_end_and_outside(paper) -> None:
    """A slider at or beyond its stroke end: margin 0 and 'reject'."""
    pose = paper.named_poses['pick']
    joints = solve_inverse(paper, pose)
    lower = paper.joint_limits[0][0]
    for shift in (lower - joints.y1, lower - joints.y1 - 0.1):
        moved = Pose(pose.y + shift, pose.z, pose.beta)
        report = classify(singularity_margins(paper, solve_inverse(paper, moved), moved),
                          paper.thresholds)
        assert report.level == 'reject' and report.nearest == 'stroke'


def test_classify_levels(paper) -> None:
    """Levels: ok above warn, warn in between, reject below reject; ratio and nearest."""
    warn, reject = paper.thresholds.warn, paper.thresholds.reject
    base = {name: 10 * getattr(warn, name) for name in MARGIN_FIELDS}
    report = classify(SingularityMargins(**base), paper.thresholds)
    assert report.level == 'ok' and report.violations == ()
    between = dict(base, knee=(warn.knee + reject.knee) / 2)
    report = classify(SingularityMargins(**between), paper.thresholds)
    assert (report.level, report.nearest, report.violations) == ('warn', 'knee', ('knee',))
    assert report.ratio == pytest.approx(between['knee'] / reject.knee)
    below = dict(between, parallel_theta=reject.parallel_theta / 2)
    report = classify(SingularityMargins(**below), paper.thresholds)
    assert report.level == 'reject' and report.nearest == 'parallel_theta'
    assert report.violations == ('parallel_theta', 'knee') and report.ratio == 0.5


def test_seven_field_construction_still_works() -> None:
    """The contract's seven fields suffice; parallel_leg3 then defaults to inf."""
    margins = SingularityMargins(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    assert margins.parallel_leg3 == math.inf
    with pytest.raises(ValueError):
        SingularityMargins(1.0, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        SingularityMargins(1.0, math.nan, 1.0, 1.0, 1.0, 1.0, 1.0)


def test_batch_margins_match_scalar(geometry) -> None:
    """singularity_margins_batch and classify_batch agree with the scalar functions."""
    rng = np.random.default_rng(11)
    poses = np.column_stack([rng.uniform(-0.5, 0.5, 400),
                             geometry.l1 + rng.uniform(-0.1, 1.0, 400) * geometry.l4,
                             rng.uniform(-1.2, 1.2, 400)])
    joints, valid = solve_inverse_batch(geometry, poses)
    assert 50 < valid.sum() < 400
    margins = singularity_margins_batch(geometry, joints, poses)
    level, ratio = classify_batch(margins, geometry.thresholds)
    assert set(margins) == set(MARGIN_FIELDS)
    for row in range(len(poses)):
        if not valid[row]:
            assert np.isnan(margins['serial_leg2'][row]) and level[row] == 2
            continue
        pose, joint = Pose.from_array(poses[row]), Joints.from_array(joints[row])
        scalar = singularity_margins(geometry, joint, pose)
        for name in MARGIN_FIELDS:
            assert margins[name][row] == pytest.approx(getattr(scalar, name), abs=1e-12)
        report = classify(scalar, geometry.thresholds)
        assert level[row] == {'ok': 0, 'warn': 1, 'reject': 2}[report.level]
        assert ratio[row] == pytest.approx(report.ratio)


def test_inconsistent_joints_and_pose_are_refused(paper) -> None:
    """Margins of joints that do not belong to the pose: InvalidInputError (scalar and batch)."""
    pose = paper.named_poses['pick']
    joints = solve_inverse(paper, pose)
    wrong = Joints(joints.y1, joints.y2 + 0.01, joints.y3)
    with pytest.raises(ValueError, match='B2C2'):
        singularity_margins(paper, wrong, pose)
    rows = np.array([joints.as_array(), wrong.as_array()])
    with pytest.raises(ValueError, match='row 1'):
        singularity_margins_batch(paper, rows, np.array([pose.as_array()] * 2))
    with pytest.raises(ValueError):
        singularity_margins_batch(paper, rows, np.zeros((3, 3)))
    unchanged = copy.deepcopy(paper.named_poses['pick'])
    assert paper.named_poses['pick'] == unchanged
