"""Path and goal tolerances of a streamed goal, as pure functions (joint_trajectory_controller's).

* Path tolerance, while moving: each measured slider position against the setpoint it answers
  (the one the axes name, or the setpoint ``feedback_delay_cycles`` sends back); a tolerance of
  0 is not checked.
* Goal tolerance, after the last setpoint: the goal is reached when every slider is within its
  goal tolerance of the goal (0: not checked); ``goal_time`` [s] after the trajectory end it has
  failed (0: no limit).

Positions and tolerances in metres, per slider (y1, y2, y3).
"""

import dataclasses
import enum
from typing import Optional, Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class PathToleranceViolation:
    """The slider furthest beyond its path tolerance: index (0 = y1), error and tolerance [m]."""

    axis: int
    error: float
    tolerance: float

    def describe(self) -> str:
        """Return 'path tolerance: yN is E m from its setpoint (tolerance T m)'."""
        return (f'path tolerance: y{self.axis + 1} is {self.error:.6f} m from its setpoint '
                f'(tolerance {self.tolerance:.6f} m)')


class Settling(enum.Enum):
    """Where a goal stands after its last setpoint."""

    REACHED = 'reached'          # within the goal tolerance
    SETTLING = 'settling'        # not yet, still within the goal time
    TIMED_OUT = 'timed_out'      # not within the goal tolerance after the goal time


def delayed_setpoint(history: Sequence[np.ndarray], delay_cycles: int) -> np.ndarray:
    """Return the setpoint sent ``delay_cycles`` sends back (the oldest kept, if fewer)."""
    return history[-min(delay_cycles, len(history))]


def path_tolerance_violation(actual: np.ndarray, reference: np.ndarray,
                             tolerance: Sequence[float]) -> Optional[PathToleranceViolation]:
    """Return the slider furthest beyond its path tolerance, or None if all are within.

    ``actual`` are the measured positions, ``reference`` the setpoint they answer [m]. Among
    the sliders beyond their (non-zero) tolerance the one with the largest error is named.
    """
    tolerance = np.asarray(tolerance, dtype=float)
    error = np.abs(np.asarray(actual, dtype=float) - np.asarray(reference, dtype=float))
    over = (tolerance > 0.0) & (error > tolerance)
    if not np.any(over):
        return None
    axis = int(np.argmax(np.where(over, error, -1.0)))
    return PathToleranceViolation(axis, float(error[axis]), float(tolerance[axis]))


def goal_error(actual: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Return the distance [m] of each slider from the goal."""
    return np.abs(np.asarray(actual, dtype=float) - np.asarray(goal, dtype=float))


def within_goal_tolerance(error: np.ndarray, tolerance: Sequence[float]) -> bool:
    """Return whether every slider's goal error is within its tolerance (0: not checked)."""
    tolerance = np.asarray(tolerance, dtype=float)
    return bool(np.all((tolerance == 0.0) | (np.asarray(error) <= tolerance)))


def settling(error: np.ndarray, tolerance: Sequence[float], goal_time: float,
             settle_time: float) -> Settling:
    """Classify a goal ``settle_time`` [s] after its last setpoint with goal ``error`` [m].

    ``goal_time`` [s] is the goal time tolerance (0: wait for ever).
    """
    if within_goal_tolerance(error, tolerance):
        return Settling.REACHED
    if 0.0 < goal_time < settle_time:
        return Settling.TIMED_OUT
    return Settling.SETTLING
