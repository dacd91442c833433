"""Streaming with a simulated clock: execution, preemption, stop, pause, faults, tolerances."""

import dataclasses

import numpy as np
import pytest

from ppm_driver.kinematics import Joints, load_geometry, Pose, solve_forward
from ppm_driver.motion.axes import SimulatedAxes
from ppm_driver.motion.clock import SimulatedClock
from ppm_driver.motion.config import Tolerances
from ppm_driver.motion.errors import (
    AxisFaultError, GoalToleranceError, GuardTripError, InvalidTargetError, PlanRejectedError,
    RuckigError)
from ppm_driver.motion.guards import CycleGuard
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.streamer import (
    ResultCode, run_until_idle, StreamerRunner, StreamerState, TrajectoryStreamer)

from motion_fixtures import (
    assert_setpoints_pass_guards, assert_within_joint_limits, config, joints_of, rates)


@pytest.fixture(scope='module')
def sorting():
    """Return the sorting cell geometry."""
    return load_geometry('sorting_cell')


class Rig:
    """A streamer on simulated axes and a simulated clock, collecting feedback and results."""

    def __init__(self, geometry, motion=None, start='pick', **axes_options):
        self.geometry = geometry
        self.config = motion or config()
        self.planner = Planner(geometry, self.config)
        self.axes = SimulatedAxes(joints_of(geometry, start), **axes_options)
        self.clock = SimulatedClock()
        self.feedback = []
        self.results = []
        self.streamer = TrajectoryStreamer(self.planner, self.axes,
                                           on_feedback=self.feedback.append,
                                           on_result=self.results.append)

    def cycles(self, count):
        """Run ``count`` control cycles."""
        for _ in range(count):
            self.streamer.step(self.clock.now())
            self.clock.advance(self.config.cycle_time)

    def finish(self):
        """Run until no goal is active; return the last result."""
        return run_until_idle(self.streamer, self.clock, max_duration=30.0)

    @property
    def history(self):
        """Return every setpoint sent (first row: the start position)."""
        return np.array(self.axes.history)


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
def test_executed_setpoints_are_the_checked_plan(sorting, space):
    """Each cycle sends exactly the sample the guards checked; the goal succeeds on time."""
    rig = Rig(sorting)
    goal = rig.streamer.start(['chute_left', 'pick', 'chute_right', 'pick'], space)
    plan = rig.streamer._goal.plan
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


def _assert_at_rest(rig):
    """Assert the setpoints came to rest (last mean velocity of order j dt^2)."""
    velocity, _, _ = rates(rig.history, rig.config.cycle_time)
    bound = max(rig.config.joint_limits.max_jerk) * rig.config.cycle_time ** 2
    assert np.all(np.abs(velocity[-1]) <= bound)
    assert np.all(np.abs(velocity[-1]) < 0.01 * np.max(np.abs(velocity), axis=0) + 1e-12)


def _assert_continuous(rig, jerk_slack=1e-6):
    """Positions, velocities and accelerations of the setpoints stay within the limits."""
    assert_within_joint_limits(rig.history, rig.config, jerk_slack=jerk_slack)
    velocity, acceleration, _ = rates(rig.history, rig.config.cycle_time)
    limits = rig.config.joint_limits
    # Bounded acceleration and jerk mean no jump in velocity or acceleration between cycles.
    assert np.max(np.abs(np.diff(velocity, axis=0))) <= \
        max(limits.max_acceleration) * rig.config.cycle_time * (1 + 1e-6)
    assert np.max(np.abs(np.diff(acceleration, axis=0))) <= \
        max(limits.max_jerk) * rig.config.cycle_time * (1 + jerk_slack)


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
@pytest.mark.parametrize('cycles', [10, 37, 60])
def test_preemption_replans_from_the_current_state_smoothly(sorting, space, cycles):
    """A new target mid-motion continues from position, velocity and acceleration."""
    rig = Rig(sorting)
    first = rig.streamer.start(['chute_left'], space)
    rig.cycles(cycles)
    moving = rig.streamer._motion
    assert not moving.is_at_rest()
    second = rig.streamer.start(['chute_right'], space)
    assert rig.results[-1].goal_id == first and rig.results[-1].code is ResultCode.PREEMPTED
    result = rig.finish()
    assert result.goal_id == second and result.succeeded
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_right'), atol=1e-12)
    _assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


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
    _assert_at_rest(rig)
    assert not np.allclose(rig.history[-1], joints_of(sorting, 'chute_right'))
    _assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
def test_stop_stays_on_the_planned_line(sorting, space):
    """A stop inside a segment runs along the segment's straight line and ends before its end."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_right'], space)
    segment = rig.streamer._goal.plan.segments[0]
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
    _assert_continuous(rig)


def test_pause_holds_then_resume_reaches_the_goal(sorting):
    """pause() stops smoothly and keeps the goal; resume() replans the rest from rest."""
    rig = Rig(sorting)
    goal = rig.streamer.start(['chute_left', 'pick', 'chute_right'])
    rig.cycles(40)
    rig.streamer.pause()
    rig.cycles(60)
    assert rig.streamer.state is StreamerState.PAUSED
    sent = rig.axes.sent
    rig.cycles(20)
    assert rig.axes.sent == sent      # at rest: nothing new sent while paused
    assert rig.results == []
    rig.streamer.resume()
    result = rig.finish()
    assert result.goal_id == goal and result.succeeded
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_right'), atol=1e-12)
    _assert_continuous(rig)
    with pytest.raises(InvalidTargetError, match='paused'):
        rig.streamer.resume()


def test_abort_stops_streaming_at_once(sorting):
    """abort() ends the goal without any further setpoint."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left'])
    rig.cycles(10)
    sent = rig.axes.sent
    rig.streamer.abort('operator emergency stop')
    rig.cycles(10)
    assert rig.axes.sent == sent
    assert rig.results[-1].code is ResultCode.ABORTED
    assert rig.results[-1].message == 'operator emergency stop'


def test_rejected_preemption_changes_nothing(sorting):
    """A new goal that fails the guards raises and the running goal continues unchanged."""
    rig = Rig(sorting)
    goal = rig.streamer.start(['chute_left'])
    rig.cycles(20)
    with pytest.raises(PlanRejectedError) as caught:
        rig.streamer.start([Pose(0.0, 0.5, -np.pi / 4)], 'cartesian')
    assert caught.value.first_violation_time is not None
    assert rig.streamer.active_goal_id == goal and rig.results == []
    result = rig.finish()
    assert result.goal_id == goal and result.succeeded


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
    _assert_at_rest(rig)
    _assert_continuous(rig)


def test_cycle_guard_trip_brings_the_axes_to_rest(sorting):
    """A per-cycle guard that refuses a setpoint switches to a jerk-limited stop."""
    rig = Rig(sorting)
    strict_reject = dataclasses.replace(sorting.thresholds.reject, parallel_theta=0.23)
    strict_warn = dataclasses.replace(sorting.thresholds.warn, parallel_theta=0.24)
    strict = dataclasses.replace(sorting, thresholds=dataclasses.replace(
        sorting.thresholds, warn=strict_warn, reject=strict_reject))
    rig.streamer._guard = CycleGuard(strict)   # fault injection: the plan was checked looser
    rig.streamer.start(['chute_left'])
    result = rig.finish()
    assert result.code is ResultCode.GUARD_TRIPPED
    assert 'parallel_theta' in result.error.reason
    assert 0.0 < result.error.time < rig.streamer.planner.plan(
        joints_of(sorting, 'pick'), ['chute_left']).duration
    _assert_continuous(rig)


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
    real = rig.streamer._generator
    rig.streamer._generator = FailingAfter(real, 0, 'ErrorExecutionTimeCalculation')

    def stop_with_real_generator(*args):
        rig.streamer._generator = real
        real.set_stop(*args)
    rig.streamer._generator.set_stop = stop_with_real_generator
    result = rig.finish()
    assert result.code is ResultCode.RUCKIG_ERROR
    assert result.error.result_name == 'ErrorExecutionTimeCalculation'
    assert 'ErrorExecutionTimeCalculation' in result.message
    assert not result.succeeded
    _assert_at_rest(rig)
    _assert_continuous(rig)


def test_ruckig_failure_during_the_stop_holds_and_reports(sorting):
    """If even the stop fails, the goal ends as RUCKIG_ERROR and no more setpoints go out."""
    rig = Rig(sorting)
    rig.streamer.start(['chute_left'])
    rig.cycles(20)
    rig.streamer._generator = FailingAfter(rig.streamer._generator, 0, 'Error')
    rig.streamer._line = FailingAfter(rig.streamer._line, 0, 'Error')
    result = rig.finish()
    assert result.code is ResultCode.RUCKIG_ERROR and 'stop failed too' in result.message
    sent = rig.axes.sent
    rig.cycles(5)
    assert rig.axes.sent == sent


def test_goal_tolerance_and_goal_time(sorting):
    """Lagging axes settle within the goal time; an offset axis fails it after goal_time."""
    motion = config()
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


def test_speed_scaling_input_replans_the_rest_slower(sorting):
    """set_speed_scaling() mid-motion slows the rest down without a discontinuity."""
    fast = Rig(sorting)
    fast.streamer.start(['chute_right', 'pick'])
    fast_result = fast.finish()
    rig = Rig(sorting)
    rig.streamer.start(['chute_right', 'pick'])
    rig.cycles(25)
    rig.streamer.set_speed_scaling(0.4)
    result = rig.finish()
    assert result.succeeded
    assert result.time_from_start > 1.5 * fast_result.time_from_start
    assert rig.streamer.speed_scaling == 0.4
    _assert_continuous(rig)
    with pytest.raises(InvalidTargetError):
        rig.streamer.set_speed_scaling(0.0)
    assert rig.streamer.speed_scaling == 0.4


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


def test_runner_thread_streams_on_a_simulated_clock(sorting):
    """The runner thread loops step() on its clock until shut down (simulated time)."""
    rig = Rig(sorting)
    runner = StreamerRunner(rig.streamer, rig.clock).start()
    try:
        goal = rig.streamer.start(['chute_left'])
        for _ in range(100000):
            if rig.results:
                break
            runner._thread.join(0.001)
    finally:
        runner.shutdown()
    assert rig.results and rig.results[-1].goal_id == goal and rig.results[-1].succeeded
    assert runner.errors == []
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_left'), atol=1e-12)


def test_lookahead_preemption_switches_exactly_at_the_planned_cycle(sorting):
    """With lookahead the new goal takes over N cycles later, continuing the old plan's state."""
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append,
                                      lookahead_cycles=5)
    first = rig.streamer.start(['chute_left'], 'cartesian')
    old_plan = rig.streamer._goal.plan
    rig.cycles(20)
    second = rig.streamer.start(['chute_right'], 'cartesian')
    assert rig.streamer.active_goal_id == first and rig.results == []
    rig.cycles(5)
    assert rig.streamer.active_goal_id == first      # cycles 21..25 still run the old plan
    rig.cycles(1)
    assert rig.results[-1].goal_id == first and rig.results[-1].code is ResultCode.PREEMPTED
    assert rig.streamer.active_goal_id == second
    _, planned, _, _ = old_plan.samples()
    assert np.allclose(rig.history[1:26], planned[:25], atol=1e-12)
    assert np.max(np.abs(rig.history[26] - planned[25])) > 1e-7   # the new plan from here
    result = rig.finish()
    assert result.goal_id == second and result.succeeded
    _assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


def test_lookahead_past_the_plan_end_falls_back_to_an_immediate_switch(sorting):
    """If the running plan ends before the lookahead, the preemption is planned at once."""
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append,
                                      lookahead_cycles=500)
    first = rig.streamer.start(['chute_left'])
    rig.cycles(10)
    rig.streamer.start(['chute_right'])
    assert rig.results[-1].goal_id == first and rig.results[-1].code is ResultCode.PREEMPTED
    assert rig.finish().succeeded
    _assert_continuous(rig)
    with pytest.raises(InvalidTargetError, match='lookahead_cycles'):
        TrajectoryStreamer(rig.planner, rig.axes, lookahead_cycles=-1)


def test_stop_while_a_preemption_is_pending_cancels_both(sorting):
    """A stop before the switch cancels the pending goal and decelerates the running one."""
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append,
                                      lookahead_cycles=10)
    first = rig.streamer.start(['chute_right'])
    rig.cycles(15)
    second = rig.streamer.start(['chute_left'])
    rig.cycles(3)
    rig.streamer.stop()
    assert rig.results[-1].goal_id == second and rig.results[-1].code is ResultCode.CANCELED
    result = rig.finish()
    assert result.goal_id == first and result.code is ResultCode.CANCELED
    _assert_continuous(rig)


def test_preemption_from_another_thread_while_the_runner_streams(sorting):
    """Commands from another thread and cycles in the runner thread interleave safely."""
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append,
                                      lookahead_cycles=20)
    runner = StreamerRunner(rig.streamer, rig.clock).start()
    try:
        rig.streamer.start(['chute_left', 'pick', 'chute_right', 'pick'], speed_scaling=0.3)
        while rig.axes.sent < 30:
            runner._thread.join(0.0005)
        last = rig.streamer.start(['home'], 'cartesian')
        for _ in range(200000):
            if rig.results and rig.results[-1].goal_id == last:
                break
            runner._thread.join(0.0005)
    finally:
        runner.shutdown()
    assert rig.results[-1].goal_id == last and rig.results[-1].succeeded
    # Usually preempted; succeeded only if the runner finished the first goal while the
    # second was being planned (the threads are not paced by a real clock here).
    assert len(rig.results) == 2
    assert rig.results[0].code in {ResultCode.PREEMPTED, ResultCode.SUCCEEDED}
    assert np.allclose(rig.history[-1], joints_of(sorting, 'home'), atol=1e-12)
    _assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)
