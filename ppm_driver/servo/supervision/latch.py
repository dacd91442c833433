"""The fault latch: the faults since the last reset, each once.

:class:`FaultLatch` keeps the faults since the last reset, each once (by a key such as
``('heartbeat', 3)``), with its :class:`~ppm_driver.servo.status.FaultCause`.  It is guarded by
the drive system's lock.  Logging the faults and telling the listeners is
:mod:`~ppm_driver.servo.supervision.events`' job.
"""

from dataclasses import dataclass
from typing import List, Optional, Tuple

from ppm_driver.servo.errors import BusError, DriveError, DriveFaultError, ServoError
from ppm_driver.servo.status import FaultCause


@dataclass(frozen=True)
class LatchedFault:
    """A latched fault: the error, its cause, and the drive it concerns (None: the bus)."""

    error: ServoError
    cause: FaultCause
    node_id: Optional[int]


class FaultLatch:
    """The faults since the last reset, oldest first (the owner's lock guards it)."""

    def __init__(self) -> None:
        self._faults: List[LatchedFault] = []
        self._keys: set = set()

    def __bool__(self) -> bool:
        return bool(self._faults)

    def __len__(self) -> int:
        return len(self._faults)

    def latch(self, error: ServoError, key: tuple, cause: FaultCause,
              node_id: Optional[int] = None) -> bool:
        """Latch ``error`` unless a fault with ``key`` is latched; return whether it is new."""
        if key in self._keys:
            return False
        self._keys.add(key)
        self._faults.append(LatchedFault(error, cause, node_id))
        return True

    def clear(self) -> None:
        """Forget every fault (after a successful reset)."""
        self._faults.clear()
        self._keys.clear()

    @property
    def faults(self) -> Tuple[LatchedFault, ...]:
        """The latched faults, oldest first."""
        return tuple(self._faults)

    @property
    def errors(self) -> Tuple[ServoError, ...]:
        """The latched errors, oldest first."""
        return tuple(fault.error for fault in self._faults)

    def cause_for(self, node_id: int) -> Optional[FaultCause]:
        """Return why the drive ``node_id`` is stopped, None when nothing is latched.

        Its own first fault if it has one, else a fault of every axis (bus, second master),
        else STOPPED: the drive is healthy and stopped because another drive faulted.
        """
        if not self._faults:
            return None
        for fault in self._faults:
            if fault.node_id == node_id:
                return fault.cause
        for fault in self._faults:
            if fault.cause.concerns_every_axis:
                return fault.cause
        return FaultCause.STOPPED

    def refusal(self, action: str) -> ServoError:
        """Return the error that refuses ``action`` while faulted (of the first fault's type)."""
        first = self._faults[0].error
        message = f'cannot {action}: faulted ({first}); reset the fault, then enable'
        if isinstance(first, BusError):
            return BusError(message)
        if isinstance(first, DriveError):
            return DriveFaultError(message, node_id=first.node_id, axis=first.axis,
                                   emcy_code=getattr(first, 'emcy_code', None))
        return DriveFaultError(message)
