"""What the streamer needs from the drives (:class:`AxisInterface`) and an in-memory stand-in.

``ppm_driver.servo.DriveSystem`` satisfies :class:`AxisInterface` structurally; axes that also
know which setpoint their positions answer (the cell's ``DriveHub``, matched by SYNC) satisfy
:class:`SyncAlignedAxes`. This module does not import the servo layer.
"""

import math
from typing import Callable, List, Optional, Protocol, Sequence, Tuple, runtime_checkable

from ppm_driver.motion.errors import AxisFaultError, InvalidTargetError, SetpointRefusedError

Vector3 = Tuple[float, float, float]


@runtime_checkable
class AxisInterface(Protocol):
    """Three slider axes driven with cyclic position setpoints (metres)."""

    def actual_positions(self) -> Vector3:
        """Return the latest measured slider positions y1, y2, y3 [m]."""
        ...

    def send_setpoints(self, positions: Sequence[float]) -> None:
        """Send one cyclic position setpoint per slider [m]; raise on a drive fault.

        Raise :class:`~ppm_driver.motion.errors.SetpointRefusedError` when the drives refuse
        the setpoint without a fault (it is not applied); any other exception is a fault.
        """
        ...


@runtime_checkable
class SyncAlignedAxes(AxisInterface, Protocol):
    """Axes that say which setpoint their latest positions answer (matched by SYNC).

    The streamer checks the path tolerance against :meth:`answered_setpoint`; for axes
    without it (or while it returns None) against its own setpoint
    ``tolerances.feedback_delay_cycles`` sends back.
    """

    def answered_setpoint(self) -> Optional[Sequence[float]]:
        """Return the setpoint [m] that the positions last returned answer (None: unknown)."""
        ...

    def describe_feedback(self) -> str:
        """Say which setpoint and SYNC the last positions belong to ('' if unknown)."""
        ...


class SimulatedAxes:
    """Ideal in-memory axes for tests and planning: the actual position follows the setpoint.

    :param initial: slider positions at start [m].
    :param lag_cycles: the actual position is the setpoint sent this many cycles ago
        (0 = the latest setpoint, an ideal cyclic synchronous position drive).
    :param limits: optional ((lower, upper), ...) per slider [m]; a setpoint outside raises
        :class:`SetpointRefusedError` and is not applied, as the servo layer's ``LimitError``
        does (which the node translates into SetpointRefusedError).
    :param record: keep every setpoint in :attr:`history`.
    """

    def __init__(self, initial: Sequence[float] = (0.0, 0.0, 0.0), lag_cycles: int = 0,
                 limits: Optional[Sequence[Tuple[float, float]]] = None, record: bool = True):
        self._setpoints: List[Vector3] = [_vector3(initial, 'initial')]
        if lag_cycles < 0:
            raise InvalidTargetError('lag_cycles must be >= 0')
        self._lag = int(lag_cycles)
        self._limits = None if limits is None else tuple((float(lo), float(hi))
                                                         for lo, hi in limits)
        self._record = record
        self._fault: Optional[Tuple[int, Callable[[], Exception]]] = None
        self.sent = 0
        self.offset = (0.0, 0.0, 0.0)

    @property
    def history(self) -> List[Vector3]:
        """Every setpoint sent, oldest first, preceded by the initial position [m]."""
        return list(self._setpoints)

    @property
    def last_setpoint(self) -> Vector3:
        """Return the last setpoint applied (or the initial position) [m]."""
        return self._setpoints[-1]

    def actual_positions(self) -> Vector3:
        """Return the setpoint of ``lag_cycles`` cycles ago plus :attr:`offset` [m]."""
        index = max(0, len(self._setpoints) - 1 - self._lag)
        return tuple(p + o for p, o in zip(self._setpoints[index], self.offset))

    def send_setpoints(self, positions: Sequence[float]) -> None:
        """Apply one setpoint [m].

        Raises :class:`AxisFaultError` on an injected fault and
        :class:`SetpointRefusedError` outside the limits.
        """
        if self._fault is not None and self.sent >= self._fault[0]:
            raise self._fault[1]()
        values = _vector3(positions, 'setpoint')
        if self._limits is not None:
            for index, (value, (lower, upper)) in enumerate(zip(values, self._limits)):
                if not lower <= value <= upper:
                    raise SetpointRefusedError(f'setpoint of axis {index + 1} {value:.6f} m '
                                               f'outside [{lower:.6f}, {upper:.6f}] m (not '
                                               'applied)')
        if self._record:
            self._setpoints.append(values)
        else:
            self._setpoints = (self._setpoints + [values])[-(self._lag + 1):]
        self.sent += 1

    def inject_fault(self, after_setpoints: int, message: str = 'simulated drive fault') -> None:
        """Make every send after ``after_setpoints`` accepted setpoints raise AxisFaultError."""
        self._fault = (int(after_setpoints), lambda: AxisFaultError(message))


def _vector3(values: Sequence[float], what: str) -> Vector3:
    try:
        result = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise InvalidTargetError(f'{what} must be 3 numbers, got {values!r}') from None
    if len(result) != 3 or not all(math.isfinite(v) for v in result):
        raise InvalidTargetError(f'{what} must be 3 finite numbers, got {values!r}')
    return result
