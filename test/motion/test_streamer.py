"""Streaming with a simulated clock: execution, preemption, stop, pause, faults, tolerances."""

import dataclasses

import numpy as np
import pytest

from ppm_driver.kinematics import Joints, load_geometry, Pose, solve_forward, solve_inverse
from ppm_driver.motion.axes import SimulatedAxes
from ppm_driver.motion.clock import MonotonicClock, SimulatedClock
from ppm_driver.motion.config import SingularityPolicy, Tolerances
from ppm_driver.motion.errors import (
    AxisFaultError, GoalToleranceError, GuardTripError, InvalidTargetError, PlanRejectedError,
    RuckigError, SetpointRefusedError)
from ppm_driver.motion.cycle_guard import CycleGuard
from ppm_driver.motion.guards import Violation, ViolationKind
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.spaces import MotionSpace
from ppm_driver.motion.streamer import (
    ResultCode, run_until_idle, StreamerRunner, StreamerState, TrajectoryStreamer)

from .motion_fixtures import (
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
    rig.cycles(120)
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
    strict = dataclasses.replace(config(), singularity=SingularityPolicy(False, 0.98))
    rig = Rig(sorting, strict)
    goal = rig.streamer.start(['chute_right'])           # clear of every warn threshold
    rig.cycles(20)
    with pytest.raises(PlanRejectedError) as caught:     # through the theta warning band
        rig.streamer.start(['chute_left'])
    assert caught.value.first_violation_time is not None and 'warning band' in str(caught.value)
    with pytest.raises(InvalidTargetError, match='needs assembly mode'):
        rig.streamer.start([Pose(0.0, 0.5, -np.pi / 4)], 'cartesian')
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


def test_speed_scaling_input_replans_the_rest_slower(sorting):
    """set_speed_scaling() mid-motion slows the rest down without a discontinuity."""
    fast = Rig(sorting)
    fast.streamer.start(['chute_right', 'pick'])
    fast_result = fast.finish()
    rig = Rig(sorting)
    rig.streamer.start(['chute_right', 'pick'])
    rig.cycles(25)
    rig.streamer.set_speed_scaling(0.4)
    assert rig.streamer.speed_scaling == 0.4
    with pytest.raises(InvalidTargetError):
        rig.streamer.set_speed_scaling(0.0)
    assert rig.streamer.speed_scaling == 0.4
    result = rig.finish()
    assert result.succeeded
    assert result.time_from_start > 1.5 * fast_result.time_from_start
    _assert_continuous(rig)
    assert rig.streamer.speed_scaling == 1.0          # the goal's, not a new default
    with pytest.raises(InvalidTargetError, match='needs an active goal'):
        rig.streamer.set_speed_scaling(0.5)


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


def wait_for_a_result(rig, runner) -> None:
    """Let the runner thread cycle until the rig has a result (bounded; no wall-time claim)."""
    for _ in range(100000):
        if rig.results:
            return
        runner._thread.join(0.001)


def test_runner_thread_streams_on_a_simulated_clock(sorting):
    """The runner thread loops step() on its clock until shut down (simulated time)."""
    rig = Rig(sorting)
    runner = StreamerRunner(rig.streamer, rig.clock).start()
    try:
        goal = rig.streamer.start(['chute_left'])
        wait_for_a_result(rig, runner)
    finally:
        runner.shutdown()
    assert rig.results and rig.results[-1].goal_id == goal and rig.results[-1].succeeded
    assert runner.errors == []
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_left'), atol=1e-12)


class MissingClock(SimulatedClock):
    """A simulated clock that reports ``missed`` cycles once ``axes`` got ``after`` setpoints."""

    def __init__(self, axes: SimulatedAxes, after: int, missed: int) -> None:
        super().__init__()
        self.axes, self.after, self.missed = axes, after, missed

    def take_missed(self) -> int:
        """Report the missed cycles once, at the chosen setpoint."""
        if self.axes.sent < self.after or not self.missed:
            return 0
        missed, self.missed = self.missed, 0
        return missed


def test_runner_aborts_a_moving_goal_when_setpoints_were_missed(sorting):
    """Cycles the drives got no setpoint for: the goal ends, no setpoint after the gap."""
    rig = Rig(sorting)
    clock = MissingClock(rig.axes, after=40, missed=7)
    runner = StreamerRunner(rig.streamer, clock).start()
    try:
        rig.streamer.start(['chute_left'])
        wait_for_a_result(rig, runner)
        sent_at_end = rig.axes.sent
        runner._thread.join(0.05)
    finally:
        runner.shutdown()
    result = rig.results[-1]
    assert result.code is ResultCode.ABORTED and '7 cycle(s)' in result.message
    assert 'held the last setpoint' in result.message
    assert sent_at_end == 40 and rig.axes.sent == sent_at_end
    assert not np.allclose(rig.history[-1], joints_of(sorting, 'chute_left'), atol=1e-3)


def test_runner_ignores_missed_cycles_without_a_goal_in_motion(sorting):
    """A missed cycle while settled or idle costs nothing: the goal still succeeds."""
    rig = Rig(sorting)
    clock = MissingClock(rig.axes, after=0, missed=3)
    runner = StreamerRunner(rig.streamer, clock).start()
    try:
        runner._thread.join(0.05)                 # idle when the clock reports the miss
        rig.streamer.start(['chute_left'])
        wait_for_a_result(rig, runner)
    finally:
        runner.shutdown()
    assert rig.results[-1].succeeded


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
    runner = StreamerRunner(rig.streamer, MonotonicClock()).start()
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
    # The runner cycles in real time (the lookahead counts cycles of the planning time):
    # the second goal takes over the first long before it could end.
    assert len(rig.results) == 2
    assert rig.results[0].code is ResultCode.PREEMPTED
    assert np.allclose(rig.history[-1], joints_of(sorting, 'home'), atol=1e-12)
    _assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


# ---------------------------------------------------------------- issue 8: goals and locking

def test_a_goal_without_scaling_always_gets_the_configured_default(sorting):
    """A goal's own speed scaling never becomes the default of later goals (issue 8, 3)."""
    default = dataclasses.replace(config(), speed_scaling=0.5)
    rig = Rig(sorting, default)
    rig.streamer.start(['chute_right'])
    at_default = rig.finish()
    durations = {}
    for scaling in (0.2, 1.0):
        rig.streamer.start(['pick'], speed_scaling=scaling)
        assert rig.streamer.speed_scaling == scaling
        rig.finish()
        goal = rig.streamer.start(['chute_right'])           # None: the default, 0.5
        assert rig.streamer.speed_scaling == 0.5
        durations[scaling] = rig.finish().time_from_start
        assert {f.speed_scaling for f in rig.feedback if f.goal_id == goal} == {0.5}
        assert rig.streamer.speed_scaling == 0.5             # idle: the default
    assert durations[0.2] == pytest.approx(at_default.time_from_start)
    assert durations[1.0] == pytest.approx(at_default.time_from_start)
    with pytest.raises(InvalidTargetError, match='min_speed_scaling'):
        rig.streamer.start(['pick'], speed_scaling=0.01)


class _GatedPlanner(Planner):
    """A planner whose plan() waits for ``gate`` (a planning that takes as long as we like)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        import threading
        self.gate = threading.Event()
        self.entered = threading.Event()

    def plan(self, *args, **kwargs):
        self.entered.set()
        assert self.gate.wait(10.0)
        return super().plan(*args, **kwargs)


def _in_thread(function, *args):
    """Run ``function`` in a thread; return (thread, results list, errors list)."""
    import threading
    results, errors = [], []

    def run():
        try:
            results.append(function(*args))
        except Exception as error:  # noqa: B902 - handed to the test
            errors.append(error)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, results, errors


@pytest.mark.parametrize('lookahead', [0, 10])
def test_no_planning_holds_the_lock_of_step_stop_and_abort(sorting, lookahead):
    """While a start() plans, step(), stop() and abort() run at once (issue 8, 2)."""
    rig = Rig(sorting)
    planner = _GatedPlanner(sorting, rig.config)
    rig.streamer = TrajectoryStreamer(planner, rig.axes, on_result=rig.results.append,
                                      lookahead_cycles=lookahead)
    planner.gate.set()
    first = rig.streamer.start(['chute_left'])
    rig.cycles(10)
    planner.gate.clear()
    planner.entered.clear()
    thread, started, errors = _in_thread(rig.streamer.start, ['chute_right'])
    assert planner.entered.wait(5.0)
    sent = rig.axes.sent
    rig.cycles(5)                                # cycles run while the preemption plans
    assert rig.axes.sent == sent + 5
    stopper, _, stop_errors = _in_thread(rig.streamer.stop)
    stopper.join(2.0)
    assert not stopper.is_alive() and stop_errors == []
    assert rig.streamer.state is StreamerState.STOPPING
    aborter, _, _ = _in_thread(rig.streamer.abort, 'test')
    aborter.join(2.0)
    assert not aborter.is_alive() and rig.results[-1].goal_id == first
    assert rig.results[-1].code is ResultCode.ABORTED
    planner.gate.set()                           # the planning ends: the state changed, so
    thread.join(10.0)                            # it plans again from rest and installs
    assert not thread.is_alive() and errors == [] and started
    assert rig.streamer.active_goal_id == started[0]
    result = rig.finish()
    assert result.goal_id == started[0] and result.succeeded
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_right'), atol=1e-12)


def test_start_from_idle_plans_outside_the_lock(sorting):
    """From idle too: a slow planning does not block stop(), abort() or step()."""
    rig = Rig(sorting)
    planner = _GatedPlanner(sorting, rig.config)
    rig.streamer = TrajectoryStreamer(planner, rig.axes, on_result=rig.results.append)
    thread, started, errors = _in_thread(rig.streamer.start, ['chute_left'])
    assert planner.entered.wait(5.0)
    for command in (rig.streamer.stop, rig.streamer.abort, lambda: rig.cycles(3)):
        worker, _, _ = _in_thread(command)
        worker.join(2.0)
        assert not worker.is_alive()
    assert rig.streamer.active_goal_id is None and rig.axes.sent == 0
    planner.gate.set()
    thread.join(10.0)
    assert errors == [] and rig.finish().goal_id == started[0]


def test_a_preemption_from_another_thread_without_lookahead_looks_ahead(sorting):
    """lookahead_cycles=0 with the runner in another thread: planned again further ahead."""
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append)
    planner = rig.streamer.planner
    calls = []
    original = planner.plan

    def counting(*args, **kwargs):
        calls.append(kwargs.get('start_space'))
        import time
        time.sleep(0.02)                 # slower than a few cycles of the runner
        return original(*args, **kwargs)
    rig.streamer.start(['chute_left', 'pick', 'chute_right'], speed_scaling=0.3)
    planner.plan = counting
    runner = StreamerRunner(rig.streamer, MonotonicClock()).start()
    try:
        while rig.axes.sent < 30:
            runner._thread.join(0.0005)
        last = rig.streamer.start(['home'])
        for _ in range(200000):
            if rig.results and rig.results[-1].goal_id == last:
                break
            runner._thread.join(0.0005)
    finally:
        runner.shutdown()
    assert rig.results[-1].goal_id == last and rig.results[-1].succeeded
    assert len(calls) >= 2                  # the first plan went stale, then it looked ahead
    _assert_continuous(rig)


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
    _assert_at_rest(rig)
    _assert_continuous(rig)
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
    assert streamer._guard._limits is planner.position_limits


def _start_during_a_stop(sorting, planner_wrapper=None):
    """Stop a fast move to chute_right_2 from this thread, then ask for home at once.

    The runner cycles in another thread in real time; ``planner_wrapper(plan)`` wraps the
    planner's plan() once the first goal is planned. Return (rig, first id, second id).
    """
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append)
    first = rig.streamer.start(['chute_right_2'])
    if planner_wrapper is not None:
        rig.streamer.planner.plan = planner_wrapper(rig.streamer.planner.plan)
    runner = StreamerRunner(rig.streamer, MonotonicClock()).start()
    try:
        while rig.axes.sent < 60:
            runner._thread.join(0.0005)
        rig.streamer.stop()
        second = rig.streamer.start(['home'])
        for _ in range(200000):
            if rig.results and rig.results[-1].goal_id == second:
                break
            runner._thread.join(0.0005)
    finally:
        runner.shutdown()
    return rig, first, second


def test_a_goal_sent_while_a_stop_runs_in_another_thread_starts_after_it(sorting):
    """start() during a stop (runner thread): the stale plan waits for the stop, then goes."""
    rig, first, second = _start_during_a_stop(sorting)
    codes = {result.goal_id: result.code for result in rig.results}
    # canceled when the stop ended first, preempted when the new plan took over the stop
    assert codes[first] in {ResultCode.CANCELED, ResultCode.PREEMPTED}
    assert codes[second] is ResultCode.SUCCEEDED
    assert np.allclose(rig.history[-1], joints_of(sorting, 'home'), atol=1e-12)
    _assert_continuous(rig)


def test_a_goal_whose_plan_from_a_stopping_state_fails_plans_from_where_the_stop_ends(sorting):
    """A stop's moving state is only a start if its plan passes; else the goal waits for rest.

    The CI saw a plan from a fast stop run out of the workspace (momentum) although the same
    goal from rest was fine. Here every plan from a moving start is made to fail.
    """
    starts = []

    def rejecting_from_motion(original):
        def plan(start, *args, **kwargs):
            made = original(start, *args, **kwargs)
            starts.append(bool(np.any(start.velocity)))
            if not starts[-1]:
                return made
            failed = Violation(ViolationKind.WORKSPACE, 0.1, 'made to fail by the test')
            return dataclasses.replace(
                made, report=dataclasses.replace(made.report, violations=(failed,)))
        return plan
    rig, first, second = _start_during_a_stop(sorting, rejecting_from_motion)
    codes = {result.goal_id: result.code for result in rig.results}
    # canceled when the stop ended first, preempted when the new plan took over the stop
    assert codes[first] in {ResultCode.CANCELED, ResultCode.PREEMPTED}
    assert codes[second] is ResultCode.SUCCEEDED
    assert starts[0] and not starts[-1]       # refused from the stopping state, then from rest
    assert np.allclose(rig.history[-1], joints_of(sorting, 'home'), atol=1e-12)
    _assert_continuous(rig)


class AnsweringAxes(SimulatedAxes):
    """Axes that lag ``lag_cycles`` and say which setpoint their positions answer (by SYNC)."""

    def answered_setpoint(self):
        """Return the setpoint the latest positions are: the one ``lag_cycles`` sends back."""
        history = self.history
        return history[max(0, len(history) - 1 - self._lag)]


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
