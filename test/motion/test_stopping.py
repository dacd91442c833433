"""Stops: a streamed goal comes to rest jerk-limited, along the line; the strategies alone."""

import dataclasses

import numpy as np
import pytest

from ppm_driver.kinematics import Joints, solve_forward
from ppm_driver.motion.config import Limits
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.results import ResultCode, StreamerState
from ppm_driver.motion.stopping import (
    is_on_line, line_limits, plan_line_stop, segment_direction, state_from_setpoints, StopMode)

from .motion_fixtures import assert_setpoints_pass_guards, config, joints_of
from .streamer_rig import assert_at_rest, assert_continuous, Rig


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
def test_stop_decelerates_to_rest_jerk_limited(sorting, space):
    """stop() brings the three sliders to rest within limits and ends the goal as CANCELED."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_right'], space)
    rig.cycles(30)
    rig.streamer.stop()
    assert rig.streamer.state is StreamerState.STOPPING
    result = rig.finish()
    assert result.code is ResultCode.CANCELED and 'at rest' in result.message
    assert_at_rest(rig)
    assert not np.allclose(rig.history[-1], joints_of(sorting, 'chute_right'))
    assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
def test_stop_stays_on_the_planned_line(sorting, space):
    """A stop inside a segment runs along the segment's straight line and ends before its end."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_right'], space)
    segment = rig.streamer.active_plan.segments[0]
    rig.cycles(25)
    rig.streamer.stop()
    assert rig.finish().code is ResultCode.CANCELED
    if space == 'joint':
        points = rig.history
    else:
        points = np.array([solve_forward(sorting, Joints(*row)).as_array()
                           for row in rig.history])
    start, end = segment.start.position, segment.target_position
    along = (points - start) @ (end - start) / np.dot(end - start, end - start)
    off_line = points - start - np.outer(along, end - start)
    assert np.max(np.abs(off_line)) < 1e-9
    assert 0.0 < along[-1] < 1.0 and np.all(np.diff(along) >= -1e-12)
    assert_continuous(rig)


# ---------------------------------------------------------------- the stop strategies, alone

@pytest.fixture(scope='module')
def segment(sorting):
    """Return the rest-to-rest joint segment pick -> chute_left of the shipped config."""
    plan = Planner(sorting, config()).plan(joints_of(sorting, 'pick'), ['chute_left'])
    return plan.segments[0]


def _moving_along(segment, fraction, speed):
    """Return a state ``fraction`` of the way along the segment at ``speed`` [m/s] on its line."""
    unit, length = segment_direction(segment)
    position = segment.start.position + fraction * length * unit
    return MotionState(position, speed * unit, np.zeros(3), np.zeros(3))


def test_stop_modes_keep_their_names():
    """The three strategies are named as in logs and messages."""
    assert [mode.value for mode in StopMode] == ['line', 'finish', 'sliders']


def test_line_limits_are_the_tightest_axis_projected_on_the_line():
    """Along (0.6, 0.8, 0) no axis exceeds its own limit; the zero component does not count."""
    limits = Limits((1.0, 1.0, 0.001), (2.0, 4.0, 0.001), (10.0, 10.0, 0.001))
    line = line_limits(limits, np.array([0.6, 0.8, 0.0]))
    assert line.max_velocity[0] == pytest.approx(1.25)        # y2: 1 / 0.8
    assert line.max_acceleration[0] == pytest.approx(2.0 / 0.6)   # y1: 2 / 0.6
    assert line.max_jerk[0] == pytest.approx(12.5)


def test_a_state_off_the_line_is_not_on_it():
    """Velocity and acceleration must both point along the line."""
    unit = np.array([1.0, 0.0, 0.0])
    along = MotionState(np.zeros(3), np.array([0.3, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]),
                        np.zeros(3))
    assert is_on_line(along, unit)
    sideways = MotionState(np.zeros(3), np.array([0.3, 1e-6, 0.0]), np.zeros(3), np.zeros(3))
    assert not is_on_line(sideways, unit)


def test_a_stop_segment_has_no_line(segment):
    """Stop segments and zero-length segments give no direction."""
    assert segment_direction(dataclasses.replace(segment, is_stop=True)) is None
    assert segment_direction(dataclasses.replace(
        segment, target_position=segment.start.position.copy())) is None
    unit, length = segment_direction(segment)
    assert np.linalg.norm(unit) == pytest.approx(1.0) and length > 0.0


def test_a_slow_state_early_on_stops_along_the_line(segment):
    """Room enough before the target: a LINE stop from the current position."""
    current = _moving_along(segment, 0.2, 0.05)
    line = JerkLimitedGenerator(config().cycle_time, dofs=1)
    stop = plan_line_stop(segment, current, config().joint_limits, line, allow_finish=True)
    assert stop.mode is StopMode.LINE
    assert np.allclose(stop.origin, current.position)
    unit, _ = segment_direction(segment)
    assert np.allclose(stop.unit, unit)
    moved = stop.on_line(MotionState(np.array([0.01]), np.array([0.02]), np.zeros(1),
                                     np.zeros(1)))
    assert np.allclose(moved.position, current.position + 0.01 * unit)
    assert np.allclose(moved.velocity, 0.02 * unit)


def test_a_fast_state_near_the_target_finishes_the_segment(segment):
    """A stop longer than what is left: FINISH, or nothing when finishing is not allowed."""
    current = _moving_along(segment, 0.999, 1.0)
    line = JerkLimitedGenerator(config().cycle_time, dofs=1)
    limits = config().joint_limits
    assert plan_line_stop(segment, current, limits, line, True).mode is StopMode.FINISH
    assert plan_line_stop(segment, current, limits, line, False) is None


def test_state_from_setpoints_uses_backward_differences():
    """Velocity and acceleration from the last three setpoints; fewer: at rest."""
    history = [np.zeros(3), np.full(3, 1.0), np.full(3, 3.0)]
    state = state_from_setpoints(history, 0.5)
    assert np.allclose(state.position, 3.0)
    assert np.allclose(state.velocity, 4.0)          # (3 - 1) / 0.5
    assert np.allclose(state.acceleration, 4.0)      # (3 - 2 + 0) / 0.25
    assert state_from_setpoints(history[:2], 0.5).is_at_rest()
