"""Planner and pre-motion guards: named targets, chaining, slow-down, constructed rejections."""

import dataclasses

import numpy as np
import pytest
import yaml

from ppm_driver.config_paths import find_config
from ppm_driver.kinematics import (
    AssemblyModeError, Joints, load_geometry, Pose, singularity_margins, SingularityMargins,
    SingularityThresholds, solve_inverse, solve_inverse_checked)
from ppm_driver.motion.config import MotionConfig
from ppm_driver.motion.errors import (
    InvalidTargetError, MotionConfigError, PlanRejectedError, RuckigError)
from ppm_driver.motion.generator import sample
from ppm_driver.motion.guards import ViolationKind
from ppm_driver.motion.plan import Waypoint
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.spaces import MotionSpace

from .motion_fixtures import config, guard_report, joints_of, lower_loop_geometry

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
        assert segment.duration == pytest.approx(segment.cycles * 0.004)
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


def _alignment_beta(geometry, pose, low, high):
    """Return the tilt [rad] between low (other q branch) and high where E, F, C3 align."""
    for _ in range(50):
        middle = (low + high) / 2
        try:
            solve_inverse_checked(geometry, Pose(pose.y, pose.z, middle))
            high = middle
        except AssemblyModeError:
            low = middle
    return high


def test_cartesian_move_through_the_efc3_alignment_is_rejected():
    """A Cartesian tilt through theta = 0 (E, F, C3 aligned) is refused, and up to it too."""
    geometry = lower_loop_geometry()
    start = geometry.named_poses['pick']              # beta = -0.45, theta = 0.45 rad
    far = Pose(start.y, start.z, -0.72)               # theta = 0.35 rad, on the far side
    with pytest.raises(InvalidTargetError, match='needs assembly mode') as caught:
        Planner(geometry, config()).plan(solve_inverse(geometry, start), [far], 'cartesian')
    assert caught.value.__cause__.required_mode.q == -geometry.assembly_mode.q
    report = guard_report(geometry, 'cartesian', start.as_array(), far.as_array())
    assert report.violations[0].kind is ViolationKind.SINGULARITY
    assert 'parallel_theta' in report.violations[0].detail
    # Past theta = 0 the configuration is in the other q branch of Eq. (12).
    assert ViolationKind.ASSEMBLY_MODE in {v.kind for v in report.violations}
    assert report.min_margins['parallel_theta'] < 0.05
    # A target just before the alignment is in the configured modes: the guards refuse it.
    near = Pose(start.y, start.z, _alignment_beta(geometry, start, -0.72, -0.45) + 0.02)
    theta = singularity_margins(geometry, solve_inverse(geometry, near), near).parallel_theta
    assert theta < geometry.thresholds.reject.parallel_theta
    plan = Planner(geometry, config()).plan(solve_inverse(geometry, start), [near],
                                            'cartesian')
    assert not plan.ok
    first = plan.report.violations[0]
    assert first.kind is ViolationKind.SINGULARITY and 'parallel_theta' in first.detail
    with pytest.raises(PlanRejectedError) as rejected:
        plan.raise_if_rejected()
    assert rejected.value.first_violation_time == pytest.approx(first.time)
    assert 0.0 < first.time < plan.duration
    assert 'parallel_theta' in rejected.value.reason


def test_joint_target_beyond_the_workspace_is_refused_and_guarded(paper):
    """Joints beyond leg B2C2's reach: refused as a target; a path there fails WORKSPACE."""
    start = joints_of(paper, 'pick')
    # |y1 + 2 l3 - y2| grows past l4: Eq. (10) has no real root at the end of this move.
    target = Joints(start[0], start[0] + 2 * paper.l3 + paper.l4 + 0.05, start[2])
    with pytest.raises(InvalidTargetError, match=r'outside the workspace.*Eq. \(10\)'):
        Planner(paper, config()).plan(start, [target], 'joint')
    report = guard_report(paper, 'joint', start, target.as_array())
    workspace = [v for v in report.violations if v.kind is ViolationKind.WORKSPACE]
    assert workspace and 'Eq. (10)' in workspace[0].detail
    assert report.first_violation_time <= workspace[0].time < report.duration


def test_joint_move_into_the_other_working_mode_is_rejected(paper):
    """Joints of working mode u = -1: refused as a target; the mode check guards the path."""
    start = joints_of(paper, 'pick')
    # Table 2 #8: the same pose in working mode u = -1 (y2 = -152.5 mm). On the way leg
    # B2C2 passes the vertical (serial singularity g22 = 0).
    target = Joints(start[0], -0.1525, start[2])
    with pytest.raises(InvalidTargetError, match='not in the configured working mode'):
        Planner(paper, config()).plan(start, [target], 'joint')
    report = guard_report(paper, 'joint', start, target.as_array())
    kinds = [v.kind for v in report.violations]
    assert ViolationKind.WORKING_MODE in kinds
    mode = next(v for v in report.violations if v.kind is ViolationKind.WORKING_MODE)
    assert 'u=-1' in mode.detail
    # With thresholds too small to see the singularity the mode check alone still refuses.
    tiny = SingularityMargins(**{name: 1e-9 for name in
                                 SingularityMargins.__dataclass_fields__})
    blind = dataclasses.replace(paper, thresholds=SingularityThresholds(tiny, tiny))
    report = guard_report(blind, 'joint', start, target.as_array())
    assert not report.ok and report.violations[0].kind is ViolationKind.WORKING_MODE


def test_cartesian_move_that_needs_another_assembly_mode_is_rejected():
    """A Cartesian goal of another assembly mode: refused; its path fails the mode guard."""
    printed = load_geometry('sorting_cell_as_printed')
    # -45 deg is the paper's right chute; with B3 at l1 it needs C3 below B3 (n = -1).
    target = Pose(0.0, 0.7, -0.785398)
    for space in ('cartesian', 'joint'):
        with pytest.raises(InvalidTargetError, match=r'needs assembly mode \(m=\+1, n=-1'):
            Planner(printed, config()).plan(joints_of(printed, 'pick'), [target], space)
    pick = printed.named_poses['pick'].as_array()
    report = guard_report(printed, 'cartesian', pick, target.as_array())
    assert 'n=-1' in next(v.detail for v in report.violations
                          if v.kind is ViolationKind.ASSEMBLY_MODE)


def test_joint_position_limits_are_guarded(paper):
    """A target past a stroke end is refused before sampling, naming slider, value, limit."""
    start = joints_of(paper, 'pick')
    narrow = dataclasses.replace(paper, joint_limits=((-0.30, 0.30), (-0.8, 0.8), (-0.8, 0.8)))
    target = Joints(start[0] + 0.06, start[1] + 0.06, start[2] + 0.06)  # y1 stays inside
    plan = Planner(narrow, config()).plan(start, [target], 'joint')
    assert plan.ok, plan.report.reason
    beyond = Joints(-0.35, start[1], start[2])
    with pytest.raises(PlanRejectedError, match=r'y1 = -0.350000 m is below its lower limit '
                                                r'-0.300000 m \(stroke of the geometry\)'):
        Planner(narrow, config()).plan(start, [beyond], 'joint')
    report = guard_report(narrow, 'joint', start, beyond.as_array())
    assert any(v.kind is ViolationKind.JOINT_POSITION and 'y1 = ' in v.detail
               for v in report.violations)


def test_drive_software_limits_are_intersected_with_the_strokes():
    """y2 = 0.809 m passes the +-1.5 m strokes, not the drives' +-0.8 m software limits."""
    printed = load_geometry('sorting_cell_as_printed')
    software = ((-0.8, 0.8),) * 3
    start, goal = joints_of(printed, 'pick'), Pose(0.1, 0.65, 0.2)
    assert solve_inverse(printed, goal).y2 == pytest.approx(0.809, abs=1e-3)
    assert Planner(printed, config()).plan(start, [goal]).ok
    planner = Planner(printed, config(), position_limits=software)
    assert planner.position_limits.upper.tolist() == [0.8, 0.8, 0.8]
    for space in ('joint', 'cartesian'):
        with pytest.raises(PlanRejectedError, match=r"y2 = 0.80\d+ m is above its upper limit "
                                                    r"0.800000 m \(drives' software limit\)"):
            planner.plan(start, [goal], space)
    wide = Planner(printed, config(), position_limits=((-9.0, 9.0),) * 3)   # strokes bind
    assert wide.position_limits.sources == (('stroke of the geometry',) * 2,) * 3
    for bad in (((0.5, -0.5),) * 3, ((-0.8, 0.8),) * 2, ((2.0, 3.0),) * 3, 'wide'):
        with pytest.raises(MotionConfigError, match='position_limits'):
            Planner(printed, config(), position_limits=bad)


def test_a_path_leaving_the_software_limits_is_rejected():
    """The samples are checked too: a Cartesian path bulging past a limit is rejected."""
    printed = load_geometry('sorting_cell_as_printed')
    pick, goal = joints_of(printed, 'pick'), Pose(0.2, 0.8, 0.0)
    end = solve_inverse(printed, goal).as_array()
    # y2 = y + l3 + sqrt(l4^2 - (z - l1)^2) is concave along the line: it peaks in between.
    peak = Planner(printed, config()).plan(pick, [goal], 'cartesian').samples()[1][:, 1].max()
    assert peak > max(pick[1], end[1]) + 1e-3
    limit = (max(pick[1], end[1]) + peak) / 2
    planner = Planner(printed, config(), position_limits=((-1.0, 1.0), (-1.0, limit),
                                                          (-1.0, 1.0)))
    plan = planner.plan(pick, [goal], 'cartesian')
    assert not plan.ok and plan.report.violations[0].kind is ViolationKind.JOINT_POSITION
    assert 'y2 = ' in plan.report.reason and "above its upper limit" in plan.report.reason
    assert planner.plan(pick, [goal], 'joint').ok           # the straight joint move stays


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


# ---------------------------------------------------------------- what a goal may ask

def test_speed_scaling_below_the_minimum_is_refused(sorting):
    """min_speed_scaling of the config bounds a goal's scaling (refused before planning)."""
    planner = Planner(sorting, config())
    assert planner.config.min_speed_scaling == 0.05
    with pytest.raises(InvalidTargetError, match='below min_speed_scaling 0.05'):
        planner.plan(joints_of(sorting, 'pick'), ['chute_left'], speed_scaling=1e-4)
    assert planner.plan(joints_of(sorting, 'pick'), ['chute_left'], speed_scaling=0.05).ok


def test_plans_longer_than_max_plan_duration_are_refused_before_sampling(sorting, monkeypatch):
    """A long time_from_start or a slow scaling: PlanRejectedError, nothing sampled."""
    import ppm_driver.motion.planner as planner_module
    sampled = []
    original = planner_module.check_trajectory
    monkeypatch.setattr(planner_module, 'check_trajectory',
                        lambda *args, **kwargs: sampled.append(1) or original(*args, **kwargs))
    short = dataclasses.replace(config(), max_plan_duration=5.0)
    planner = Planner(sorting, short)
    start = joints_of(sorting, 'pick')
    points = [Waypoint('chute_left', time_from_start=7000.0)] * 5
    with pytest.raises(PlanRejectedError, match=r'ask for 35000 s .*max_plan_duration 5 s'):
        planner.plan(start, points)
    with pytest.raises(PlanRejectedError, match=r'would take 11.1\d+ s \(through waypoint 0, '
                                                r'speed scaling 0.05\), more than max_plan_'):
        planner.plan(start, ['chute_left', 'chute_right_3'], speed_scaling=0.05)
    assert sampled == []
    assert planner.plan(start, [Waypoint('chute_left', time_from_start=4.0)]).ok
    assert sampled
    with pytest.raises(MotionConfigError, match='max_plan_duration'):
        MotionConfig.from_mapping(dict(yaml.safe_load(find_config('motion.yaml').read_text()),
                                       max_plan_duration=0.0))


def test_guards_sample_in_chunks_and_give_the_same_report(sorting, monkeypatch):
    """Chunked checking sees every sample (the same report) with bounded arrays."""
    import ppm_driver.motion.guards as guards
    from ppm_driver.motion.guards import check_path
    from ppm_driver.motion.sampling import sample_path
    planner = Planner(sorting, config())
    start = joints_of(sorting, 'pick')
    whole = planner.plan(start, ['chute_right_3'], 'cartesian', speed_scaling=0.1)
    segment = whole.segments[0]
    assert segment.cycles > 3 * 300
    lengths = []
    original = guards.sample_path
    monkeypatch.setattr(guards, 'CHUNK_CYCLES', 300)
    monkeypatch.setattr(guards, 'sample_path',
                        lambda *args, **kwargs: lengths.append(len(args[2]))
                        or original(*args, **kwargs))
    chunked = planner.plan(start, ['chute_right_3'], 'cartesian', speed_scaling=0.1)
    assert lengths and max(lengths) <= 300 and sum(lengths) >= segment.cycles
    times, positions, _, _ = sample(segment.trajectory, planner.config.cycle_time)
    path = sample_path(sorting, MotionSpace.CARTESIAN, times, positions)
    single = check_path(sorting, planner.config, MotionSpace.CARTESIAN, path,
                        np.tile(start, (3, 1)))
    for report in (chunked.segments[0].report, segment.report):
        assert report.violations == single.violations
        assert report.min_margins == pytest.approx(single.min_margins)
        assert report.peak_ratios == pytest.approx(single.peak_ratios)
        assert report.warn_time == single.warn_time and report.duration == single.duration
    assert np.allclose(chunked.segments[0].last_joints, path.joints[-3:])
