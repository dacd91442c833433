"""Fixed-rate streaming of checked trajectories to the drives, with pause, resume, stop, abort.

:class:`TrajectoryStreamer` has no thread and no clock of its own: :meth:`~TrajectoryStreamer
.step` runs one control cycle when called with the current time, so a ROS timer, the
:class:`StreamerRunner` thread (real clock) or a test loop (:class:`~ppm_driver.motion.clock
.SimulatedClock`) can drive it. Commands (:meth:`~TrajectoryStreamer.start`, ``stop``,
``pause``, ...) may come from other threads; they take the same lock as a cycle, but only for
as long as it takes to read or change the state: no command ever plans while holding it, so
``step()``, ``stop()`` and ``abort()`` never wait for a planning. A command that plans (start,
preempt, resume, speed scaling) takes a snapshot of the state, plans outside the lock and
installs the plan atomically if the state is still the one it planned from; if not (cycles
ran meanwhile, in another thread) it plans again, looking ahead by the planning time.

One cycle while moving: Ruckig ``update`` -> the other space (IK of the working mode or FK of
the assembly mode) -> :class:`~ppm_driver.motion.cycle_guard.CycleGuard` and the path tolerance ->
``send_setpoints``. A guard trip, a negative Ruckig result, ``stop()`` or ``pause()`` switch to a
jerk-limited stop from the current position, velocity and acceleration (Ruckig's velocity
interface, target velocity 0): along the running segment's straight line where the state lies
on it, so the stop stays on the path the guards checked, else of the three sliders in joint
space with the full drive limits.
Semantics follow joint_trajectory_controller: path and goal tolerances, goal time tolerance,
decelerate on cancel, a speed-scaling input. A goal that gives no speed scaling always runs at
the config's ``speed_scaling``. A setpoint the drives refuse (:class:`SetpointRefusedError`
from ``send_setpoints``) is not retried: the axes stop jerk-limited from the last accepted
setpoint and the goal ends ``SETPOINT_REFUSED``.
"""

import dataclasses
import math
import threading
import time
from typing import Callable, List, Optional, Sequence, Tuple, Union

import numpy as np

from ppm_driver.kinematics import KinematicsError
from ppm_driver.motion.axes import AxisInterface
from ppm_driver.motion.config import check_speed_scaling, Limits
from ppm_driver.motion.errors import (
    GoalToleranceError, GuardTripError, InvalidTargetError, MotionError, RuckigError,
    SetpointRefusedError)
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
from ppm_driver.motion.cycle_guard import CycleGuard
from ppm_driver.motion.planner import Plan, Planner, Waypoint
from ppm_driver.motion.results import (
    Feedback, MotionResult, ResultCode, StreamerState, StreamerStats)
from ppm_driver.motion.runner import run_until_idle, StreamerRunner
from ppm_driver.motion.spaces import convert_state, MotionSpace, Target

__all__ = ['Feedback', 'MotionResult', 'ResultCode', 'run_until_idle', 'StreamerRunner',
           'StreamerState', 'StreamerStats', 'TrajectoryStreamer']

LATE_CYCLE_FACTOR = 1.5        # a cycle later than this many periods counts as late
COLLINEAR_TOLERANCE = 1e-9     # relative: a state this close to its segment's line is on it
EARLY_CYCLE_FRACTION = 0.5     # step() ignores calls earlier than this fraction of a period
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
class _Goal:
    goal_id: int
    waypoints: List[Waypoint]
    space: MotionSpace
    plan: Plan
    speed_scaling: float
    segment_index: int = 0
    plan_cycles: int = 0        # cycles executed in the current plan
    plan_history: Optional[np.ndarray] = None  # the 3 setpoints before the plan [m]
    goal_time: float = 0.0      # time executed since the goal started [s]
    settle_time: float = 0.0
    stop_code: Optional[ResultCode] = None
    stop_error: Optional[BaseException] = None


@dataclasses.dataclass
class _Pending:
    switch_cycles: int          # switch when the running plan has executed this many cycles
    goal: _Goal                 # a new goal, or the running one with its rest replanned
    plan: Plan
    waypoints: List[Waypoint]
    speed_scaling: float


@dataclasses.dataclass
class _Snapshot:
    """What a command planned from: the state it saw and the start it gave the planner."""

    goal: Optional[_Goal]
    state: StreamerState
    motion: Optional[MotionState]
    pending: Optional[_Pending]
    plan: Optional[Plan]
    switch: Optional[int]       # None: install at once; else the running plan's cycle
    start: object               # MotionState (in start_space) or joints at rest
    start_space: MotionSpace
    history: Optional[np.ndarray]


class TrajectoryStreamer:
    """Streams checked plans to an :class:`AxisInterface`, one setpoint per :meth:`step`.

    :param planner: plans and checks motions (its config gives rate, limits, tolerances).
    :param axes: the drives (``servo.DriveSystem``) or :class:`SimulatedAxes`.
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
        self._pending: Optional[_Pending] = None
        self.planner = planner
        self.axes = axes
        self.on_feedback = on_feedback
        self.on_result = on_result
        self.stats = StreamerStats()
        config = planner.config
        self._dt = config.cycle_time
        self._tolerances = config.tolerances
        self._generator = JerkLimitedGenerator(self._dt)
        self._line = JerkLimitedGenerator(self._dt, dofs=1)   # stops along a segment's line
        self._stop_mode: Optional[str] = None   # None, 'line', 'finish' or 'sliders'
        self._stop_origin = self._stop_unit = None
        self._guard = CycleGuard(planner.geometry, planner.position_limits)
        self._lock = threading.RLock()
        self._state = StreamerState.IDLE
        self._goal: Optional[_Goal] = None
        self._next_goal_id = 1
        self._space = MotionSpace.JOINT
        self._motion: Optional[MotionState] = None      # state in self._space
        self._joints: Optional[np.ndarray] = None        # last setpoint sent [m]
        self._history: List[np.ndarray] = []             # last setpoints sent [m]
        self._history_length = max(3, self._tolerances.feedback_delay_cycles)
        self._next_due: Optional[float] = None
        self._feedback: Optional[Feedback] = None
        self._last_result: Optional[MotionResult] = None

    # ----------------------------------------------------------------- polled state
    @property
    def state(self) -> StreamerState:
        """Return the current :class:`StreamerState`."""
        return self._state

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
        return None if self._goal is None else self._goal.goal_id

    @property
    def speed_scaling(self) -> float:
        """Return the speed scaling of the active goal, or the config's default when idle."""
        goal = self._goal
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
            self._drop_pending(ResultCode.CANCELED, 'canceled before it started')
            if self._goal is None:
                return
            if self._state is StreamerState.PAUSED or self._state is StreamerState.SETTLING:
                self._finish(ResultCode.CANCELED, 'canceled at rest')
            elif self._state is not StreamerState.STOPPING:
                self._begin_stop(ResultCode.CANCELED, None, StreamerState.STOPPING)

    def pause(self) -> None:
        """Decelerate to rest (jerk-limited) and keep the rest of the goal for :meth:`resume`."""
        with self._lock:
            self._drop_pending(ResultCode.CANCELED, 'canceled before it started (pause)')
            if self._state is StreamerState.MOVING:
                self._begin_stop(None, None, StreamerState.PAUSING)

    def resume(self) -> None:
        """Continue a paused goal: replan from rest to its remaining waypoints.

        Raises :class:`PlanRejectedError` if the rest no longer passes the guards (stays
        paused) and :class:`InvalidTargetError` if nothing is paused.
        """
        with self._lock:
            goal = self._goal
            if self._state is not StreamerState.PAUSED:
                raise InvalidTargetError(f'resume() needs a paused goal, state is '
                                         f'{self._state.value}')
        self._plan_and_install(None, goal.space, goal.speed_scaling, rest_of=goal)

    def abort(self, reason: str = 'aborted') -> None:
        """End the goal at once, without deceleration: no further setpoint is sent.

        For emergencies where the drives stop on their own (e.g. ``DriveSystem.quick_stop()``
        or a fault reaction); use :meth:`stop` for a controlled stop.
        """
        with self._lock:
            self._drop_pending(ResultCode.ABORTED, reason)
            if self._goal is not None:
                self._finish(ResultCode.ABORTED, reason)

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
            goal = self._goal
            if goal is None:
                raise InvalidTargetError('set_speed_scaling() needs an active goal; a new '
                                         "goal's speed scaling is given to start()")
            if self._state is not StreamerState.MOVING:
                goal.speed_scaling = value      # applies when it moves again (resume)
                return
        self._plan_and_install(None, goal.space, value, rest_of=goal)

    # ----------------------------------------------------------------- planning
    def _plan_and_install(self, points: Optional[List[Waypoint]], space: MotionSpace,
                          scaling: float, rest_of: Optional[_Goal]) -> int:
        """Plan outside the lock, install under it if the state did not change; return id.

        ``rest_of`` None: a new goal through ``points``; else the rest of that (running or
        paused) goal is replanned at ``scaling``, and it keeps its id.
        """
        lookahead = self.lookahead_cycles
        for _ in range(MAX_PLAN_ATTEMPTS):
            with self._lock:
                if rest_of is not None and self._goal is not rest_of:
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
                if self._state not in STOPS:
                    return True
            time.sleep(self._dt)
        return False

    def _snapshot(self, lookahead: int) -> _Snapshot:
        """Return the state to plan from (call with the lock held)."""
        goal, state = self._goal, self._state
        common = dict(goal=goal, state=state, motion=self._motion, pending=self._pending,
                      plan=None if goal is None else goal.plan)
        if lookahead and state is StreamerState.MOVING:
            ahead = self._look_ahead(lookahead)
            if ahead is not None:
                switch, start, space, history = ahead
                return _Snapshot(switch=switch, start=start, start_space=space,
                                 history=history, **common)
        if goal is None or self._motion is None:
            start = MotionState.at_rest(np.asarray(self.axes.actual_positions(), dtype=float))
            return _Snapshot(switch=None, start=start, start_space=MotionSpace.JOINT,
                             history=None, **common)
        return _Snapshot(switch=None, start=self._current_state(), start_space=self._space,
                         history=np.array(self._history[-3:]), **common)

    def _unchanged(self, snapshot: _Snapshot) -> bool:
        """Return whether the plan made from ``snapshot`` still fits (lock held)."""
        if self._goal is not snapshot.goal or self._pending is not snapshot.pending:
            return False
        if snapshot.switch is not None:
            return (self._state is StreamerState.MOVING and self._goal.plan is snapshot.plan
                    and self._goal.plan_cycles < snapshot.switch)
        return self._state is snapshot.state and self._motion is snapshot.motion and (
            self._goal is None or self._goal.plan is snapshot.plan)

    def _install(self, snapshot: _Snapshot, plan: Plan, points: List[Waypoint],
                 space: MotionSpace, scaling: float, rest_of: Optional[_Goal]) -> int:
        """Switch to ``plan`` now or at the snapshot's cycle (lock held); return the goal id."""
        goal = rest_of or self._new_goal(points, space, plan, scaling)
        if snapshot.switch is not None:
            self._drop_pending(ResultCode.PREEMPTED, 'replaced before it started')
            self._pending = _Pending(snapshot.switch, goal, plan, points, scaling)
            return goal.goal_id
        self._drop_pending(ResultCode.PREEMPTED, 'replaced before it started')
        self._switch_to(goal, plan, points, scaling)
        return goal.goal_id

    def _switch_to(self, goal: _Goal, plan: Plan, points: List[Waypoint],
                   scaling: float) -> None:
        """Make ``plan`` the one that runs: a new goal replaces the old, or a goal's rest."""
        if goal is not self._goal:
            self._replace_goal(goal.goal_id)
        goal.waypoints, goal.plan, goal.speed_scaling = points, plan, scaling
        goal.segment_index = 0
        goal.plan_cycles = 0
        self._begin_plan(goal)

    def _rest_waypoints(self, goal: _Goal) -> List[Waypoint]:
        """Return the waypoints a goal has not reached yet (lock held)."""
        segment = goal.plan.segments[min(goal.segment_index, len(goal.plan.segments) - 1)]
        return list(goal.waypoints[segment.waypoint_index:])

    def _new_goal(self, points: List[Waypoint], space: MotionSpace, plan: Plan,
                  scaling: float) -> _Goal:
        goal = _Goal(self._next_goal_id, points, space, plan, scaling)
        self._next_goal_id += 1
        return goal

    def _replace_goal(self, new_id: int) -> None:
        """End the running goal (if any) because goal ``new_id`` takes over."""
        old = self._goal
        if old is None:
            self._joints = None  # the new goal starts from rest at the measured position
            return
        code = old.stop_code if old.stop_code not in (None, ResultCode.CANCELED) \
            else ResultCode.PREEMPTED
        self._finish(code, f'goal {old.goal_id} replaced by goal {new_id}', old.stop_error,
                     keep_state=True)

    def _look_ahead(self, cycles: int):
        """Return (switch cycle, planned state, its space, joint history) or None (lock held).

        None when the running plan ends before the switch.
        """
        goal = self._goal
        switch = goal.plan_cycles + cycles
        try:
            segment, state = goal.plan.state_at(switch)
        except InvalidTargetError:
            return None
        history = np.array([goal.plan_history[cycle + 2] if cycle <= 0
                            else goal.plan.joints_at(cycle)
                            for cycle in range(switch - 2, switch + 1)])
        return switch, state, segment.space, history

    def _drop_pending(self, code: ResultCode, message: str) -> None:
        """Forget a switch that has not happened and report its goal if it is a new one."""
        pending, self._pending = self._pending, None
        if pending is not None and pending.goal is not self._goal:
            self._report(MotionResult(pending.goal.goal_id, code, message, 0.0,
                                      tuple(map(float, self._joints))))

    def _install_pending(self) -> None:
        pending, self._pending = self._pending, None
        self._switch_to(pending.goal, pending.plan, pending.waypoints, pending.speed_scaling)

    # ----------------------------------------------------------------- the cycle
    def step(self, now: float) -> Optional[Feedback]:
        """Run one control cycle at time ``now`` [s] of the driving clock.

        Calls earlier than half a period after the previous cycle are ignored (returns None);
        a call more than 1.5 periods late is counted in :attr:`stats` (no cycle is skipped
        or doubled: the drives get one setpoint per call). Re-raises an exception of the
        axes after ending the goal as ``AXIS_FAULT``.
        """
        with self._lock:
            if self._next_due is not None:
                if now < self._next_due - EARLY_CYCLE_FRACTION * self._dt:
                    return None
                if now > self._next_due + (LATE_CYCLE_FACTOR - 1.0) * self._dt:
                    self.stats.late_cycles += 1
                    self._next_due = now
            self._next_due = (now if self._next_due is None else self._next_due) + self._dt
            self.stats.cycles += 1
            if self._goal is None or self._state is StreamerState.PAUSED:
                return None
            try:
                actual = np.asarray(self.axes.actual_positions(), dtype=float)
            except Exception as error:  # drive faults pass through unchanged (see errors.py)
                self._finish(ResultCode.AXIS_FAULT, f'axes gave no position: {error}', error)
                raise
            if self._state is StreamerState.SETTLING:
                return self._settle(actual)
            return self._move(actual)

    def _move(self, actual: np.ndarray) -> Optional[Feedback]:
        if self._pending is not None and self._state is StreamerState.MOVING \
                and self._goal.plan_cycles == self._pending.switch_cycles:
            self._install_pending()
        goal = self._goal
        check = None
        try:
            if self._stop_mode == 'line':
                along, finished = self._line.update()
                unit = self._stop_unit
                state = MotionState(self._stop_origin + unit * along.position[0],
                                    unit * along.velocity[0], unit * along.acceleration[0],
                                    unit * along.jerk[0])
            else:
                state, finished = self._generator.update()
        except RuckigError as error:
            if self._state is StreamerState.MOVING:
                self._begin_stop(ResultCode.RUCKIG_ERROR, error, StreamerState.STOPPING)
                return self._move(actual)
            self._finish(ResultCode.RUCKIG_ERROR,
                         f'{error}; the stop failed too, holding the last setpoint', error)
            return None
        check = self._guard.evaluate(self._space, state.position)
        if self._state is StreamerState.MOVING:
            trip = check.violation
            code = ResultCode.GUARD_TRIPPED
            if trip is None:
                trip = self._path_tolerance_violation(actual)
                code = ResultCode.PATH_TOLERANCE_VIOLATED
            if trip is not None:
                error = GuardTripError(trip, goal.goal_time + self._dt, check.joints
                                       if check.joints is not None else self._joints)
                self._begin_stop(code, error, StreamerState.STOPPING)
                return self._move(actual)
        if check.joints is None:
            self._finish(ResultCode.GUARD_TRIPPED,
                         f'stop left the workspace: {check.violation}; holding the last '
                         'setpoint')
            return None
        if not self._send(check.joints):
            # Refused: a stop from the last accepted setpoint began (or the goal ended).
            return self._move(actual) if self._goal is goal else None
        self._motion = state
        goal.plan_cycles += 1
        goal.goal_time += self._dt
        feedback = self._publish(actual, check)
        if finished:
            self._segment_finished()
        return feedback

    def _segment_finished(self) -> None:
        goal = self._goal
        if self._state is StreamerState.MOVING:
            goal.segment_index += 1
            if goal.segment_index < len(goal.plan.segments):
                self._load_segment(goal.plan.segments[goal.segment_index])
            else:
                self._state = StreamerState.SETTLING
                goal.settle_time = 0.0
        elif self._state is StreamerState.PAUSING:
            self._state = StreamerState.PAUSED
        else:
            self._end_stop()

    def _end_stop(self) -> None:
        goal = self._goal
        code = goal.stop_code or ResultCode.CANCELED
        error = goal.stop_error
        where = ', '.join(f'{v:.6f}' for v in self._joints)
        why = str(error) if error is not None else 'stop requested'
        if code is ResultCode.SETPOINT_REFUSED:
            why = f'setpoint refused: {why}'
        self._finish(code, f'{why}; at rest at joints ({where}) m', error)

    def _settle(self, actual: np.ndarray) -> Feedback:
        goal = self._goal
        goal.settle_time += self._dt
        goal.goal_time += self._dt
        error = np.abs(actual - goal.plan.goal_joints)
        tolerance = np.asarray(self._tolerances.goal)
        feedback = self._publish(actual, None)
        if np.all((tolerance == 0.0) | (error <= tolerance)):
            self._finish(ResultCode.SUCCEEDED, 'goal reached')
        elif 0.0 < self._tolerances.goal_time < goal.settle_time:
            failure = GoalToleranceError(
                f'joints {np.round(actual, 6).tolist()} still {np.round(error, 6).tolist()} m '
                f'from the goal {self._tolerances.goal_time:.3f} s after the trajectory end')
            self._finish(ResultCode.GOAL_TOLERANCE_VIOLATED, str(failure), failure)
        return feedback

    def _answered_setpoint(self) -> Optional[np.ndarray]:
        """Return the setpoint the axes say the latest positions answer (None: not known)."""
        answered = getattr(self.axes, 'answered_setpoint', None)
        reference = answered() if answered is not None else None
        return None if reference is None else np.asarray(reference, dtype=float)

    def _path_tolerance_violation(self, actual: np.ndarray) -> Optional[str]:
        tolerance = np.asarray(self._tolerances.path)
        reference = self._answered_setpoint()
        if reference is None:
            delay = self._tolerances.feedback_delay_cycles
            reference = self._history[-min(delay, len(self._history))]
        error = np.abs(actual - reference)
        over = (tolerance > 0.0) & (error > tolerance)
        if not np.any(over):
            return None
        axis = int(np.argmax(np.where(over, error, -1.0)))
        describe = getattr(self.axes, 'describe_feedback', None)
        detail = describe() if describe is not None else ''
        return (f'path tolerance: y{axis + 1} is {error[axis]:.6f} m from its setpoint '
                f'(tolerance {tolerance[axis]:.6f} m)' + (f'; {detail}' if detail else ''))

    # ----------------------------------------------------------------- internals
    def _send(self, joints: np.ndarray) -> bool:
        """Send one setpoint; False if the drives refused it (SetpointRefusedError)."""
        try:
            self.axes.send_setpoints(tuple(float(v) for v in joints))
        except SetpointRefusedError as error:
            self.stats.setpoints_refused += 1
            if self._state is StreamerState.MOVING or self._state is StreamerState.PAUSING:
                self._begin_stop(ResultCode.SETPOINT_REFUSED, error, StreamerState.STOPPING,
                                 allow_finish=False)
            else:
                where = ', '.join(f'{v:.6f}' for v in self._joints)
                self._finish(ResultCode.SETPOINT_REFUSED,
                             f'setpoint refused: {error}; the stop was refused too, holding '
                             f'the last accepted setpoint ({where}) m', error)
            return False
        except Exception as error:  # drive faults pass through unchanged (see errors.py)
            self._finish(ResultCode.AXIS_FAULT, f'axes refused the setpoint: {error}', error)
            raise
        self.stats.setpoints_sent += 1
        self._joints = np.array(joints, dtype=float)
        self._history = (self._history + [self._joints])[-self._history_length:]
        return True

    def _current_state(self) -> MotionState:
        if self._state in (StreamerState.PAUSED, StreamerState.SETTLING):
            return MotionState.at_rest(self._motion.position)
        return self._motion

    def _begin_plan(self, goal: _Goal) -> None:
        self._goal = goal
        self._state = StreamerState.MOVING
        self._stop_mode = None
        if self._joints is None:
            start = convert_state(self.planner.geometry, goal.plan.segments[0].start,
                                  goal.space, MotionSpace.JOINT).position
            self._joints = start
            self._history = [start] * self._history_length
        goal.plan_history = np.array(self._history[-3:])
        self._load_segment(goal.plan.segments[0])

    def _load_segment(self, segment) -> None:
        self._space = segment.space
        self._motion = segment.start
        if segment.is_stop:
            self._generator.set_stop(segment.start, segment.limits)
        else:
            self._generator.set_position_target(segment.start, segment.target_position,
                                                segment.limits, segment.target_velocity,
                                                segment.minimum_duration)

    def _begin_stop(self, code: Optional[ResultCode], error: Optional[BaseException],
                    state: StreamerState, allow_finish: bool = True) -> None:
        """Switch to a jerk-limited stop; it stays on the checked path where it can.

        During a rest-to-rest segment whose state lies on the segment's straight line (every
        phase-synchronised segment) the stop runs along that line (1-DoF Ruckig, velocity
        interface, limits projected on the line) or, if that would pass the segment's target,
        the segment itself runs to its end (unless not ``allow_finish``: after a refused
        setpoint the rest of the segment leads where the drives refused to go). Otherwise the
        three sliders stop with the velocity interface in joint space, which may leave the
        planned line by a few millimetres.
        """
        self._drop_pending(ResultCode.CANCELED, 'the running goal stopped before the switch')
        goal = self._goal
        goal.stop_code = code
        goal.stop_error = error
        moving = self._state is StreamerState.MOVING
        self._state = state
        if moving and self._begin_path_stop(allow_finish):
            return
        current = self._current_state()
        try:
            joint_state = convert_state(self.planner.geometry, current, self._space,
                                        MotionSpace.JOINT)
        except KinematicsError:  # no IK next to the state: estimate it from the setpoints
            joint_state = self._state_from_history()
        self._space = MotionSpace.JOINT
        self._motion = joint_state
        self._stop_mode = 'sliders'
        self._generator.set_stop(joint_state, self.planner.config.joint_limits)

    def _begin_path_stop(self, allow_finish: bool) -> bool:
        goal = self._goal
        if goal.segment_index >= len(goal.plan.segments):
            return False
        segment = goal.plan.segments[goal.segment_index]
        direction = segment.target_position - segment.start.position
        length = float(np.linalg.norm(direction))
        if segment.is_stop or np.any(segment.target_velocity) or length == 0.0:
            return False
        unit = direction / length
        current = self._motion
        along = [float(vector @ unit) for vector in (current.velocity, current.acceleration)]
        for vector, value in zip((current.velocity, current.acceleration), along):
            if np.linalg.norm(vector - value * unit) > COLLINEAR_TOLERANCE * (
                    1.0 + np.linalg.norm(vector)):
                return False
        limits = (self.planner.config.joint_limits if segment.space is MotionSpace.JOINT
                  else segment.limits)

        def on_line(values) -> Tuple[float]:
            return (min(v / abs(u) for v, u in zip(values, unit) if abs(u) > 1e-12),)
        line_limits = Limits(on_line(limits.max_velocity), on_line(limits.max_acceleration),
                             on_line(limits.max_jerk))
        start = MotionState(np.zeros(1), np.array([along[0]]), np.array([along[1]]),
                            np.array([float(current.jerk @ unit)]))
        self._line.set_stop(start, line_limits)
        trajectory = self._line.calculate()
        stop_distance = trajectory.at_time(trajectory.duration)[0][0]
        remaining = length - float((current.position - segment.start.position) @ unit)
        if stop_distance > remaining:
            if not allow_finish:
                return False
            self._stop_mode = 'finish'    # the segment itself is the shorter way to rest
        else:
            self._stop_mode = 'line'
            self._stop_origin = current.position.copy()
            self._stop_unit = unit
        return True

    def _state_from_history(self) -> MotionState:
        h = self._history[-3:]
        if len(h) < 3:
            return MotionState.at_rest(self._joints)
        velocity = (h[-1] - h[-2]) / self._dt
        acceleration = (h[-1] - 2 * h[-2] + h[-3]) / self._dt ** 2
        return MotionState(h[-1].copy(), velocity, acceleration, np.zeros(3))

    def _finish(self, code: ResultCode, message: str, error: Optional[BaseException] = None,
                keep_state: bool = False) -> None:
        goal = self._goal
        joints = tuple(float(v) for v in (self._joints if self._joints is not None
                                          else self.axes.actual_positions()))
        self._goal = None
        self._stop_mode = None
        if not keep_state:
            self._drop_pending(code, f'canceled before it started: {message}')
            self._state = StreamerState.IDLE
            if self._motion is not None:
                self._motion = MotionState.at_rest(self._motion.position)
        self._report(MotionResult(goal.goal_id, code, message, goal.goal_time, joints, error))

    def _report(self, result: MotionResult) -> None:
        self._last_result = result
        if self.on_result is not None:
            self.on_result(result)

    def _publish(self, actual: np.ndarray, check) -> Feedback:
        goal = self._goal
        total = goal.plan.duration
        executed = goal.plan_cycles * self._dt
        remaining = max(0.0, total - executed)
        if self._state in (StreamerState.STOPPING, StreamerState.PAUSING):
            generator = self._line if self._stop_mode == 'line' else self._generator
            remaining = max(0.0, generator.duration - generator.time)
        desired = self._joints
        pose = None if check is None or check.pose is None else tuple(map(float, check.pose))
        feedback = Feedback(
            goal_id=goal.goal_id, state=self._state, cycle=self.stats.cycles,
            time_from_start=goal.goal_time, time_remaining=remaining,
            progress=1.0 if total <= 0.0 else min(1.0, executed / total),
            waypoint_index=goal.plan.segments[min(goal.segment_index,
                                                  len(goal.plan.segments) - 1)].waypoint_index,
            desired_joints=tuple(map(float, desired)), actual_joints=tuple(map(float, actual)),
            joint_error=tuple(map(float, actual - desired)), desired_pose=pose,
            margins=None if check is None else check.margins,
            singularity_level='ok' if check is None else check.level,
            speed_scaling=goal.speed_scaling)
        self._feedback = feedback
        if self.on_feedback is not None:
            self.on_feedback(feedback)
        return feedback
