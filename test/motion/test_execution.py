"""One control cycle: the checked samples sent, feedback, guards, tolerances, faults."""

import dataclasses

import numpy as np
import pytest

from ppm_driver.kinematics import Pose, solve_inverse
from ppm_driver.motion.axes import SimulatedAxes, SyncAlignedAxes
from ppm_driver.motion.config import Tolerances
from ppm_driver.motion.cycle_guard import CycleGuard
from ppm_driver.motion.errors import (
    AxisFaultError, GoalToleranceError, GuardTripError, RuckigError, SetpointRefusedError)
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.results import ResultCode, StreamerState
from ppm_driver.motion.spaces import MotionSpace
from ppm_driver.motion.streamer import TrajectoryStreamer

from .motion_fixtures import (
    assert_setpoints_pass_guards, assert_within_joint_limits, config, joints_of)
from .streamer_rig import assert_at_rest, assert_continuous, Rig


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
def test_executed_setpoints_are_the_checked_plan(sorting, space):
    """Each cycle sends exactly the sample the guards checked; the goal succeeds on time."""
    rig = Rig(sorting)
    goal = rig.streamer.start(['chute_left', 'pick', 'chute_right', 'pick'], space)
    plan = rig.streamer.active_plan
    result = rig.finish()
    assert result.goal_id == goal and result.code is ResultCode.SUCCEEDED
    _, planned, _, _ = plan.samples()
    executed = rig.history[1:]
    assert len(executed) == len(planned)
    assert np.allclose(executed, planned, atol=1e-12)
    # The goal check reads the position measured after the last setpoint: one cycle later.
    assert result.time_from_start == pytest.approx(plan.duration + rig.config.cycle_time)
    assert np.allclose(executed[-1], joints_of(sorting, 'pick'), atol=1e-12)
    assert rig.results == [result] and rig.streamer.state is StreamerState.IDLE
    assert_within_joint_limits(rig.history, rig.config)
    assert_setpoints_pass_guards(sorting, rig.history)


def test_feedback_reports_progress_and_time_remaining(sorting):
    """Progress rises to 1 while the time remaining falls to 0, once per cycle."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left', 'pick'])
    rig.finish()
    moving = [f for f in rig.feedback if f.state is StreamerState.MOVING]
    progress = [f.progress for f in moving]
    remaining = [f.time_remaining for f in moving]
    assert np.all(np.diff(progress) > 0) and progress[-1] == pytest.approx(1.0)
    assert np.all(np.diff(remaining) < 0) and remaining[-1] == pytest.approx(0.0, abs=1e-9)
    assert [f.waypoint_index for f in moving][0] == 0 and moving[-1].waypoint_index == 1
    assert all(f.margins is not None for f in moving)
    assert {f.singularity_level for f in moving} <= {'ok', 'warn'}
    times = [f.time_from_start for f in moving]
    assert np.allclose(np.diff(times), rig.config.cycle_time)


def test_path_tolerance_trip_stops_and_reports_where_and_why(sorting):
    """Actual positions off the setpoints trip the guard; the stop is jerk-limited."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_right'])
    rig.cycles(15)
    rig.axes.offset = (0.0, 0.02, 0.0)       # y2 suddenly 20 mm off (following error)
    result = rig.finish()
    assert result.code is ResultCode.PATH_TOLERANCE_VIOLATED
    assert isinstance(result.error, GuardTripError)
    assert 'y2' in result.error.reason and result.error.time == pytest.approx(16 * 0.004)
    assert 'at rest' in result.message
    assert_at_rest(rig)
    assert_continuous(rig)


def test_cycle_guard_trip_brings_the_axes_to_rest(sorting):
    """A per-cycle guard that refuses a setpoint switches to a jerk-limited stop."""
    rig = Rig(sorting)
    strict_reject = dataclasses.replace(sorting.thresholds.reject, parallel_theta=0.23)
    strict_warn = dataclasses.replace(sorting.thresholds.warn, parallel_theta=0.24)
    strict = dataclasses.replace(sorting, thresholds=dataclasses.replace(
        sorting.thresholds, warn=strict_warn, reject=strict_reject))
    rig.streamer.execution.guard = CycleGuard(strict)   # the plan was checked looser
    rig.streamer.start(['chute_left'])
    result = rig.finish()
    assert result.code is ResultCode.GUARD_TRIPPED
    assert 'parallel_theta' in result.error.reason
    assert 0.0 < result.error.time < rig.streamer.planner.plan(
        joints_of(sorting, 'pick'), ['chute_left']).duration
    assert_continuous(rig)


def test_axis_fault_passes_through_and_ends_the_goal(sorting):
    """The axes' own exception reaches the caller unchanged; the result says AXIS_FAULT."""
    rig = Rig(sorting)
    rig.axes.inject_fault(after_setpoints=5, message='EMCY 0x8611 following error')
    rig.streamer.start(['chute_left'])
    with pytest.raises(AxisFaultError, match='0x8611'):
        rig.cycles(10)
    assert rig.results[-1].code is ResultCode.AXIS_FAULT
    assert isinstance(rig.results[-1].error, AxisFaultError)
    assert rig.streamer.state is StreamerState.IDLE


def test_position_read_fault_passes_through_too(sorting):
    """An exception from actual_positions() also ends the goal as AXIS_FAULT, unchanged."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left'])
    rig.cycles(3)

    def lost():
        raise AxisFaultError('heartbeat lost')
    rig.axes.actual_positions = lost
    with pytest.raises(AxisFaultError, match='heartbeat'):
        rig.cycles(1)
    assert rig.results[-1].code is ResultCode.AXIS_FAULT
    assert rig.streamer.active_goal_id is None


class FailingAfter:
    """Wraps the streamer's generator and makes update() fail after some calls."""

    def __init__(self, generator, calls, result_name):
        self._generator = generator
        self._calls = calls
        self._name = result_name

    def update(self):
        """Fail with the given Ruckig result once the calls are used up."""
        if self._calls <= 0:
            raise RuckigError(self._name, 'injected')
        self._calls -= 1
        return self._generator.update()

    def __getattr__(self, name):
        return getattr(self._generator, name)


def test_negative_ruckig_result_stops_the_axes_and_is_reported_by_name(sorting):
    """A Ruckig error mid-motion is never 'finished': stop, RUCKIG_ERROR, name in the result."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left'])
    rig.cycles(20)
    real = rig.streamer.execution.generator
    rig.streamer.execution.generator = FailingAfter(real, 0, 'ErrorExecutionTimeCalculation')

    def stop_with_real_generator(*args):
        rig.streamer.execution.generator = real
        real.set_stop(*args)
    rig.streamer.execution.generator.set_stop = stop_with_real_generator
    result = rig.finish()
    assert result.code is ResultCode.RUCKIG_ERROR
    assert result.error.result_name == 'ErrorExecutionTimeCalculation'
    assert 'ErrorExecutionTimeCalculation' in result.message
    assert not result.succeeded
    assert_at_rest(rig)
    assert_continuous(rig)


def test_ruckig_failure_during_the_stop_holds_and_reports(sorting):
    """If even the stop fails, the goal ends as RUCKIG_ERROR and no more setpoints go out."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left'])
    rig.cycles(20)
    execution = rig.streamer.execution
    execution.generator = FailingAfter(execution.generator, 0, 'Error')
    execution.line_generator = FailingAfter(execution.line_generator, 0, 'Error')
    result = rig.finish()
    assert result.code is ResultCode.RUCKIG_ERROR and 'stop failed too' in result.message
    sent = rig.axes.sent
    rig.cycles(5)
    assert rig.axes.sent == sent


def test_goal_tolerance_and_goal_time(sorting):
    """Lagging axes settle within the goal time; an offset axis fails it after goal_time."""
    motion = config()
    motion = dataclasses.replace(motion, tolerances=dataclasses.replace(
        motion.tolerances, path=(0.005, 0.005, 0.005)))    # 2 cycles of lag exceed it
    rig = Rig(sorting, motion, lag_cycles=2)          # measured = setpoint of 3 cycles ago
    rig.streamer.start(['chute_left'])
    assert rig.finish().code is ResultCode.PATH_TOLERANCE_VIOLATED
    delayed = dataclasses.replace(motion, tolerances=dataclasses.replace(
        motion.tolerances, feedback_delay_cycles=3))
    rig = Rig(sorting, delayed, lag_cycles=2)
    rig.streamer.start(['chute_left'])
    result = rig.finish()
    assert result.succeeded
    duration = rig.streamer.planner.plan(joints_of(sorting, 'pick'), ['chute_left']).duration
    assert duration < result.time_from_start <= duration + 3 * motion.cycle_time + 1e-9
    tight = dataclasses.replace(motion, tolerances=Tolerances(
        path=(0.0, 0.0, 0.0), goal=(1e-4, 1e-4, 1e-4), goal_time=0.05))
    rig = Rig(sorting, tight)
    rig.streamer.start(['chute_left'])
    rig.cycles(10)
    rig.axes.offset = (0.0, 0.0, 0.001)
    result = rig.finish()
    assert result.code is ResultCode.GOAL_TOLERANCE_VIOLATED
    assert isinstance(result.error, GoalToleranceError)
    settling = [f for f in rig.feedback if f.state is StreamerState.SETTLING]
    assert len(settling) == pytest.approx(0.05 / 0.004, abs=1.5)


def test_step_follows_the_clock(sorting):
    """Early calls run no cycle, late calls are counted, each due call sends one setpoint."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left'])
    dt = rig.config.cycle_time
    assert rig.streamer.step(0.0) is not None
    assert rig.streamer.step(0.1 * dt) is None            # early: ignored
    assert rig.axes.sent == 1
    assert rig.streamer.step(dt) is not None
    assert rig.streamer.step(5 * dt) is not None          # late: counted, not skipped
    assert rig.streamer.stats.late_cycles == 1 and rig.axes.sent == 3
    assert rig.streamer.step(6 * dt) is not None


class _RefusingAxes(SimulatedAxes):
    """Simulated axes that refuse the setpoint number ``refuse`` (a step the drives reject)."""

    def __init__(self, initial, refuse: int, **options):
        super().__init__(initial, **options)
        self.refuse = refuse

    def send_setpoints(self, positions):
        if self.sent == self.refuse:
            self.refuse = -1
            raise SetpointRefusedError(f'y2: setpoint {positions[1]:.6f} m refused')
        super().send_setpoints(positions)


def test_a_refused_setpoint_stops_jerk_limited(sorting):
    """A setpoint the drives refuse: a jerk-limited stop, the goal ends SETPOINT_REFUSED."""
    rig = Rig(sorting)
    rig.axes = _RefusingAxes(joints_of(sorting, 'pick'), refuse=40)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append)
    rig.streamer.start(['chute_right_2'])
    result = rig.finish()
    assert result.code is ResultCode.SETPOINT_REFUSED
    assert result.message.startswith('setpoint refused: y2: setpoint')
    assert 'at rest' in result.message
    assert isinstance(result.error, SetpointRefusedError)
    assert rig.streamer.stats.setpoints_refused == 1
    assert_within_joint_limits(rig.history, rig.config)     # jerk-limited, no hard stop
    assert_setpoints_pass_guards(sorting, rig.history)
    assert_at_rest(rig)
    assert_continuous(rig)
    target = joints_of(sorting, 'chute_right_2')
    assert np.max(np.abs(rig.history[-1] - target)) > 0.01  # stopped short of the goal


def test_setpoints_refused_at_a_limit_end_the_goal_holding(sorting):
    """Refused at a position limit: the stop runs into it too; the goal ends, nothing beyond."""
    start, end = joints_of(sorting, 'pick'), joints_of(sorting, 'chute_left')
    assert start[1] < 0.80 < end[1]                 # y2 travels from 0.741 to 0.828 m
    rig = Rig(sorting, limits=[(-1.45, 1.45), (-1.45, 0.80), (-1.45, 1.45)])
    rig.streamer.start(['chute_left'])
    result = rig.finish()
    assert result.code is ResultCode.SETPOINT_REFUSED
    assert result.message.startswith('setpoint refused')
    assert 'stop was refused too' in result.message
    assert np.all(rig.history[:, 1] <= 0.80)
    sent = rig.axes.sent
    rig.cycles(5)
    assert rig.axes.sent == sent


def test_planner_position_limits_guard_every_cycle(sorting):
    """The streamer's cycle guard uses the planner's limits, drives' software limits too."""
    rig = Rig(sorting)
    planner = Planner(sorting, rig.config, position_limits=[(-1.45, 1.45)] * 3)
    far = solve_inverse(sorting, Pose(0.65, 0.316, np.pi / 4)).as_array()
    assert 1.45 < far[1] < 1.5                                   # inside the stroke
    assert CycleGuard(sorting).evaluate(MotionSpace.JOINT, far).violation is None
    assert CycleGuard(sorting, planner.position_limits).evaluate(
        MotionSpace.JOINT, far).violation.startswith(
            f"joint position limit: y2 = {far[1]:.6f} m is above its upper limit 1.450000 m "
            "(drives' software limit)")
    streamer = TrajectoryStreamer(planner, rig.axes)
    assert streamer.execution.guard.limits is planner.position_limits


class AnsweringAxes(SimulatedAxes):
    """Axes that lag ``lag_cycles`` and say which setpoint their positions answer (by SYNC)."""

    def __init__(self, initial, lag_cycles):
        super().__init__(initial, lag_cycles=lag_cycles)
        self.lag_cycles = lag_cycles

    def answered_setpoint(self):
        """Return the setpoint the latest positions are: the one ``lag_cycles`` sends back."""
        history = self.history
        return history[max(0, len(history) - 1 - self.lag_cycles)]

    def describe_feedback(self):
        """Name the setpoint the positions answer."""
        return f'positions answer the setpoint {self.lag_cycles} sends back'


def test_axes_that_name_the_answered_setpoint_are_sync_aligned(sorting):
    """Axes that name the answered setpoint satisfy SyncAlignedAxes; SimulatedAxes do not."""
    assert isinstance(AnsweringAxes(joints_of(sorting, 'pick'), 3), SyncAlignedAxes)
    assert not isinstance(SimulatedAxes(joints_of(sorting, 'pick')), SyncAlignedAxes)


def test_path_tolerance_uses_the_setpoint_the_axes_say_their_positions_answer(sorting):
    """A lag far beyond feedback_delay_cycles passes when the axes name the answered setpoint."""
    motion = config()     # the goal tolerance off: these axes stop moving with the setpoints
    motion = dataclasses.replace(motion, tolerances=dataclasses.replace(
        motion.tolerances, goal=(0.0, 0.0, 0.0)))
    lagging = Rig(sorting, motion, lag_cycles=12)          # 12 cycles: counted sends trip
    lagging.streamer.start(['chute_left'])
    assert lagging.finish().code is ResultCode.PATH_TOLERANCE_VIOLATED
    rig = Rig(sorting, motion)
    rig.axes = AnsweringAxes(joints_of(sorting, 'pick'), lag_cycles=12)
    rig.streamer.axes = rig.axes
    rig.streamer.start(['chute_left'])
    assert rig.finish().succeeded
    rig.streamer.start(['chute_right'])
    rig.cycles(30)
    rig.axes.offset = (0.0, 0.0, 0.02)                     # now really 20 mm off its setpoint
    result = rig.finish()
    assert result.code is ResultCode.PATH_TOLERANCE_VIOLATED and 'y3' in result.error.reason
    assert 'positions answer the setpoint 12 sends back' in result.error.reason
