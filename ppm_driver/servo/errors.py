"""Exceptions of the servo layer (one small tree, like python-can's ``can/exceptions.py``).

::

    ServoError                      base of every error raised by ppm_driver.servo
     +-- ServoConfigError           bad servo configuration (message names the key); ValueError
     +-- BusError                   CAN bus missing, bus-off, error frames, send failed
     +-- DriveError                 a problem of one drive; carries .node_id and .axis
     |    +-- DriveTimeoutError     boot-up, SDO, state transition, enable or homing timeout
     |    +-- DriveFaultError       fault state, EMCY, following error, heartbeat lost, reboot
     +-- LimitError                 setpoint outside the software limits (never sent); ValueError
"""

from typing import Optional


class ServoError(Exception):
    """Base class of every error raised by the servo layer."""


class ServoConfigError(ServoError, ValueError):
    """The servo configuration is invalid; the message names the offending key."""


class BusError(ServoError):
    """The CAN bus is missing, went bus-off, reported error frames, or a send failed."""


class DriveError(ServoError):
    """A problem of one drive.

    :param message: human-readable description.
    :param node_id: CANopen node ID of the drive (1..127), None if unknown.
    :param axis: axis name from the configuration (e.g. ``'y1'``), None if unknown.
    """

    def __init__(self, message: str, node_id: Optional[int] = None,
                 axis: Optional[str] = None) -> None:
        super().__init__(message)
        self.node_id = node_id
        self.axis = axis


class DriveTimeoutError(DriveError):
    """A drive did not boot, answer an SDO, reach a state, enable or home in time."""


class DriveFaultError(DriveError):
    """A drive is faulted: fault state, EMCY, following error, heartbeat lost, reboot.

    :param emcy_code: the CiA 301 emergency error code (e.g. 0x8611) when the fault came with
        an EMCY message or the drive's error code 0x603F, else None.
    """

    def __init__(self, message: str, node_id: Optional[int] = None,
                 axis: Optional[str] = None, emcy_code: Optional[int] = None) -> None:
        super().__init__(message, node_id=node_id, axis=axis)
        self.emcy_code = emcy_code


class LimitError(ServoError, ValueError):
    """A setpoint is outside the software limits (or jumps too far); nothing was sent."""
