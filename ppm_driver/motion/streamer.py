"""Goal commands of the fixed-rate trajectory streamer: start, preempt, stop, pause, resume, abort.

:class:`TrajectoryStreamer` has no thread and no clock of its own: :meth:`~TrajectoryStreamer
.step` runs one control cycle (:mod:`~ppm_driver.motion.execution`) when called with the
current time, so a ROS timer, the :class:`~ppm_driver.motion.runner.StreamerRunner` thread
(real clock) or a test loop (:class:`~ppm_driver.motion.clock.SimulatedClock`) can drive it.
Commands (:meth:`~TrajectoryStreamer.start`, ``stop``, ``pause``, ...) may come from other
threads; they take the same lock as a cycle, but only for as long as it takes to read or
change the state: no command ever plans while holding it, so ``step()``, ``stop()`` and
``abort()`` never wait for a planning. A command that plans (start, preempt, resume, speed
scaling) takes a snapshot of the state, plans outside the lock and installs the plan
atomically if the state is still the one it planned from; if not (cycles ran meanwhile, in
another thread) it plans again, looking ahead by the planning time.

Semantics follow joint_trajectory_controller: path and goal tolerances
(:mod:`~ppm_driver.motion.tolerances`), goal time tolerance, decelerate on cancel
(:mod:`~ppm_driver.motion.stopping`), a speed-scaling input. A goal that gives no speed
scaling always runs at the config's ``speed_scaling``.
"""

import dataclasses
import math
import threading
import time
from typing import Callable, List, Optional, Sequence, Union

import numpy as np

from ppm_driver.motion.axes import AxisInterface
from ppm_driver.motion.config import check_speed_scaling
from ppm_driver.motion.errors import InvalidTargetError, MotionError
from ppm_driver.motion.execution import Execution, Goal, PendingSwitch
from ppm_driver.motion.generator import MotionState
from ppm_driver.motion.plan import Plan, Waypoint
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.results import (
    Feedback, MotionResult, ResultCode, StreamerState, StreamerStats)
from ppm_driver.motion.spaces import MotionSpace, Target

#: A command whose snapshot went stale while it planned in a moving state plans again, looking
#: ahead by this many times the planning time it measured (in cycles, at least one more).
LOOKAHEAD_MARGIN = 2.0
#: Plannings a command tries while the state keeps changing under it.
MAX_PLAN_ATTEMPTS = 8
#: [s] longest wait for a stop in progress to end: a command given during a stop whose plan
#: from the stopping state went stale, or was rejected, plans again from where the stop ends.
STOP_WAIT = 10.0
STOPS = (StreamerState.STOPPING, StreamerState.PAUSING)


@dataclasses.dataclass
class _Snapshot:
    """What a command planned from: the state it saw and the start it gave the planner."""

    goal: Optional[Goal]
    state: StreamerState
    motion: Optional[MotionState]
    pending: Optional[PendingSwitch]
    plan: Optional[Plan]
    switch: Optional[int]       # None: install at once; else the running plan's cycle
    start: object               # MotionState (in start_space) or joints at rest
    start_space: MotionSpace
    history: Optional[np.ndarray]


class TrajectoryStreamer:
    """Streams checked plans to an :class:`AxisInterface`, one setpoint per :meth:`step`.

    :param planner: plans and checks motions (its config gives rate, limits, tolerances).
    :param axes: the drives (``servo.DriveSystem``, the cell's hub, a
        :class:`~ppm_driver.motion.axes.SyncAlignedAxes`) or :class:`SimulatedAxes`.
    :param on_feedback: called with a :class:`Feedback` after every active cycle.
    :param on_result: called with a :class:`MotionResult` when a goal ends.
    :param lookahead_cycles: how a command that plans while a goal moves takes over. 0: it
        plans from the current state and switches at once if no cycle ran meanwhile (one
        thread driving both commands and cycles), else it plans again N cycles ahead, N from
        the planning time it measured. N > 0: it plans from the state the running plan will
        have N cycles later and switches in exactly at that cycle, so setpoints keep flowing
        while it plans; if planning takes longer than N cycles it plans again further ahead.
        Choose N above the planning time (see bench/bench_motion.py). Planning never holds
        the lock that :meth:`step`, :meth:`stop` and :meth:`abort` take.

    :attr:`execution` is the state the cycles change (its generators and guard are where
    tests inject faults).
    """

    def __init__(self, planner: Planner, axes: AxisInterface,
                 on_feedback: Optional[Callable[[Feedback], None]] = None,
                 on_result: Optional[Callable[[MotionResult], None]] = None,
                 lookahead_cycles: int = 0):
        if isinstance(lookahead_cycles, bool) or not isinstance(lookahead_cycles, int) \
                or lookahead_cycles < 0:
            raise InvalidTargetError(f'lookahead_cycles must be an integer >= 0, got '
                                     f'{lookahead_cycles!r}')
        self.lookahead_cycles = lookahead_cycles
        self.planner = planner
        self.on_feedback = on_feedback
        self.on_result = on_result
        self.stats = StreamerStats()
        self._dt = planner.config.cycle_time
        self._lock = threading.RLock()
        self._next_goal_id = 1
        self._feedback: Optional[Feedback] = None
        self._last_result: Optional[MotionResult] = None
        self.execution = Execution(planner, axes, self.stats, self._report, self._publish)

    # ----------------------------------------------------------------- polled state
    @property
    def axes(self) -> AxisInterface:
        """Return the drives the setpoints go to (settable, e.g. to swap in a stand-in)."""
        return self.execution.axes

    @axes.setter
    def axes(self, axes: AxisInterface) -> None:
        with self._lock:
            self.execution.axes = axes

    @property
    def state(self) -> StreamerState:
        """Return the current :class:`StreamerState`."""
        return self.execution.state

    @property
    def feedback(self) -> Optional[Feedback]:
        """Return the feedback of the latest active cycle."""
        return self._feedback

    @property
    def last_result(self) -> Optional[MotionResult]:
        """Return the result of the latest goal that ended."""
        return self._last_result

    @property
    def active_goal_id(self) -> Optional[int]:
        """Return the id of the goal being executed, paused or settled, else None."""
        goal = self.execution.goal
        return None if goal is None else goal.goal_id

    @property
    def active_plan(self) -> Optional[Plan]:
        """Return the plan the active goal runs (None without a goal)."""
        goal = self.execution.goal
        return None if goal is None else goal.plan

    @property
    def speed_scaling(self) -> float:
        """Return the speed scaling of the active goal, or the config's default when idle."""
        goal = self.execution.goal
        return self.planner.config.speed_scaling if goal is None else goal.speed_scaling

    # ----------------------------------------------------------------- commands
    def start(self, waypoints: Sequence[Union[Waypoint, Target]],
              space: Union[MotionSpace, str] = MotionSpace.JOINT,
              speed_scaling: Optional[float] = None) -> int:
        """Plan, check and start a goal; return its id.

        ``speed_scaling`` None means the config's ``speed_scaling``, always (a goal's own
        scaling applies to that goal only). While another goal moves, this preempts it: the
        new plan starts from the current position, velocity and acceleration (no
        discontinuity) and the old goal ends as ``PREEMPTED``. Raises
        :class:`PlanRejectedError` (nothing changes, any running goal continues),
        :class:`InvalidTargetError` or :class:`RuckigError`.
        """
        space = MotionSpace.parse(space)
        points = [w if isinstance(w, Waypoint) else Waypoint(w) for w in waypoints]
        config = self.planner.config
        scaling = config.speed_scaling if speed_scaling is None else check_speed_scaling(
            speed_scaling, minimum=config.min_speed_scaling)
        return self._plan_and_install(points, space, scaling, rest_of=None)

    def stop(self) -> None:
        """Cancel the goal: decelerate to rest (jerk-limited), then end it as ``CANCELED``."""
        with self._lock:
            self.execution.drop_pending(ResultCode.CANCELED, 'canceled before it started')
            if self.execution.goal is None:
                return
            if self.execution.state in (StreamerState.PAUSED, StreamerState.SETTLING):
                self.execution.finish(ResultCode.CANCELED, 'canceled at rest')
            elif self.execution.state is not StreamerState.STOPPING:
                self.execution.begin_stop(ResultCode.CANCELED, None, StreamerState.STOPPING)

    def pause(self) -> None:
        """Decelerate to rest (jerk-limited) and keep the rest of the goal for :meth:`resume`."""
        with self._lock:
            self.execution.drop_pending(ResultCode.CANCELED, 'canceled before it started (pause)')
            if self.execution.state is StreamerState.MOVING:
                self.execution.begin_stop(None, None, StreamerState.PAUSING)

    def resume(self) -> None:
        """Continue a paused goal: replan from rest to its remaining waypoints.

        Raises :class:`PlanRejectedError` if the rest no longer passes the guards (stays
        paused) and :class:`InvalidTargetError` if nothing is paused.
        """
        with self._lock:
            goal = self.execution.goal
            if self.execution.state is not StreamerState.PAUSED:
                raise InvalidTargetError(f'resume() needs a paused goal, state is '
                                         f'{self.execution.state.value}')
        self._plan_and_install(None, goal.space, goal.speed_scaling, rest_of=goal)

    def abort(self, reason: str = 'aborted') -> None:
        """End the goal at once, without deceleration: no further setpoint is sent.

        For emergencies where the drives stop on their own (e.g. ``DriveSystem.quick_stop()``
        or a fault reaction); use :meth:`stop` for a controlled stop.
        """
        with self._lock:
            self.execution.drop_pending(ResultCode.ABORTED, reason)
            if self.execution.goal is not None:
                self.execution.finish(ResultCode.ABORTED, reason)

    def set_speed_scaling(self, speed_scaling: float) -> None:
        """Change the speed scaling of the active goal; a moving goal is replanned.

        The scaling applies to this goal only (later goals get theirs, or the default).
        Raises :class:`InvalidTargetError` for a value outside [min_speed_scaling, 1] or
        without an active goal, and :class:`PlanRejectedError` if the replanned rest fails
        the guards (nothing changes).
        """
        value = check_speed_scaling(speed_scaling,
                                    minimum=self.planner.config.min_speed_scaling)
        with self._lock:
            goal = self.execution.goal
            if goal is None:
                raise InvalidTargetError('set_speed_scaling() needs an active goal; a new '
                                         "goal's speed scaling is given to start()")
            if self.execution.state is not StreamerState.MOVING:
                goal.speed_scaling = value      # applies when it moves again (resume)
                return
        self._plan_and_install(None, goal.space, value, rest_of=goal)

    # ----------------------------------------------------------------- planning
    def _plan_and_install(self, points: Optional[List[Waypoint]], space: MotionSpace,
                          scaling: float, rest_of: Optional[Goal]) -> int:
        """Plan outside the lock, install under it if the state did not change; return id.

        ``rest_of`` None: a new goal through ``points``; else the rest of that (running or
        paused) goal is replanned at ``scaling``, and it keeps its id.
        """
        lookahead = self.lookahead_cycles
        for _ in range(MAX_PLAN_ATTEMPTS):
            with self._lock:
                if rest_of is not None and self.execution.goal is not rest_of:
                    raise InvalidTargetError(f'goal {rest_of.goal_id} is no longer active')
                snapshot = self._snapshot(lookahead)
                rest = points if rest_of is None else self._rest_waypoints(rest_of)
            began = time.perf_counter()
            plan = self.planner.plan(snapshot.start, rest, space, scaling,
                                     start_space=snapshot.start_space,
                                     history=snapshot.history)
            if (not plan.report.ok and snapshot.state in STOPS
                    and self._wait_while_stopping()):
                continue    # from the stop's moving state it failed: plan from where it ends
            plan.raise_if_rejected()
            planning = time.perf_counter() - began
            with self._lock:
                if self._unchanged(snapshot):
                    return self._install(snapshot, plan, rest, space, scaling, rest_of)
            if snapshot.state is StreamerState.MOVING:
                lookahead = max(lookahead,
                                math.ceil(LOOKAHEAD_MARGIN * planning / self._dt) + 1)
            elif snapshot.state in STOPS:
                self._wait_while_stopping()      # then plan from where the stop ended
        raise MotionError(f'the state kept changing while planning ({MAX_PLAN_ATTEMPTS} '
                          'attempts); nothing changed')

    def _wait_while_stopping(self) -> bool:
        """Wait (without the lock) for a stop in progress to end; return whether it did.

        Waits STOP_WAIT at most: the cycles run in another thread (or nobody steps).
        """
        deadline = time.monotonic() + STOP_WAIT
        while time.monotonic() < deadline:
            with self._lock:
                if self.execution.state not in STOPS:
                    return True
            time.sleep(self._dt)
        return False

    def _snapshot(self, lookahead: int) -> _Snapshot:
        """Return the state to plan from (call with the lock held)."""
        run = self.execution
        goal, state = run.goal, run.state
        common = dict(goal=goal, state=state, motion=run.motion, pending=run.pending,
                      plan=None if goal is None else goal.plan)
        if lookahead and state is StreamerState.MOVING:
            ahead = self._look_ahead(lookahead)
            if ahead is not None:
                switch, start, space, history = ahead
                return _Snapshot(switch=switch, start=start, start_space=space,
                                 history=history, **common)
        if goal is None or run.motion is None:
            start = MotionState.at_rest(np.asarray(self.axes.actual_positions(), dtype=float))
            return _Snapshot(switch=None, start=start, start_space=MotionSpace.JOINT,
                             history=None, **common)
        return _Snapshot(switch=None, start=run.current_state(), start_space=run.space,
                         history=np.array(run.history[-3:]), **common)

    def _unchanged(self, snapshot: _Snapshot) -> bool:
        """Return whether the plan made from ``snapshot`` still fits (lock held)."""
        run = self.execution
        if run.goal is not snapshot.goal or run.pending is not snapshot.pending:
            return False
        if snapshot.switch is not None:
            return (run.state is StreamerState.MOVING and run.goal.plan is snapshot.plan
                    and run.goal.plan_cycles < snapshot.switch)
        return run.state is snapshot.state and run.motion is snapshot.motion and (
            run.goal is None or run.goal.plan is snapshot.plan)

    def _install(self, snapshot: _Snapshot, plan: Plan, points: List[Waypoint],
                 space: MotionSpace, scaling: float, rest_of: Optional[Goal]) -> int:
        """Switch to ``plan`` now or at the snapshot's cycle (lock held); return the goal id."""
        goal = rest_of or self._new_goal(points, space, plan, scaling)
        if snapshot.switch is not None:
            self.execution.drop_pending(ResultCode.PREEMPTED, 'replaced before it started')
            self.execution.pending = PendingSwitch(snapshot.switch, goal, plan, points, scaling)
            return goal.goal_id
        self.execution.drop_pending(ResultCode.PREEMPTED, 'replaced before it started')
        self.execution.switch_to(goal, plan, points, scaling)
        return goal.goal_id

    def _rest_waypoints(self, goal: Goal) -> List[Waypoint]:
        """Return the waypoints a goal has not reached yet (lock held)."""
        segment = goal.plan.segments[min(goal.segment_index, len(goal.plan.segments) - 1)]
        return list(goal.waypoints[segment.waypoint_index:])

    def _new_goal(self, points: List[Waypoint], space: MotionSpace, plan: Plan,
                  scaling: float) -> Goal:
        goal = Goal(self._next_goal_id, points, space, plan, scaling)
        self._next_goal_id += 1
        return goal

    def _look_ahead(self, cycles: int):
        """Return (switch cycle, planned state, its space, joint history) or None (lock held).

        None when the running plan ends before the switch.
        """
        goal = self.execution.goal
        switch = goal.plan_cycles + cycles
        try:
            segment, state = goal.plan.state_at(switch)
        except InvalidTargetError:
            return None
        history = np.array([goal.plan_history[cycle + 2] if cycle <= 0
                            else goal.plan.joints_at(cycle)
                            for cycle in range(switch - 2, switch + 1)])
        return switch, state, segment.space, history

    # ----------------------------------------------------------------- the cycle
    def step(self, now: float) -> Optional[Feedback]:
        """Run one control cycle at time ``now`` [s] of the driving clock.

        Calls earlier than half a period after the previous cycle are ignored (returns None);
        a call more than 1.5 periods late is counted in :attr:`stats` (no cycle is skipped
        or doubled: the drives get one setpoint per call). Re-raises an exception of the
        axes after ending the goal as ``AXIS_FAULT``.
        """
        with self._lock:
            return self.execution.step(now)

    def _report(self, result: MotionResult) -> None:
        self._last_result = result
        if self.on_result is not None:
            self.on_result(result)

    def _publish(self, feedback: Feedback) -> None:
        self._feedback = feedback
        if self.on_feedback is not None:
            self.on_feedback(feedback)
