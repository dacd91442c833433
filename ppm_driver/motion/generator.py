"""Jerk-limited, time-synchronised trajectories for three degrees of freedom with Ruckig.

Built once, like ruckig's examples: one ``Ruckig`` with its ``InputParameter`` and
``OutputParameter``; each cycle :meth:`JerkLimitedGenerator.update` calls ``update``, checks the
result and ``pass_to_input``. Any negative ``ruckig.Result`` raises
:class:`~ppm_driver.motion.errors.RuckigError` carrying the enum name; it never looks finished.

Intermediate waypoints (``intermediate_positions``) are never set: in the community version of
Ruckig they are computed by a cloud service. Multi-point motions chain segments instead.

Durations are discretised to whole control cycles (``DurationDiscretization.Discrete``), so a
segment ends exactly on a cycle and the next segment starts on the following one. Ruckig adds
``delta_time`` to its clock every cycle, and the rounding of that sum sometimes reports
``Finished`` one cycle late; the generator therefore also counts cycles and ends the move on
cycle ``round(duration / delta_time)``, where the setpoint equals the target to rounding.
"""

import dataclasses
import re
from typing import Optional, Sequence, Tuple

import numpy as np
import ruckig

from ppm_driver.motion.config import Limits
from ppm_driver.motion.errors import InvalidTargetError, RuckigError

DOFS = 3

#: Ruckig 0.19 can fail to find a profile when an input sits exactly on the boundary between
#: two profile types (e.g. a distance of exactly 2 a^3 / j^2 plus one rounding error). The
#: generator then retries with the jerk limits lowered by these relative amounts; the result
#: is deterministic, so the streamer gets the trajectory the planner checked.
JERK_NUDGES = (1e-9, 1e-6)

# The Python binding raises instead of returning these results; its messages name the step.
_MESSAGE_RESULTS = (('error in step 1', ruckig.Result.ErrorExecutionTimeCalculation),
                    ('error in step 2', ruckig.Result.ErrorSynchronizationCalculation))

#: Results of the C++ library that the Python enum of this version does not list (the binding
#: raises ValueError "-101 is not a valid Result" for them).
UNLISTED_RESULTS = {-101: 'ErrorTrajectoryDuration', -104: 'ErrorZeroLimits'}


@dataclasses.dataclass(frozen=True)
class MotionState:
    """Kinematic state of three degrees of freedom (units of the space: m or rad, per s^k)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def at_rest(cls, position: Sequence[float]) -> 'MotionState':
        """Return the state resting at ``position``."""
        position = np.asarray(position, dtype=float).copy()
        zeros = np.zeros(len(position))
        return cls(position, zeros, zeros.copy(), zeros.copy())

    def is_at_rest(self, velocity_tolerance: float = 1e-9,
                   acceleration_tolerance: float = 1e-6) -> bool:
        """Return True if every velocity and acceleration is (numerically) zero."""
        return bool(np.all(np.abs(self.velocity) <= velocity_tolerance)
                    and np.all(np.abs(self.acceleration) <= acceleration_tolerance))


def check_result(result: 'ruckig.Result', what: str) -> bool:
    """Return True if ``result`` is ``Finished``, False if ``Working``; raise on any error."""
    if result == ruckig.Result.Finished:
        return True
    if result == ruckig.Result.Working:
        return False
    raise RuckigError(result.name, what)


class JerkLimitedGenerator:
    """One Ruckig instance at a fixed cycle time [s] (3 DoF; 1 DoF for stops along a path)."""

    def __init__(self, cycle_time: float, dofs: int = DOFS):
        if not cycle_time > 0.0:
            raise InvalidTargetError(f'cycle_time must be > 0, got {cycle_time}')
        self.cycle_time = float(cycle_time)
        self.dofs = dofs
        self._ruckig = ruckig.Ruckig(dofs, self.cycle_time)
        self._input = ruckig.InputParameter(dofs)
        self._output = ruckig.OutputParameter(dofs)
        self._input.duration_discretization = ruckig.DurationDiscretization.Discrete
        # Phase synchronisation: rest-to-rest moves follow a straight line in their space
        # (the platform on a line in Cartesian motion) in the time-optimal duration; Ruckig
        # falls back to time synchronisation where no phase-synchronous profile exists.
        self._input.synchronization = ruckig.Synchronization.Phase
        self._cycles = 0
        self._cycles_total = 0

    def set_position_target(self, start: MotionState, target_position: Sequence[float],
                            limits: Limits,
                            target_velocity: Optional[Sequence[float]] = None,
                            minimum_duration: Optional[float] = None) -> None:
        """Prepare a move from ``start`` to ``target_position`` (optionally with a velocity).

        ``target_velocity`` defaults to rest; ``minimum_duration`` [s] makes the move last at
        least that long (a JointTrajectory point's time_from_start).
        """
        self._ruckig.reset()
        self._set_start(start, limits)
        self._input.control_interface = ruckig.ControlInterface.Position
        self._input.target_position = [float(v) for v in target_position]
        velocity = np.zeros(self.dofs) if target_velocity is None else target_velocity
        self._input.target_velocity = [float(v) for v in velocity]
        self._input.target_acceleration = [0.0] * self.dofs
        self._input.minimum_duration = minimum_duration
        self._settle_profile(limits)

    def set_stop(self, start: MotionState, limits: Limits) -> None:
        """Prepare a time-synchronised, jerk-limited stop from ``start`` (velocity interface)."""
        self._ruckig.reset()
        self._set_start(start, limits)
        self._input.control_interface = ruckig.ControlInterface.Velocity
        self._input.target_velocity = [0.0] * self.dofs
        self._input.target_acceleration = [0.0] * self.dofs
        self._input.minimum_duration = None
        self._settle_profile(limits)

    def calculate(self) -> ruckig.Trajectory:
        """Return the whole trajectory of the prepared move (offline; the input is unchanged)."""
        trajectory = ruckig.Trajectory(self.dofs)
        result = self._call(lambda: self._ruckig.calculate(self._input, trajectory))
        check_result(result, 'calculate')
        return trajectory

    def update(self) -> Tuple[MotionState, bool]:
        """Advance one cycle; return the new state and whether the move has finished."""
        result = self._call(lambda: self._ruckig.update(self._input, self._output))
        finished = check_result(result, 'update')
        out = self._output
        if out.new_calculation:
            self._cycles = 0
            self._cycles_total = max(1, int(round(out.trajectory.duration / self.cycle_time)))
        self._cycles += 1
        finished = finished or self._cycles >= self._cycles_total
        state = MotionState(np.array(out.new_position), np.array(out.new_velocity),
                            np.array(out.new_acceleration), np.array(out.new_jerk))
        out.pass_to_input(self._input)
        return state, finished

    @property
    def time(self) -> float:
        """Time [s] since the start of the current move (after the last update)."""
        return self._cycles * self.cycle_time

    @property
    def duration(self) -> float:
        """Duration [s] of the current move (known after its first update)."""
        return self._cycles_total * self.cycle_time

    def _settle_profile(self, limits: Limits) -> None:
        """Check the prepared input once; on a boundary failure retry with nudged jerk."""
        for nudge in (0.0,) + JERK_NUDGES:
            self._input.max_jerk = [j * (1.0 - nudge) for j in limits.max_jerk]
            try:
                self.calculate()
                return
            except RuckigError as error:
                if error.result_name == ruckig.Result.ErrorInvalidInput.name:
                    break
        self._input.max_jerk = list(limits.max_jerk)  # update() reports the error by name

    def _set_start(self, start: MotionState, limits: Limits) -> None:
        self._input.current_position = [float(v) for v in start.position]
        self._input.current_velocity = [float(v) for v in start.velocity]
        self._input.current_acceleration = [float(v) for v in start.acceleration]
        self._input.max_velocity = list(limits.max_velocity)
        self._input.max_acceleration = list(limits.max_acceleration)
        self._input.max_jerk = list(limits.max_jerk)

    @staticmethod
    def _call(function):
        try:
            return function()
        except ruckig.RuckigError as error:
            message = str(error).strip()
            result = next((r for text, r in _MESSAGE_RESULTS if text in message),
                          ruckig.Result.ErrorInvalidInput)
            raise RuckigError(result.name, message.splitlines()[0]) from None
        except ValueError as error:
            match = re.match(r'\s*(-?\d+) is not a valid', str(error))
            if match is None:
                raise
            code = int(match.group(1))
            raise RuckigError(UNLISTED_RESULTS.get(code, f'Result({code})'),
                              'result not listed in ruckig.Result') from None


def cycle_count(trajectory: ruckig.Trajectory, cycle_time: float) -> int:
    """Return the number of control cycles (setpoints) of a trajectory, at least 1."""
    return max(1, int(round(trajectory.duration / cycle_time)))


def sample_positions(trajectory: ruckig.Trajectory, cycle_time: float, first: int,
                     last: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``(times, positions)`` of cycles ``first`` .. ``last`` (inclusive, 1 = first).

    Times are ``k * cycle_time`` clamped to the duration, as :func:`sample` gives them.
    """
    duration = trajectory.duration
    times = np.minimum(np.arange(first, last + 1) * cycle_time, duration)
    at_time = trajectory.at_time
    positions = np.array([at_time(t)[0] for t in times.tolist()], dtype=float)
    return times, positions.reshape(-1, trajectory.degrees_of_freedom)


def sample(trajectory: ruckig.Trajectory, cycle_time: float,
           include_start: bool = False) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample a trajectory once per cycle, as the streamer's ``update`` calls will see it.

    Returns ``(times, positions, velocities, accelerations)`` with times ``k * cycle_time`` for
    k = 1 .. round(duration / cycle_time) (k = 0 too with ``include_start``); the last sample is
    clamped to the duration.
    """
    duration = trajectory.duration
    count = max(1, int(round(duration / cycle_time)))
    first = 0 if include_start else 1
    times = np.minimum(np.arange(first, count + 1) * cycle_time, duration)
    rows = [trajectory.at_time(float(t)) for t in times]
    positions = np.array([row[0] for row in rows], dtype=float).reshape(-1, DOFS)
    velocities = np.array([row[1] for row in rows], dtype=float).reshape(-1, DOFS)
    accelerations = np.array([row[2] for row in rows], dtype=float).reshape(-1, DOFS)
    return times, positions, velocities, accelerations
