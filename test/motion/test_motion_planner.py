"""Planner and pre-motion guards: named targets, chaining, slow-down, constructed rejections."""

import dataclasses

import numpy as np
import pytest

from ppm_driver.kinematics import (
    Joints, load_geometry, Pose, SingularityMargins, SingularityThresholds, solve_inverse)
from ppm_driver.motion.errors import InvalidTargetError, PlanRejectedError, RuckigError
from ppm_driver.motion.guards import ViolationKind
from ppm_driver.motion.planner import Planner, Waypoint
from ppm_driver.motion.spaces import MotionSpace

from motion_fixtures import config, joints_of, lower_loop_geometry

SORTING = ['chute_left', 'pick', 'chute_right', 'pick']


@pytest.fixture(scope='module')
def sorting():
    """Return the sorting cell geometry."""
    return load_geometry('sorting_cell')


@pytest.fixture(scope='module')
def paper():
    """Return the paper example geometry."""
    return load_geometry('paper_example')


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
def test_sorting_cycle_plans_and_ends_on_each_named_pose(sorting, space):
    """The sorting cycle plans in both spaces and chains at rest on each named pose."""
    planner = Planner(sorting, config())
    plan = planner.plan(joints_of(sorting, 'pick'), SORTING, space)
    assert plan.ok, plan.report.reason
    assert len(plan.segments) == 4
    for segment, name in zip(plan.segments, SORTING):
        assert np.allclose(segment.goal_joints, joints_of(sorting, name), atol=1e-9)
        assert segment.duration == pytest.approx(len(segment.path.times) * 0.004)
        assert segment.start_time == pytest.approx(
            sum(s.duration for s in plan.segments[:segment.waypoint_index]))
    # Segments chain at rest: every segment starts where the previous one ended.
    for before, after in zip(plan.segments, plan.segments[1:]):
        assert np.allclose(after.start.position, before.end_state.position)
        assert after.start.is_at_rest()
    assert set(plan.report.min_margins) >= {'parallel_theta', 'knee', 'serial_leg2'}


def test_cartesian_motion_moves_the_platform_on_a_straight_line(paper):
    """A Cartesian segment moves the platform on a straight line, monotonically."""
    planner = Planner(paper, config())
    start, goal = paper.named_poses['pick'], paper.named_poses['home']
    plan = planner.plan(solve_inverse(paper, start), [goal], MotionSpace.CARTESIAN)
    assert plan.ok, plan.report.reason
    _, _, poses, _ = plan.samples()
    direction = goal.as_array() - start.as_array()
    offsets = poses - start.as_array()
    along = offsets @ direction / (direction @ direction)
    assert np.allclose(offsets, np.outer(along, direction), atol=1e-9)
    assert np.all(np.diff(along) >= -1e-12)


def test_cartesian_segment_is_slowed_down_until_the_sliders_keep_their_limits(sorting):
    """Cartesian motion is slowed down so that the sliders keep their limits."""
    motion = config()
    plan = Planner(sorting, motion).plan(joints_of(sorting, 'pick'), ['chute_left'],
                                         'cartesian')
    segment = plan.segments[0]
    assert plan.ok
    # At full task limits the sliders would exceed theirs (checked below by replanning).
    assert segment.slowdown < 1.0
    ratios = segment.report.peak_ratios
    assert max(ratios['joint_velocity'], ratios['joint_acceleration'],
               ratios['joint_jerk']) <= 1.0 + 1e-6
    fast = dataclasses.replace(motion.singularity, slowdown_safety=1.0)
    unscaled = Planner(sorting, dataclasses.replace(motion, singularity=fast))
    unscaled._needed_ratio = lambda space, report: 1.0
    raw = unscaled.plan(joints_of(sorting, 'pick'), ['chute_left'], 'cartesian')
    assert not raw.ok
    assert raw.report.violations[0].kind in {ViolationKind.JOINT_VELOCITY,
                                             ViolationKind.JOINT_ACCELERATION,
                                             ViolationKind.JOINT_JERK}


def test_warn_band_slows_down_or_rejects_as_configured(sorting):
    """Inside a warning band the plan slows down, or is rejected if so configured."""
    motion = config()
    joint_plan = Planner(sorting, motion).plan(joints_of(sorting, 'pick'), ['chute_left'])
    # pick -> chute_left passes theta < 0.21 rad (warn) but > 0.2 rad (reject).
    assert joint_plan.ok and joint_plan.report.warn_time is not None
    assert 0.2 <= joint_plan.report.min_margins['parallel_theta'] < 0.21
    strict = dataclasses.replace(
        motion, singularity=dataclasses.replace(motion.singularity,
                                                slow_down_in_warn_band=False))
    rejected = Planner(sorting, strict).plan(joints_of(sorting, 'pick'), ['chute_left'])
    assert not rejected.ok
    assert rejected.report.violations[0].kind is ViolationKind.SINGULARITY_WARN
    assert 'parallel_theta' in rejected.report.reason
    assert rejected.report.first_violation_time == pytest.approx(joint_plan.report.warn_time)


def test_joint_motion_in_the_warn_band_keeps_the_platform_within_task_limits(sorting):
    """Joint motion in a warning band is slowed to keep the platform speed limits."""
    motion = config()
    slow_task = dataclasses.replace(motion.task_limits, max_velocity=(2.0, 2.0, 1.0))
    planner = Planner(sorting, dataclasses.replace(motion, task_limits=slow_task))
    plan = planner.plan(joints_of(sorting, 'pick'), ['chute_left'])
    segment = plan.segments[0]
    assert plan.ok and segment.slowdown < 1.0
    assert segment.report.peak_ratios['platform_velocity_warn_band'] <= 1.0
    fast = Planner(sorting, motion).plan(joints_of(sorting, 'pick'), ['chute_left'])
    assert plan.duration > fast.duration


def test_cartesian_move_through_the_efc3_alignment_is_rejected():
    """A Cartesian tilt through theta = 0 (E, F, C3 aligned) is rejected."""
    geometry = lower_loop_geometry()
    start = geometry.named_poses['pick']              # beta = -0.45, theta = 0.45 rad
    target = Pose(start.y, start.z, -0.72)            # theta = 0.35 rad, on the far side
    plan = Planner(geometry, config()).plan(solve_inverse(geometry, start), [target],
                                            'cartesian')
    assert not plan.ok
    first = plan.report.violations[0]
    assert first.kind is ViolationKind.SINGULARITY
    assert 'parallel_theta' in first.detail
    kinds = {v.kind for v in plan.report.violations}
    # Past theta = 0 the configuration is in the other q branch of Eq. (12).
    assert ViolationKind.ASSEMBLY_MODE in kinds
    assert plan.report.min_margins['parallel_theta'] < 0.05
    with pytest.raises(PlanRejectedError) as caught:
        plan.raise_if_rejected()
    assert caught.value.first_violation_time == pytest.approx(first.time)
    assert 0.0 < first.time < plan.duration
    assert 'parallel_theta' in caught.value.reason


def test_joint_move_taking_leg_b2c2_past_the_workspace_boundary_is_rejected(paper):
    """A joint move that takes leg B2C2 beyond its reach is rejected."""
    start = joints_of(paper, 'pick')
    # |y1 + 2 l3 - y2| grows past l4: Eq. (10) has no real root at the end of this move.
    target = Joints(start[0], start[0] + 2 * paper.l3 + paper.l4 + 0.05, start[2])
    plan = Planner(paper, config()).plan(start, [target], 'joint')
    assert not plan.ok
    workspace = [v for v in plan.report.violations if v.kind is ViolationKind.WORKSPACE]
    assert workspace and 'Eq. (10)' in workspace[0].detail
    assert plan.report.first_violation_time <= workspace[0].time < plan.duration


def test_joint_move_into_the_other_working_mode_is_rejected(paper):
    """A joint move into working mode u = -1 is rejected, also by the mode check alone."""
    start = joints_of(paper, 'pick')
    # Table 2 #8: the same pose in working mode u = -1 (y2 = -152.5 mm). On the way leg
    # B2C2 passes the vertical (serial singularity g22 = 0).
    target = Joints(start[0], -0.1525, start[2])
    plan = Planner(paper, config()).plan(start, [target], 'joint')
    assert not plan.ok
    kinds = [v.kind for v in plan.report.violations]
    assert ViolationKind.WORKING_MODE in kinds
    mode = next(v for v in plan.report.violations if v.kind is ViolationKind.WORKING_MODE)
    assert 'u=-1' in mode.detail
    # With thresholds too small to see the singularity the mode check alone still refuses.
    tiny = SingularityMargins(**{name: 1e-9 for name in
                                 SingularityMargins.__dataclass_fields__})
    blind = dataclasses.replace(paper, thresholds=SingularityThresholds(tiny, tiny))
    plan = Planner(blind, config()).plan(start, [target], 'joint')
    assert not plan.ok and plan.report.violations[0].kind is ViolationKind.WORKING_MODE


def test_cartesian_move_that_needs_another_assembly_mode_is_rejected(sorting):
    """A Cartesian move that needs loop II in its lower branch is rejected."""
    # -45 deg is the paper's right chute; in this geometry it needs C3 below B3 (n = -1).
    target = Pose(0.0, 0.5, -np.pi / 4)
    plan = Planner(sorting, config()).plan(joints_of(sorting, 'pick'), [target], 'cartesian')
    assert not plan.ok
    kinds = {v.kind for v in plan.report.violations}
    assert ViolationKind.ASSEMBLY_MODE in kinds
    assert 'n=-1' in next(v.detail for v in plan.report.violations
                          if v.kind is ViolationKind.ASSEMBLY_MODE)


def test_joint_position_limits_are_guarded(paper):
    """A joint move past a stroke end is rejected naming the slider."""
    start = joints_of(paper, 'pick')
    narrow = dataclasses.replace(paper, joint_limits=((-0.30, 0.30), (-0.8, 0.8), (-0.8, 0.8)))
    target = Joints(start[0] + 0.06, start[1] + 0.06, start[2] + 0.06)  # y1 stays inside
    plan = Planner(narrow, config()).plan(start, [target], 'joint')
    assert plan.ok, plan.report.reason
    beyond = Joints(-0.35, start[1], start[2])
    plan = Planner(narrow, config()).plan(start, [beyond], 'joint')
    assert not plan.ok
    assert any(v.kind is ViolationKind.JOINT_POSITION and 'y1' in v.detail
               for v in plan.report.violations)


def test_speed_scaling_is_time_scaling(sorting):
    """Half speed scaling doubles the duration and halves the velocity limits."""
    planner = Planner(sorting, config())
    full = planner.plan(joints_of(sorting, 'pick'), ['chute_right'], 'joint')
    half = planner.plan(joints_of(sorting, 'pick'), ['chute_right'], 'joint', speed_scaling=0.5)
    assert half.duration == pytest.approx(2.0 * full.duration, abs=2 * 0.004)
    assert half.segments[0].limits.max_velocity[0] == pytest.approx(
        0.5 * config().joint_limits.max_velocity[0])


def test_waypoint_velocity_and_time_from_start_are_honoured(paper):
    """Waypoint velocities carry over and time_from_start stretches a segment."""
    planner = Planner(paper, config())
    start = joints_of(paper, 'pick')
    middle = Joints(start[0] + 0.02, start[1] + 0.02, start[2] + 0.02)
    end = Joints(start[0] + 0.04, start[1] + 0.04, start[2] + 0.04)
    plan = planner.plan(start, [Waypoint(middle, velocity=(0.1, 0.1, 0.1)),
                                Waypoint(end, time_from_start=1.0)])
    assert plan.ok, plan.report.reason
    first, second = plan.segments
    assert np.allclose(first.end_state.velocity, 0.1)
    assert np.allclose(second.start.velocity, 0.1)
    assert second.duration == pytest.approx(1.0, abs=0.004)


@pytest.mark.parametrize('waypoints, space, message', [
    ([], 'joint', 'at least one waypoint'),
    (['no_such_pose'], 'joint', 'unknown named pose'),
    (['pick'], 'diagonal', 'motion space'),
    ([Pose(0.0, 5.0, 0.0)], 'joint', 'outside the workspace'),
    ([Waypoint('pick', velocity=(float('nan'), 0, 0))], 'joint', 'finite'),
    ([Waypoint('pick', time_from_start=-1.0)], 'joint', 'time_from_start'),
    ([42], 'joint', 'Joints, Pose or a pose name'),
])
def test_bad_targets_are_refused_clearly(sorting, waypoints, space, message):
    """Malformed or unreachable targets raise InvalidTargetError with a clear message."""
    with pytest.raises(InvalidTargetError, match=message):
        Planner(sorting, config()).plan(joints_of(sorting, 'pick'), waypoints, space)


def test_ruckig_refusal_is_reported_by_result_name(sorting):
    """A waypoint velocity beyond the limits is Ruckig ErrorInvalidInput."""
    too_fast = Waypoint('chute_left', velocity=(50.0, 0.0, 0.0))
    with pytest.raises(RuckigError) as caught:
        Planner(sorting, config()).plan(joints_of(sorting, 'pick'), [too_fast])
    assert caught.value.result_name == 'ErrorInvalidInput'
