"""Goal commands: preemption, lookahead, pause/resume, abort, speed scaling, locking."""

import dataclasses

import numpy as np
import pytest

from ppm_driver.kinematics import Pose
from ppm_driver.motion.clock import MonotonicClock
from ppm_driver.motion.config import SingularityPolicy
from ppm_driver.motion.errors import InvalidTargetError, PlanRejectedError
from ppm_driver.motion.guards import Violation, ViolationKind
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.results import ResultCode, StreamerState
from ppm_driver.motion.runner import StreamerRunner
from ppm_driver.motion.streamer import TrajectoryStreamer

from .motion_fixtures import assert_setpoints_pass_guards, config, joints_of
from .streamer_rig import assert_continuous, Rig


@pytest.mark.parametrize('space', ['joint', 'cartesian'])
@pytest.mark.parametrize('cycles', [10, 37, 60])
def test_preemption_replans_from_the_current_state_smoothly(sorting, space, cycles):
    """A new target mid-motion continues from position, velocity and acceleration."""
    rig = Rig(sorting)
    first = rig.streamer.start(['chute_left'], space)
    rig.cycles(cycles)
    moving = rig.streamer.execution.motion
    assert not moving.is_at_rest()
    second = rig.streamer.start(['chute_right'], space)
    assert rig.results[-1].goal_id == first and rig.results[-1].code is ResultCode.PREEMPTED
    result = rig.finish()
    assert result.goal_id == second and result.succeeded
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_right'), atol=1e-12)
    assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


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
    assert_continuous(rig)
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
    assert_continuous(rig)
    assert rig.streamer.speed_scaling == 1.0          # the goal's, not a new default
    with pytest.raises(InvalidTargetError, match='needs an active goal'):
        rig.streamer.set_speed_scaling(0.5)


def test_lookahead_preemption_switches_exactly_at_the_planned_cycle(sorting):
    """With lookahead the new goal takes over N cycles later, continuing the old plan's state."""
    rig = Rig(sorting)
    rig.streamer = TrajectoryStreamer(rig.planner, rig.axes, on_result=rig.results.append,
                                      lookahead_cycles=5)
    first = rig.streamer.start(['chute_left'], 'cartesian')
    old_plan = rig.streamer.active_plan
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
    assert_continuous(rig)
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
    assert_continuous(rig)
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
    assert_continuous(rig)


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
    assert_continuous(rig)
    assert_setpoints_pass_guards(sorting, rig.history)


def test_a_goal_without_scaling_always_gets_the_configured_default(sorting):
    """A goal's own speed scaling never becomes the default of later goals ."""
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
    """While a start() plans, step(), stop() and abort() run at once."""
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
    assert_continuous(rig)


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
    assert_continuous(rig)


def test_a_goal_whose_plan_from_a_stopping_state_fails_plans_from_where_the_stop_ends(sorting):
    """A stop's moving state is only a start if its plan passes; else the goal waits for rest.

    A plan from a fast stop can leave the workspace (momentum) where the same goal from rest
    does not. Here every plan from a moving start is made to fail.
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
    assert_continuous(rig)
