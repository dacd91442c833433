"""One control cycle of a streamed goal: sample, guard, send, feedback, tolerances.

One cycle while moving: Ruckig ``update`` (or the stop along the segment's line, see
:mod:`~ppm_driver.motion.stopping`) -> the other space (IK of the working mode or FK of the
assembly mode) -> :class:`~ppm_driver.motion.cycle_guard.CycleGuard` and the path tolerance
(:mod:`~ppm_driver.motion.tolerances`) -> ``send_setpoints`` -> feedback. A guard trip, a
negative Ruckig result, a path tolerance violation or a refused setpoint switch to a
jerk-limited stop. After the last setpoint the goal settles: the goal tolerance and the goal
time decide how it ends.

A setpoint the drives refuse (:class:`SetpointRefusedError` from ``send_setpoints``) is not
retried: the axes stop jerk-limited from the last accepted setpoint and the goal ends
``SETPOINT_REFUSED``. Any other exception of the axes ends the goal ``AXIS_FAULT`` and is
re-raised unchanged.

:class:`Execution` holds what the cycles change; the
:class:`~ppm_driver.motion.streamer.TrajectoryStreamer` calls it with its lock held.
"""

import dataclasses
from typing import Callable, List, Optional

import numpy as np

from ppm_driver.kinematics import KinematicsError
from ppm_driver.motion.axes import AxisInterface, SyncAlignedAxes
from ppm_driver.motion.cycle_guard import CycleCheck, CycleGuard
from ppm_driver.motion.errors import (
    GoalToleranceError, GuardTripError, RuckigError, SetpointRefusedError)
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
from ppm_driver.motion.plan import Plan, Segment, Waypoint
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.results import (
    Feedback, MotionResult, ResultCode, StreamerState, StreamerStats)
from ppm_driver.motion.spaces import convert_state, MotionSpace
from ppm_driver.motion.stopping import plan_line_stop, state_from_setpoints, Stop, StopMode
from ppm_driver.motion.tolerances import (
    delayed_setpoint, goal_error, path_tolerance_violation, Settling, settling)

LATE_CYCLE_FACTOR = 1.5        # a cycle later than this many periods counts as late
EARLY_CYCLE_FRACTION = 0.5     # step() ignores calls earlier than this fraction of a period


@dataclasses.dataclass
class Goal:
    """A goal being executed, paused or settled (times [s], setpoints [m])."""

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
class PendingSwitch:
    """A plan that takes over when the running plan has executed ``switch_cycles`` cycles."""

    switch_cycles: int
    goal: Goal                  # a new goal, or the running one with its rest replanned
    plan: Plan
    waypoints: List[Waypoint]
    speed_scaling: float


class Execution:
    """The state the control cycles change, and the cycle itself (call with the lock held).

    :param planner: gives the geometry, the config (rate, limits, tolerances) and the limits.
    :param axes: the drives; :class:`SyncAlignedAxes` name the setpoint their positions answer.
    :param stats: the counters to update.
    :param report: called with the :class:`MotionResult` of every goal that ends.
    :param publish: called with the :class:`Feedback` of every active cycle.
    """

    def __init__(self, planner: Planner, axes: AxisInterface, stats: StreamerStats,
                 report: Callable[[MotionResult], None],
                 publish: Callable[[Feedback], None]):
        self.planner = planner
        self.stats = stats
        self._report = report
        self._publish_feedback = publish
        config = planner.config
        self.dt = config.cycle_time
        self.tolerances = config.tolerances
        self.generator = JerkLimitedGenerator(self.dt)
        self.line_generator = JerkLimitedGenerator(self.dt, dofs=1)   # stops along a line
        self.guard = CycleGuard(planner.geometry, planner.position_limits)
        self.stop: Optional[Stop] = None
        self.state = StreamerState.IDLE
        self.goal: Optional[Goal] = None
        self.pending: Optional[PendingSwitch] = None
        self.space = MotionSpace.JOINT
        self.motion: Optional[MotionState] = None       # state in self.space
        self.joints: Optional[np.ndarray] = None         # last setpoint sent [m]
        self.history: List[np.ndarray] = []              # last setpoints sent [m]
        self.history_length = max(3, self.tolerances.feedback_delay_cycles)
        self.next_due: Optional[float] = None
        self.axes = axes

    @property
    def axes(self) -> AxisInterface:
        """Return the drives the setpoints go to."""
        return self._axes

    @axes.setter
    def axes(self, axes: AxisInterface) -> None:
        self._axes = axes
        self._aligned = axes if isinstance(axes, SyncAlignedAxes) else None

    # ----------------------------------------------------------------- the cycle
    def step(self, now: float) -> Optional[Feedback]:
        """Run one control cycle at time ``now`` [s] (see TrajectoryStreamer.step)."""
        dt = self.dt
        if self.next_due is not None:
            if now < self.next_due - EARLY_CYCLE_FRACTION * dt:
                return None
            if now > self.next_due + (LATE_CYCLE_FACTOR - 1.0) * dt:
                self.stats.late_cycles += 1
                self.next_due = now
        self.next_due = (now if self.next_due is None else self.next_due) + dt
        self.stats.cycles += 1
        if self.goal is None or self.state is StreamerState.PAUSED:
            return None
        try:
            actual = np.asarray(self.axes.actual_positions(), dtype=float)
        except Exception as error:  # drive faults pass through unchanged (see errors.py)
            self.finish(ResultCode.AXIS_FAULT, f'axes gave no position: {error}', error)
            raise
        if self.state is StreamerState.SETTLING:
            return self._settle(actual)
        return self._move(actual)

    def _move(self, actual: np.ndarray) -> Optional[Feedback]:
        pending = self.pending
        if pending is not None and self.state is StreamerState.MOVING \
                and self.goal.plan_cycles == pending.switch_cycles:
            self.pending = None
            self.switch_to(pending.goal, pending.plan, pending.waypoints,
                           pending.speed_scaling)
        goal = self.goal
        try:
            if self._stopping_on_line():
                along, finished = self.line_generator.update()
                state = self.stop.on_line(along)
            else:
                state, finished = self.generator.update()
        except RuckigError as error:
            if self.state is StreamerState.MOVING:
                self.begin_stop(ResultCode.RUCKIG_ERROR, error, StreamerState.STOPPING)
                return self._move(actual)
            self.finish(ResultCode.RUCKIG_ERROR,
                        f'{error}; the stop failed too, holding the last setpoint', error)
            return None
        check = self.guard.evaluate(self.space, state.position)
        if self.state is StreamerState.MOVING:
            trip = check.violation
            code = ResultCode.GUARD_TRIPPED
            if trip is None:
                trip = self._path_tolerance_violation(actual)
                code = ResultCode.PATH_TOLERANCE_VIOLATED
            if trip is not None:
                error = GuardTripError(trip, goal.goal_time + self.dt, check.joints
                                       if check.joints is not None else self.joints)
                self.begin_stop(code, error, StreamerState.STOPPING)
                return self._move(actual)
        if check.joints is None:
            self.finish(ResultCode.GUARD_TRIPPED,
                        f'stop left the workspace: {check.violation}; holding the last '
                        'setpoint')
            return None
        if not self._send(check.joints):
            # Refused: a stop from the last accepted setpoint began (or the goal ended).
            return self._move(actual) if self.goal is goal else None
        self.motion = state
        goal.plan_cycles += 1
        goal.goal_time += self.dt
        feedback = self._publish(actual, check)
        if finished:
            self._segment_finished()
        return feedback

    def _segment_finished(self) -> None:
        goal = self.goal
        if self.state is StreamerState.MOVING:
            goal.segment_index += 1
            if goal.segment_index < len(goal.plan.segments):
                self._load_segment(goal.plan.segments[goal.segment_index])
            else:
                self.state = StreamerState.SETTLING
                goal.settle_time = 0.0
        elif self.state is StreamerState.PAUSING:
            self.state = StreamerState.PAUSED
        else:
            self._end_stop()

    def _end_stop(self) -> None:
        goal = self.goal
        code = goal.stop_code or ResultCode.CANCELED
        error = goal.stop_error
        where = ', '.join(f'{v:.6f}' for v in self.joints)
        why = str(error) if error is not None else 'stop requested'
        if code is ResultCode.SETPOINT_REFUSED:
            why = f'setpoint refused: {why}'
        self.finish(code, f'{why}; at rest at joints ({where}) m', error)

    def _settle(self, actual: np.ndarray) -> Feedback:
        goal = self.goal
        goal.settle_time += self.dt
        goal.goal_time += self.dt
        error = goal_error(actual, goal.plan.goal_joints)
        feedback = self._publish(actual, None)
        outcome = settling(error, self.tolerances.goal, self.tolerances.goal_time,
                           goal.settle_time)
        if outcome is Settling.REACHED:
            self.finish(ResultCode.SUCCEEDED, 'goal reached')
        elif outcome is Settling.TIMED_OUT:
            failure = GoalToleranceError(
                f'joints {np.round(actual, 6).tolist()} still {np.round(error, 6).tolist()} m '
                f'from the goal {self.tolerances.goal_time:.3f} s after the trajectory end')
            self.finish(ResultCode.GOAL_TOLERANCE_VIOLATED, str(failure), failure)
        return feedback

    def _path_tolerance_violation(self, actual: np.ndarray) -> Optional[str]:
        """Describe the path tolerance violation of ``actual``, or None if within."""
        answered = None if self._aligned is None else self._aligned.answered_setpoint()
        if answered is None:
            reference = delayed_setpoint(self.history, self.tolerances.feedback_delay_cycles)
        else:
            reference = np.asarray(answered, dtype=float)
        violation = path_tolerance_violation(actual, reference, self.tolerances.path)
        if violation is None:
            return None
        detail = '' if self._aligned is None else self._aligned.describe_feedback()
        return violation.describe() + (f'; {detail}' if detail else '')

    def _send(self, joints: np.ndarray) -> bool:
        """Send one setpoint; False if the drives refused it (SetpointRefusedError)."""
        try:
            self.axes.send_setpoints(tuple(float(v) for v in joints))
        except SetpointRefusedError as error:
            self.stats.setpoints_refused += 1
            if self.state is StreamerState.MOVING or self.state is StreamerState.PAUSING:
                self.begin_stop(ResultCode.SETPOINT_REFUSED, error, StreamerState.STOPPING,
                                allow_finish=False)
            else:
                where = ', '.join(f'{v:.6f}' for v in self.joints)
                self.finish(ResultCode.SETPOINT_REFUSED,
                            f'setpoint refused: {error}; the stop was refused too, holding '
                            f'the last accepted setpoint ({where}) m', error)
            return False
        except Exception as error:  # drive faults pass through unchanged (see errors.py)
            self.finish(ResultCode.AXIS_FAULT, f'axes refused the setpoint: {error}', error)
            raise
        self.stats.setpoints_sent += 1
        self.joints = np.array(joints, dtype=float)
        self.history = (self.history + [self.joints])[-self.history_length:]
        return True

    def _stopping_on_line(self) -> bool:
        return self.stop is not None and self.stop.mode is StopMode.LINE

    def _publish(self, actual: np.ndarray, check: Optional[CycleCheck]) -> Feedback:
        goal = self.goal
        total = goal.plan.duration
        executed = goal.plan_cycles * self.dt
        remaining = max(0.0, total - executed)
        if self.state in (StreamerState.STOPPING, StreamerState.PAUSING):
            generator = self.line_generator if self._stopping_on_line() else self.generator
            remaining = max(0.0, generator.duration - generator.time)
        desired = self.joints
        pose = None if check is None or check.pose is None else tuple(map(float, check.pose))
        feedback = Feedback(
            goal_id=goal.goal_id, state=self.state, cycle=self.stats.cycles,
            time_from_start=goal.goal_time, time_remaining=remaining,
            progress=1.0 if total <= 0.0 else min(1.0, executed / total),
            waypoint_index=goal.plan.segments[min(goal.segment_index,
                                                  len(goal.plan.segments) - 1)].waypoint_index,
            desired_joints=tuple(map(float, desired)), actual_joints=tuple(map(float, actual)),
            joint_error=tuple(map(float, actual - desired)), desired_pose=pose,
            margins=None if check is None else check.margins,
            singularity_level='ok' if check is None else check.level,
            speed_scaling=goal.speed_scaling)
        self._publish_feedback(feedback)
        return feedback

    # ----------------------------------------------------------------- transitions
    def current_state(self) -> MotionState:
        """Return the state to continue from (at rest when paused or settling)."""
        if self.state in (StreamerState.PAUSED, StreamerState.SETTLING):
            return MotionState.at_rest(self.motion.position)
        return self.motion

    def switch_to(self, goal: Goal, plan: Plan, points: List[Waypoint],
                  scaling: float) -> None:
        """Make ``plan`` the one that runs: a new goal replaces the old, or a goal's rest."""
        if goal is not self.goal:
            self._replace_goal(goal.goal_id)
        goal.waypoints, goal.plan, goal.speed_scaling = points, plan, scaling
        goal.segment_index = 0
        goal.plan_cycles = 0
        self._begin_plan(goal)

    def _replace_goal(self, new_id: int) -> None:
        """End the running goal (if any) because goal ``new_id`` takes over."""
        old = self.goal
        if old is None:
            self.joints = None  # the new goal starts from rest at the measured position
            return
        code = old.stop_code if old.stop_code not in (None, ResultCode.CANCELED) \
            else ResultCode.PREEMPTED
        self.finish(code, f'goal {old.goal_id} replaced by goal {new_id}', old.stop_error,
                    keep_state=True)

    def _begin_plan(self, goal: Goal) -> None:
        self.goal = goal
        self.state = StreamerState.MOVING
        self.stop = None
        if self.joints is None:
            start = convert_state(self.planner.geometry, goal.plan.segments[0].start,
                                  goal.space, MotionSpace.JOINT).position
            self.joints = start
            self.history = [start] * self.history_length
        goal.plan_history = np.array(self.history[-3:])
        self._load_segment(goal.plan.segments[0])

    def _load_segment(self, segment: Segment) -> None:
        self.space = segment.space
        self.motion = segment.start
        if segment.is_stop:
            self.generator.set_stop(segment.start, segment.limits)
        else:
            self.generator.set_position_target(segment.start, segment.target_position,
                                               segment.limits, segment.target_velocity,
                                               segment.minimum_duration)

    def begin_stop(self, code: Optional[ResultCode], error: Optional[BaseException],
                   state: StreamerState, allow_finish: bool = True) -> None:
        """Switch to a jerk-limited stop (:mod:`~ppm_driver.motion.stopping`); ``state`` next.

        ``code`` and ``error`` say how the goal ends when the stop does (None: CANCELED, or
        PAUSED for ``state`` PAUSING). A stop that began while moving stays on the running
        segment's line where it can (not by finishing the segment unless ``allow_finish``).
        """
        self.drop_pending(ResultCode.CANCELED, 'the running goal stopped before the switch')
        goal = self.goal
        goal.stop_code = code
        goal.stop_error = error
        moving = self.state is StreamerState.MOVING
        self.state = state
        if moving and goal.segment_index < len(goal.plan.segments):
            stop = plan_line_stop(goal.plan.segments[goal.segment_index], self.motion,
                                  self.planner.config.joint_limits, self.line_generator,
                                  allow_finish)
            if stop is not None:
                self.stop = stop
                return
        current = self.current_state()
        try:
            joint_state = convert_state(self.planner.geometry, current, self.space,
                                        MotionSpace.JOINT)
        except KinematicsError:  # no IK next to the state: estimate it from the setpoints
            joint_state = state_from_setpoints(self.history, self.dt)
        self.space = MotionSpace.JOINT
        self.motion = joint_state
        self.stop = Stop(StopMode.SLIDERS)
        self.generator.set_stop(joint_state, self.planner.config.joint_limits)

    def finish(self, code: ResultCode, message: str, error: Optional[BaseException] = None,
               keep_state: bool = False) -> None:
        """End the goal with ``code``; unless ``keep_state`` go idle at rest."""
        goal = self.goal
        joints = tuple(float(v) for v in (self.joints if self.joints is not None
                                          else self.axes.actual_positions()))
        self.goal = None
        self.stop = None
        if not keep_state:
            self.drop_pending(code, f'canceled before it started: {message}')
            self.state = StreamerState.IDLE
            if self.motion is not None:
                self.motion = MotionState.at_rest(self.motion.position)
        self._report(MotionResult(goal.goal_id, code, message, goal.goal_time, joints, error))

    def drop_pending(self, code: ResultCode, message: str) -> None:
        """Forget a switch that has not happened and report its goal if it is a new one."""
        pending, self.pending = self.pending, None
        if pending is not None and pending.goal is not self.goal:
            self._report(MotionResult(pending.goal.goal_id, code, message, 0.0,
                                      tuple(map(float, self.joints))))
