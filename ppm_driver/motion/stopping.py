"""The three ways a moving goal comes to rest, jerk-limited (:class:`StopMode`).

A guard trip, a negative Ruckig result, a refused setpoint, ``stop()`` or ``pause()`` switch to
a stop from the current position, velocity and acceleration (Ruckig's velocity interface,
target velocity 0). During a rest-to-rest segment whose state lies on the segment's straight
line (every phase-synchronised segment) the stop runs along that line (1-DoF Ruckig, limits
projected on the line), so it stays on the path the guards checked; if that stop would pass
the segment's target, the segment itself runs to its end. Otherwise the three sliders stop in
joint space with the full drive limits, which may leave the planned line by a few millimetres.
"""

import dataclasses
import enum
from typing import Optional, Sequence, Tuple

import numpy as np

from ppm_driver.motion.config import Limits
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
from ppm_driver.motion.plan import Segment
from ppm_driver.motion.spaces import MotionSpace

#: Relative: a velocity or acceleration this close to its segment's line is on it.
COLLINEAR_TOLERANCE = 1e-9
#: A line direction component below this (of a unit vector) does not limit the stop.
MIN_DIRECTION_COMPONENT = 1e-12


class StopMode(enum.Enum):
    """How a stop in progress brings the axes to rest."""

    LINE = 'line'         # 1-DoF stop along the running segment's straight line
    FINISH = 'finish'     # the running segment to its end: shorter than the stop on its line
    SLIDERS = 'sliders'   # the three sliders in joint space at the full drive limits


@dataclasses.dataclass(frozen=True)
class Stop:
    """A stop in progress: its mode and, for :attr:`StopMode.LINE`, the line it runs on.

    ``origin`` [m or m, m, rad] is the position where the stop began and ``unit`` the
    segment's direction (unit vector in the segment's space); both None for other modes.
    """

    mode: StopMode
    origin: Optional[np.ndarray] = None
    unit: Optional[np.ndarray] = None

    def on_line(self, along: MotionState) -> MotionState:
        """Return the state in the segment's space of the 1-DoF state ``along`` the line."""
        unit = self.unit
        return MotionState(self.origin + unit * along.position[0], unit * along.velocity[0],
                           unit * along.acceleration[0], unit * along.jerk[0])


def line_limits(limits: Limits, unit: np.ndarray) -> Limits:
    """Return the 1-DoF limits along direction ``unit``: no axis exceeds its own limit."""
    def on_line(values: Sequence[float]) -> Tuple[float]:
        return (min(v / abs(u) for v, u in zip(values, unit)
                    if abs(u) > MIN_DIRECTION_COMPONENT),)
    return Limits(on_line(limits.max_velocity), on_line(limits.max_acceleration),
                  on_line(limits.max_jerk))


def segment_direction(segment: Segment) -> Optional[Tuple[np.ndarray, float]]:
    """Return (unit direction, length) of a rest-to-rest segment, or None for other segments.

    None for a stop segment, one that ends moving, or one of zero length.
    """
    direction = segment.target_position - segment.start.position
    length = float(np.linalg.norm(direction))
    if segment.is_stop or np.any(segment.target_velocity) or length == 0.0:
        return None
    return direction / length, length


def is_on_line(state: MotionState, unit: np.ndarray) -> bool:
    """Return whether the velocity and acceleration of ``state`` point along ``unit``."""
    for vector in (state.velocity, state.acceleration):
        along = float(vector @ unit)
        if np.linalg.norm(vector - along * unit) > COLLINEAR_TOLERANCE * (
                1.0 + np.linalg.norm(vector)):
            return False
    return True


def plan_line_stop(segment: Segment, current: MotionState, joint_limits: Limits,
                   line: JerkLimitedGenerator, allow_finish: bool) -> Optional[Stop]:
    """Choose a stop that stays on ``segment``'s line; None if none does.

    ``current`` is the state in the segment's space, ``line`` a 1-DoF generator that is set
    up with the stop along the line when :attr:`StopMode.LINE` is returned. If that stop would
    pass the segment's target, :attr:`StopMode.FINISH` (the segment is the shorter way to
    rest) unless not ``allow_finish`` (after a refused setpoint: the rest of the segment leads
    where the drives refused to go), then None.
    """
    found = segment_direction(segment)
    if found is None:
        return None
    unit, length = found
    if not is_on_line(current, unit):
        return None
    limits = joint_limits if segment.space is MotionSpace.JOINT else segment.limits
    start = MotionState(np.zeros(1), np.array([float(current.velocity @ unit)]),
                        np.array([float(current.acceleration @ unit)]),
                        np.array([float(current.jerk @ unit)]))
    line.set_stop(start, line_limits(limits, unit))
    trajectory = line.calculate()
    stop_distance = trajectory.at_time(trajectory.duration)[0][0]
    remaining = length - float((current.position - segment.start.position) @ unit)
    if stop_distance > remaining:
        return Stop(StopMode.FINISH) if allow_finish else None
    return Stop(StopMode.LINE, current.position.copy(), unit)


def state_from_setpoints(history: Sequence[np.ndarray], dt: float) -> MotionState:
    """Estimate the joint state [m, m/s, m/s^2] from the last three setpoints ``dt`` apart.

    With fewer than three setpoints the last one at rest.
    """
    last = history[-3:]
    if len(last) < 3:
        return MotionState.at_rest(last[-1])
    velocity = (last[-1] - last[-2]) / dt
    acceleration = (last[-1] - 2 * last[-2] + last[-3]) / dt ** 2
    return MotionState(last[-1].copy(), velocity, acceleration, np.zeros(3))
