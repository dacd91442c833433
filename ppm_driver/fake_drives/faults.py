"""Faults a fake drive can be told to have, and what each does to its model and its CAN link.

:func:`inject_fault` and :func:`clear_fault` change the drive's :class:`DriveModel` (a
following error, a fault with its EMCY, a refused enable, local control) and its
:class:`LinkFaults` (no heartbeat, silent, off the bus for a while).  The drive calls them
with its lock held and then sends the EMCYs the model queued.
"""

import enum
import time
from typing import Optional

from ppm_driver import cia402
from ppm_driver.fake_drives.model import (ERROR_REGISTER_COMMUNICATION, ERROR_REGISTER_CURRENT,
                                          DriveModel)

#: Default displacement of a FOLLOWING_ERROR injection, in following error windows.
FOLLOWING_ERROR_INJECTION_WINDOWS = 20
#: Default duration a BUS_ERROR injection keeps the drive off the bus [s].
DEFAULT_BUS_OFF_S = 0.5
#: COB-IDs 0x700 + node ID: heartbeats (and the boot-up message).
_HEARTBEAT_FUNCTION, _FUNCTION_MASK = 0x700, 0x780


class FaultKind(enum.Enum):
    """Faults a fake drive can be told to have."""

    FOLLOWING_ERROR = 'following_error'   # load pushed off target: following error trips
    EMCY_FAULT = 'emcy_fault'             # EMCY (default 0x2310 over-current) + fault state
    EMCY_WARNING = 'emcy_warning'         # EMCY (default 0x8120 error passive), no fault
    HEARTBEAT_STOP = 'heartbeat_stop'     # stops producing heartbeats, works otherwise
    REFUSE_ENABLE = 'refuse_enable'       # transition 4 refused (like safe torque off low)
    LOCAL_CONTROL = 'local_control'       # statusword bit 9 = 0, controlword ignored
    SLOW_BOOT = 'slow_boot'               # next boot-ups come `delay` seconds late
    SILENT = 'silent'                     # no frames in or out (cable cut), also mid-motion
    BUS_ERROR = 'bus_error'               # error frame (bus-off), off the bus for `duration`


class LinkFaults:
    """What an injected fault lets through on a drive's CAN link.

    The fields are plain attributes, read without the drive's lock on every frame (atomic
    under the GIL); injections change them with the lock held.
    """

    def __init__(self) -> None:
        self.heartbeat_stopped = False
        self.silent = False
        self.off_bus_until = 0.0      # time.monotonic() [s] until which the drive is bus-off

    def on_bus(self, now: float) -> bool:
        """Whether the drive takes part in bus traffic at ``now`` [s, monotonic]."""
        return not self.silent and now >= self.off_bus_until

    def may_send(self, can_id: int, booted: bool, now: float) -> bool:
        """Whether a frame with ``can_id`` goes out (heartbeats stop once booted)."""
        if not self.on_bus(now):
            return False
        return not (can_id & _FUNCTION_MASK == _HEARTBEAT_FUNCTION and self.heartbeat_stopped
                    and booted)


def inject_fault(model: DriveModel, link: LinkFaults, kind: FaultKind, *,
                 code: Optional[int] = None, amount: Optional[int] = None,
                 duration: float = DEFAULT_BUS_OFF_S) -> None:
    """Apply fault ``kind`` to the model and the link (SLOW_BOOT is the drive's own).

    :param code: EMCY code for ``EMCY_FAULT`` (default 0x2310) and ``EMCY_WARNING``
        (default 0x8120).
    :param amount: displacement [counts] for ``FOLLOWING_ERROR``; default 20 windows.
    :param duration: time off the bus [s] for ``BUS_ERROR``.
    """
    if kind is FaultKind.FOLLOWING_ERROR:
        window = model.param(cia402.OD_FOLLOWING_ERROR_WINDOW)
        push = amount if amount is not None else \
            FOLLOWING_ERROR_INJECTION_WINDOWS * max(window, 1)
        low, high = model.stroke
        model.physical = min(max(model.physical + push, low), high)
    elif kind is FaultKind.EMCY_FAULT:
        model.enter_fault(code or cia402.EMCY_CONTINUOUS_OVER_CURRENT, ERROR_REGISTER_CURRENT)
    elif kind is FaultKind.EMCY_WARNING:
        model.emcys.append((code or cia402.EMCY_CAN_ERROR_PASSIVE, ERROR_REGISTER_COMMUNICATION))
    elif kind is FaultKind.HEARTBEAT_STOP:
        link.heartbeat_stopped = True
    elif kind is FaultKind.REFUSE_ENABLE:
        model.refuse_enable = True
    elif kind is FaultKind.LOCAL_CONTROL:
        model.local_control = True
    elif kind is FaultKind.SILENT:
        link.silent = True
    elif kind is FaultKind.BUS_ERROR:
        link.off_bus_until = time.monotonic() + duration


def clear_fault(model: DriveModel, link: LinkFaults, kind: FaultKind) -> None:
    """Undo a lasting fault ``kind`` (an EMCY_WARNING is ended by an error reset EMCY)."""
    if kind is FaultKind.HEARTBEAT_STOP:
        link.heartbeat_stopped = False
    elif kind is FaultKind.REFUSE_ENABLE:
        model.refuse_enable = False
    elif kind is FaultKind.LOCAL_CONTROL:
        model.local_control = False
    elif kind is FaultKind.EMCY_WARNING:
        model.emcys.append((0, 0))
    elif kind is FaultKind.SILENT:
        link.silent = False
    elif kind is FaultKind.BUS_ERROR:
        link.off_bus_until = 0.0
