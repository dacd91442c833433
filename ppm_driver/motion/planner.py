"""Plan multi-point motions as chained Ruckig segments and check them with the guards.

A plan is a sequence of segments, one per waypoint, each a time-synchronised, jerk-limited
Ruckig move from the end state of the previous one (never Ruckig's intermediate waypoints).
Each segment is sampled at the control rate exactly as the streamer will execute it and
checked by :func:`~ppm_driver.motion.guards.check_trajectory` (in chunks: the memory of a plan
does not grow with its duration; :meth:`Plan.samples` samples again, for plots and tests).

Before anything is sampled, a plan is refused (:class:`PlanRejectedError`) when it would last
longer than the config's ``max_plan_duration`` or a target lies outside the position limits
(the geometry's strokes intersected with the drives' software limits given to the Planner),
and a speed scaling below ``min_speed_scaling`` is refused (:class:`InvalidTargetError`).

Slowing down instead of rejecting (time scaling with factor ``s``: velocity * s,
acceleration * s^2, jerk * s^3, so the joint rates of the same path scale the same way):

* Cartesian motion: where small platform motions need large slider motions (the Jacobian's
  gain, ``conditioning``, is large near serial singularities) the sampled slider velocity,
  acceleration or jerk may exceed the drive limits. The segment is replanned with
  ``s = safety * min(1 / r_v, r_a^(-1/2), r_j^(-1/3))`` from the peak ratios r.
* Joint motion between the warn and the reject margins: near parallel singularities small
  slider motions give large platform motions; the segment is replanned so that the platform
  velocity inside the warning band stays within ``task_limits`` (``s = safety / r``).

The scale is uniform over a segment; a segment is slowed down as a whole.

A plan that starts while moving (preemption) first tries to go straight to the new target;
if that fails a guard it tries again with a jerk-limited stop of the sliders first (Ruckig's
velocity interface in joint space at the full drive limits, whatever the speed scaling: a
slowed-down stop would overshoot), then the move from rest. Either way the plan starts from
the current position, velocity and acceleration.
"""

import dataclasses
from typing import List, Optional, Sequence, Union

import numpy as np

from ppm_driver.kinematics import Geometry, Joints, KinematicsError, Pose
from ppm_driver.motion.config import check_speed_scaling, Limits, MotionConfig
from ppm_driver.motion.errors import (
    InvalidTargetError, MotionError, PlanRejectedError, RuckigError)
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
from ppm_driver.motion.guards import check_trajectory, GuardReport, ViolationKind
from ppm_driver.motion.plan import Plan, Segment, Waypoint
from ppm_driver.motion.position_limits import PositionLimits
from ppm_driver.motion.spaces import (
    as_position, convert_state, joints_of, MotionSpace, resolve_target, Target)

MAX_SLOWDOWN_ITERATIONS = 6
MIN_SLOWDOWN = 0.02  # a segment slowed down below this fraction of its speed is not useful


class Planner:
    """Plans and checks motions of one geometry with one motion config.

    :param position_limits: optional (lower, upper) per slider [m], the drives' software
        limits; intersected with the geometry's strokes (:attr:`position_limits`), every
        target and every sample must stay inside. Raises :class:`MotionConfigError` when
        malformed or not overlapping the strokes.
    """

    def __init__(self, geometry: Geometry, config: MotionConfig,
                 position_limits: Optional[Sequence[Sequence[float]]] = None):
        self.geometry = geometry
        self.config = config
        self.position_limits = PositionLimits.of(geometry, position_limits)
        self._generator = JerkLimitedGenerator(config.cycle_time)

    def plan(self, start: Union[MotionState, Joints, Sequence[float]],
             waypoints: Sequence[Union[Waypoint, Target]],
             space: Union[MotionSpace, str] = MotionSpace.JOINT,
             speed_scaling: Optional[float] = None,
             start_space: MotionSpace = MotionSpace.JOINT,
             history: Optional[np.ndarray] = None) -> Plan:
        """Plan from ``start`` through ``waypoints`` and check every cycle of the result.

        A guard violation does not raise: see :attr:`Plan.ok` and
        :meth:`Plan.raise_if_rejected`.

        :param start: kinematic state in ``start_space`` or slider positions at rest [m].
        :param waypoints: targets (Joints, Pose, pose names) or :class:`Waypoint` objects.
        :param space: where Ruckig interpolates (``'joint'`` or ``'cartesian'``).
        :param speed_scaling: time scaling in [min_speed_scaling, 1]; default the config's.
        :param history: >= 3 previous joint setpoints [m], for the rate checks at the junction.
        :raises InvalidTargetError: malformed waypoints, a target outside the workspace of the
            configured modes, a speed scaling below the config's minimum.
        :raises PlanRejectedError: a plan longer than max_plan_duration, a target outside the
            position limits (before anything is sampled).
        :raises RuckigError: Ruckig refused a segment (e.g. a waypoint velocity above limits).
        """
        space = MotionSpace.parse(space)
        scaling = check_speed_scaling(
            self.config.speed_scaling if speed_scaling is None else speed_scaling,
            minimum=self.config.min_speed_scaling)
        points = [w if isinstance(w, Waypoint) else Waypoint(w) for w in waypoints]
        if not points:
            raise InvalidTargetError('a motion needs at least one waypoint')
        self._check_times(points)
        original = self._start_state(start, start_space)
        try:
            state = convert_state(self.geometry, original, start_space, space)
            joint_state = convert_state(self.geometry, original, start_space,
                                        MotionSpace.JOINT)
            start_joints = joint_state.position
        except KinematicsError as error:
            raise InvalidTargetError(f'the start state is outside the workspace: {error}') \
                from None
        history = (np.tile(start_joints, (3, 1)) if history is None
                   else np.asarray(history, dtype=float).reshape(-1, 3))
        if len(history) < 3:
            history = np.vstack([np.tile(history[0], (3 - len(history), 1)), history])
        moving = not state.is_at_rest()
        try:
            plan = self._chain(points, space, state, scaling, history)
        except RuckigError:
            if not moving:
                raise
            plan = None   # Ruckig refused the direct move from this state: try braking first
        if moving and (plan is None or not plan.ok):
            try:
                braked = self._chain(points, space, state, scaling, history,
                                     brake_from=joint_state)
            except (RuckigError, KinematicsError):  # no profile, or the stop leaves the space
                braked = None
            if braked is not None and (braked.ok or plan is None):
                plan = braked
        if plan is None:
            raise RuckigError('ErrorExecutionTimeCalculation',
                              'no profile from the current state, neither direct nor braked')
        return plan

    def _check_times(self, points: List[Waypoint]) -> None:
        """Refuse bad or too long time_from_start before anything is planned."""
        asked = 0.0
        for index, point in enumerate(points):
            minimum = point.time_from_start
            if minimum is None:
                continue
            if isinstance(minimum, bool) or not isinstance(minimum, (int, float)) \
                    or not (np.isfinite(minimum) and minimum >= 0.0):
                raise InvalidTargetError(
                    f'time_from_start of waypoint {index} must be >= 0, got {minimum!r}')
            asked += minimum
        if asked > self.config.max_plan_duration:
            raise PlanRejectedError(
                f'the waypoints ask for {asked:.6g} s (time_from_start), more than '
                f'max_plan_duration {self.config.max_plan_duration:g} s of the motion config',
                None)

    def _chain(self, points: List[Waypoint], space: MotionSpace, state: MotionState,
               scaling: float, history: np.ndarray,
               brake_from: Optional[MotionState] = None) -> Plan:
        segments = self._plan_points(points, space, state, scaling, history, brake_from)
        report = GuardReport.merge([s.report.shifted(s.start_time) for s in segments])
        return Plan(tuple(segments), report, scaling, self.config.cycle_time, self.geometry)

    def _plan_points(self, points: List[Waypoint], space: MotionSpace, state: MotionState,
                     scaling: float, history: np.ndarray,
                     brake_from: Optional[MotionState]) -> List[Segment]:
        """Chain one segment per waypoint, first a stop of the sliders if ``brake_from``.

        ``brake_from`` is the start state in joint space (converted once from the caller's).
        """
        segments: List[Segment] = []
        elapsed = 0.0
        if brake_from is not None:     # a stop brakes with the full limits, whatever the scaling
            segment = self._plan_segment(0, MotionSpace.JOINT, brake_from, None, None, None,
                                         1.0, history, elapsed)
            segments.append(segment)
            elapsed += segment.duration
            state = convert_state(self.geometry, segment.end_state, MotionSpace.JOINT, space)
            history = segment.last_joints
        for index, point in enumerate(points):
            target = resolve_target(self.geometry, point.target, space)
            self._check_target_limits(index, target, space)
            velocity = as_position(point.velocity, f'velocity of waypoint {index}')
            segment = self._plan_segment(index, space, state, target, velocity,
                                         point.time_from_start, scaling, history, elapsed)
            segments.append(segment)
            elapsed += segment.duration
            state = segment.end_state
            history = segment.last_joints
        return segments

    def _check_target_limits(self, index: int, target: np.ndarray, space: MotionSpace) -> None:
        """Refuse a target whose sliders lie outside the position limits (before sampling)."""
        joints = target if space is MotionSpace.JOINT else joints_of(self.geometry, target)
        if np.any(self.position_limits.outside(joints)):
            raise PlanRejectedError(f'{ViolationKind.JOINT_POSITION.value}: target of waypoint '
                                    f'{index}: {self.position_limits.describe(joints)}', None)

    def _start_state(self, start, start_space: MotionSpace) -> MotionState:
        if isinstance(start, MotionState):
            return start
        if isinstance(start, (Joints, Pose)):
            wanted = Joints if start_space is MotionSpace.JOINT else Pose
            if not isinstance(start, wanted):
                raise InvalidTargetError(f'start {start} is not a {wanted.__name__}')
            start = start.as_array()
        return MotionState.at_rest(as_position(start, 'start'))

    def _limits(self, space: MotionSpace) -> Limits:
        return self.config.joint_limits if space is MotionSpace.JOINT \
            else self.config.task_limits

    def _plan_segment(self, index: int, space: MotionSpace, start: MotionState,
                      target: Optional[np.ndarray], velocity: Optional[np.ndarray],
                      minimum: Optional[float], scaling: float, history: np.ndarray,
                      start_time: float) -> Segment:
        """Plan one segment (a stop if ``target`` is None), slowing it down where needed.

        Slowing down stops when the rates are within limits, when it no longer helps (the
        needed ratio does not fall), below ``MIN_SLOWDOWN``, when Ruckig refuses the slower
        input or when the slower plan would exceed ``max_plan_duration``; the best attempt is
        kept and the guards' verdict on it stands. A first attempt beyond
        ``max_plan_duration`` raises :class:`PlanRejectedError` before it is sampled.
        """
        longest = self.config.max_plan_duration

        def attempt(slowdown: float) -> _Attempt:
            scale = scaling * slowdown
            limits = _covering(self._limits(space).time_scaled(scale), start)
            target_velocity = np.zeros(3) if velocity is None else velocity * scale
            if target is None:
                self._generator.set_stop(start, limits)
            else:
                self._generator.set_position_target(start, target, limits, target_velocity,
                                                    minimum)
            trajectory = self._generator.calculate()
            if start_time + trajectory.duration > longest:
                raise _TooLong(start_time + trajectory.duration)   # before any sampling
            report, last, cycles = check_trajectory(
                self.geometry, self.config, space, trajectory, history,
                self.config.singularity.slow_down_in_warn_band, self.position_limits)
            needed = 1.0 if target is None else self._needed_ratio(space, report)
            return _Attempt(slowdown, scale, limits, target_velocity, trajectory, report, last,
                            cycles, needed)

        try:
            best = attempt(1.0)
        except _TooLong as too_long:
            raise PlanRejectedError(
                f'the motion would take {too_long.duration:.6g} s (through waypoint {index}, '
                f'speed scaling {scaling:g}), more than max_plan_duration {longest:g} s of the '
                'motion config', None) from None
        for _ in range(MAX_SLOWDOWN_ITERATIONS):
            if best.needed <= 1.0:
                break
            slowdown = best.slowdown * self.config.singularity.slowdown_safety / best.needed
            if slowdown < MIN_SLOWDOWN:
                break
            try:
                candidate = attempt(slowdown)
            except (RuckigError, _TooLong):
                break
            if candidate.needed >= best.needed:
                break
            best = candidate
        trajectory = best.trajectory
        end_position, end_velocity, end_acceleration = trajectory.at_time(trajectory.duration)
        end_state = MotionState(np.array(end_position), np.array(end_velocity),
                                np.array(end_acceleration), np.zeros(3))
        if target is None:
            end_state = MotionState.at_rest(end_state.position)
        duration = best.cycles * self.config.cycle_time
        return Segment(index, space, start, end_state.position if target is None
                       else np.asarray(target, dtype=float), best.target_velocity, minimum,
                       best.limits, best.scale, best.slowdown, start_time, duration, end_state,
                       best.last_joints[-1], best.cycles, best.last_joints, best.report,
                       is_stop=target is None, trajectory=trajectory)

    @staticmethod
    def _needed_ratio(space: MotionSpace, report: GuardReport) -> float:
        """Return how many times too fast the sampled motion is (<= 1: fast enough).

        Cartesian motion: the slider rates against the drive limits, as time-scaling
        exponents (velocity ratio, sqrt of the acceleration ratio, cube root of the jerk
        ratio). Joint motion: the platform velocity inside warning bands against the task
        limits. The ratios cover the samples before any violation that slowing down cannot
        remove, so a rejected plan names that violation rather than a rate it would have fixed.
        """
        ratios = report.peak_ratios
        if space is MotionSpace.CARTESIAN:
            return max(ratios['joint_velocity'], ratios['joint_acceleration'] ** 0.5,
                       ratios['joint_jerk'] ** (1.0 / 3.0))
        if report.warn_time is not None:
            return ratios['platform_velocity_warn_band']
        return 1.0


class _TooLong(MotionError):
    """A segment would end after max_plan_duration; ``duration`` [s] from the plan start."""

    def __init__(self, duration: float):
        super().__init__(duration)
        self.duration = duration


@dataclasses.dataclass(frozen=True)
class _Attempt:
    """One try at a segment with a given slowdown."""

    slowdown: float
    scale: float
    limits: Limits
    target_velocity: np.ndarray
    trajectory: object
    report: GuardReport
    last_joints: np.ndarray
    cycles: int
    needed: float


def _covering(limits: Limits, start: MotionState) -> Limits:
    """Raise the limits to the start state's |velocity|, |acceleration|, |jerk| if below them.

    Time scaling a preemption that starts while moving must not ask Ruckig to bring the start
    state down to the scaled limits first (a long, overshooting profile); what the running
    motion already does stays admissible instead.
    """
    def cover(limit, value):
        return tuple(map(float, np.maximum(limit, np.abs(value))))
    return Limits(cover(limits.max_velocity, start.velocity),
                  cover(limits.max_acceleration, start.acceleration),
                  cover(limits.max_jerk, start.jerk))
