"""Checks of the setpoints before they are stored for the next SYNC (no bus needed).

A refused setpoint raises :class:`~ppm_driver.servo.errors.LimitError` and changes nothing.
"""

import math
from typing import List, Optional, Sequence

from ppm_driver.servo.config import AxisConfig
from ppm_driver.servo.errors import LimitError

#: A setpoint may move at most max_velocity * elapsed * this factor from the previous one.
SETPOINT_STEP_MARGIN = 2.0


def check_setpoints(axes: Sequence[AxisConfig], positions: Sequence[float]) -> List[float]:
    """Return the positions [m] as floats; LimitError for a bad count, value or limit."""
    try:
        values = [float(p) for p in positions]
    except (TypeError, ValueError) as exc:
        raise LimitError(f'setpoints must be {len(axes)} numbers [m]: {exc}') from exc
    if len(values) != len(axes):
        raise LimitError(f'expected {len(axes)} setpoints [m], got {len(values)}')
    for axis, value in zip(axes, values):
        if not math.isfinite(value):
            raise LimitError(f'{axis.name}: setpoint {value!r} is not a finite number')
        if not axis.lower_limit <= value <= axis.upper_limit:
            raise LimitError(f'{axis.name}: setpoint {value:.6f} m outside the software '
                             f'limits [{axis.lower_limit:.6f}, {axis.upper_limit:.6f}] m')
    return values


def check_step(axis: AxisConfig, cycle_time: float, previous: Optional[float],
               previous_time: Optional[float], value: float, now: float) -> None:
    """Refuse a setpoint [m] that jumps further than the axis can move since the previous one.

    :param previous: the previous setpoint [m]; None: nothing to compare with.
    :param previous_time: when it was given [s, monotonic]; None: the first setpoint after
        enable or reset, which must start near the actual position (``previous``).
    """
    if previous is None:
        return
    one_cycle = axis.max_velocity * cycle_time * SETPOINT_STEP_MARGIN
    if previous_time is None:
        allowed = max(axis.following_error_limit, one_cycle)
    else:
        elapsed = max(cycle_time, now - previous_time)
        allowed = axis.max_velocity * elapsed * SETPOINT_STEP_MARGIN
    allowed += 1.0 / axis.counts_per_metre      # one count
    if abs(value - previous) > allowed:
        raise LimitError(
            f'{axis.name}: setpoint {value:.6f} m jumps {abs(value - previous):.6f} m from '
            f'{previous:.6f} m (at most {allowed:.6f} m; max_velocity '
            f'{axis.max_velocity} m/s): stale or discontinuous trajectory refused')
