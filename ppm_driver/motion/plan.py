"""What the planner produces: waypoints in, segments and the checked plan out.

A :class:`Plan` keeps each segment's Ruckig trajectory and the guards' report, not its samples
(the guards check them in chunks); :meth:`Plan.state_at`, :meth:`Plan.joints_at` and
:meth:`Plan.samples` evaluate the trajectories again.
"""

import dataclasses
from typing import Optional, Sequence, Tuple

import numpy as np

from ppm_driver.kinematics import Geometry, KinematicsError, MARGIN_FIELDS
from ppm_driver.motion.config import Limits
from ppm_driver.motion.errors import InvalidTargetError, PlanRejectedError
from ppm_driver.motion.generator import MotionState, sample
from ppm_driver.motion.guards import GuardReport
from ppm_driver.motion.sampling import sample_path
from ppm_driver.motion.spaces import joints_of, MotionSpace, Target


@dataclasses.dataclass(frozen=True)
class Waypoint:
    """One point of a multi-point motion.

    :param target: :class:`Joints`, :class:`Pose` or the name of a pose of the geometry.
    :param velocity: velocity at the point in the motion's space (m/s, rad/s); default rest.
        It is time-scaled with the segment.
    :param time_from_start: earliest arrival [s] after the previous point (a JointTrajectory
        point's time_from_start difference); the segment is stretched to last that long.
    """

    target: Target
    velocity: Optional[Sequence[float]] = None
    time_from_start: Optional[float] = None


@dataclasses.dataclass(frozen=True)
class Segment:
    """One planned Ruckig move; everything the streamer needs to execute it again.

    ``start``, ``target_position`` and ``target_velocity`` are in the segment's ``space``;
    ``limits`` are already scaled by ``scale`` (speed scaling times ``slowdown``). A segment
    with ``is_stop`` brakes to rest (velocity interface) before the waypoint's own segment.
    ``start_time`` and ``duration`` [s] are whole multiples of the cycle time; ``cycles`` is
    the number of setpoints, ``last_joints`` (3, 3) the last three joint setpoints [m] (rows
    before the segment's own from the preceding history when it is shorter).
    """

    waypoint_index: int
    space: MotionSpace
    start: MotionState
    target_position: np.ndarray
    target_velocity: np.ndarray
    minimum_duration: Optional[float]
    limits: Limits
    scale: float
    slowdown: float
    start_time: float
    duration: float
    end_state: MotionState
    goal_joints: np.ndarray
    cycles: int
    last_joints: np.ndarray
    report: GuardReport
    is_stop: bool = False
    trajectory: Optional[object] = dataclasses.field(default=None, repr=False, compare=False)


@dataclasses.dataclass(frozen=True)
class Plan:
    """A checked (or rejected) multi-segment motion. Times [s] from the start of the plan."""

    segments: Tuple[Segment, ...]
    report: GuardReport
    speed_scaling: float
    cycle_time: float
    geometry: Optional[Geometry] = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        """Return True if every segment passed every guard."""
        return self.report.ok

    @property
    def duration(self) -> float:
        """Return the planned duration [s]."""
        return sum(segment.duration for segment in self.segments)

    @property
    def goal_joints(self) -> np.ndarray:
        """Return the slider positions [m] at the end of the plan."""
        return self.segments[-1].goal_joints

    def raise_if_rejected(self) -> 'Plan':
        """Return the plan, or raise :class:`PlanRejectedError` with the first violation."""
        if not self.report.ok:
            raise PlanRejectedError(self.report.reason, self.report.first_violation_time,
                                    self.report)
        return self

    def state_at(self, cycle: int) -> Tuple[Segment, MotionState]:
        """Return the segment executing control cycle ``cycle`` and its state there.

        Cycle 1 is the first setpoint; the state is in the segment's space, its jerk from
        differences of the acceleration. Raises :class:`InvalidTargetError` if ``cycle`` is
        not inside the plan.
        """
        dt = self.cycle_time
        for segment in self.segments:
            first = int(round(segment.start_time / dt))
            count = int(round(segment.duration / dt))
            if first < cycle <= first + count and segment.trajectory is not None:
                trajectory = segment.trajectory
                local = min((cycle - first) * dt, trajectory.duration)
                position, velocity, acceleration = trajectory.at_time(local)
                h = min(1e-6, local, max(trajectory.duration - local, 0.0)) or 1e-6
                before = np.array(trajectory.at_time(max(local - h, 0.0))[2])
                after = np.array(trajectory.at_time(min(local + h, trajectory.duration))[2])
                jerk = (after - before) / (2.0 * h)
                return segment, MotionState(np.array(position), np.array(velocity),
                                            np.array(acceleration), jerk)
        raise InvalidTargetError(f'cycle {cycle} is not inside the plan')

    def joints_at(self, cycle: int) -> np.ndarray:
        """Return the joint setpoint [m] of control cycle ``cycle`` (1 = the first).

        Exactly the setpoint the streamer sends (NaN where a Cartesian one has no inverse
        solution). Raises :class:`InvalidTargetError` if ``cycle`` is not inside the plan.
        """
        segment, state = self.state_at(cycle)
        if segment.space is MotionSpace.JOINT:
            return state.position
        try:
            return joints_of(self.geometry, state.position)
        except KinematicsError:
            return np.full(3, np.nan)

    def samples(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """Return (times, joints, poses, margins) of every cycle, concatenated.

        Samples the segments again (memory grows with the duration: for plots and tests).
        """
        paths = []
        for segment in self.segments:
            times, positions, _, _ = sample(segment.trajectory, self.cycle_time)
            paths.append(sample_path(self.geometry, segment.space, times, positions))
        times = np.concatenate([p.times + s.start_time for p, s in zip(paths, self.segments)])
        joints = np.vstack([path.joints for path in paths])
        poses = np.vstack([path.poses for path in paths])
        margins = {name: np.concatenate([path.margins[name] for path in paths])
                   for name in MARGIN_FIELDS}
        return times, joints, poses, margins
