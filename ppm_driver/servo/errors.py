"""Exceptions of the servo layer (one small tree, like python-can's ``can/exceptions.py``).

::

    ServoError                      base of every error raised by ppm_driver.servo
     +-- ServoConfigError           bad servo configuration (message names the key); ValueError
     +-- BusError                   CAN bus missing, bus-off, error frames, send failed
     |    +-- SecondMasterError     another CANopen master (SYNC or our heartbeat) on the bus
     +-- DriveError                 a problem of one drive; carries .node_id and .axis
     |    +-- DriveTimeoutError     boot-up, SDO, state transition, enable or homing timeout
     |    +-- QuickStopInterruptError a quick stop ended an enable or a homing (no fault)
     |    +-- DriveFaultError       fault state, EMCY, following error, heartbeat lost, reboot
     |    +-- DriveObjectError      an object could not be read or written (not in the EDS,
     |                              value does not fit its type, SDO aborted); names the object
     +-- LimitError                 setpoint outside the software limits (never sent); ValueError

Messages say what is wrong and what the operator must do, in words ("reset the fault, then
enable"); they never name Python functions (the node layer adds its ROS service names).
"""

from typing import Optional


class ServoError(Exception):
    """Base class of every error raised by the servo layer."""


class ServoConfigError(ServoError, ValueError):
    """The servo configuration is invalid; the message names the offending key."""


class BusError(ServoError):
    """The CAN bus is missing, went bus-off, reported error frames, or a send failed."""


class SecondMasterError(BusError):
    """Another CANopen master is on the bus: a SYNC not sent by us, or our master heartbeat.

    :param message: what was seen, with its COB-ID.
    :param cob_id: the COB-ID of the frame that gave the other master away (0x080 SYNC or
        0x700 + master node ID).
    """

    def __init__(self, message: str, cob_id: Optional[int] = None) -> None:
        super().__init__(message)
        self.cob_id = cob_id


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


class QuickStopInterruptError(DriveError):
    """A quick stop ended an enable or a homing in progress: the drives stopped, no fault.

    The walk stops commanding transitions at once, so that no later controlword of the
    enable or homing sequence overrides the quick stop.
    """


class DriveFaultError(DriveError):
    """A drive is faulted: fault state, EMCY, following error, heartbeat lost, reboot.

    :param emcy_code: the CiA 301 emergency error code (e.g. 0x8611) when the fault came with
        an EMCY message or the drive's error code 0x603F, else None.
    """

    def __init__(self, message: str, node_id: Optional[int] = None,
                 axis: Optional[str] = None, emcy_code: Optional[int] = None) -> None:
        super().__init__(message, node_id=node_id, axis=axis)
        self.emcy_code = emcy_code


class DriveObjectError(DriveError):
    """An object of a drive could not be read or written.

    The message names the drive, the object (index:subindex and name), the EDS file when the
    object is missing from it or its value does not fit the EDS type, and the SDO abort code
    with its meaning when the drive refused.

    :param index: object index, e.g. 0x60C5.
    :param subindex: object sub-index.
    :param abort_code: the SDO abort code (e.g. 0x06020000) when the drive refused, else None.
    """

    def __init__(self, message: str, node_id: Optional[int] = None,
                 axis: Optional[str] = None, index: int = 0, subindex: int = 0,
                 abort_code: Optional[int] = None) -> None:
        super().__init__(message, node_id=node_id, axis=axis)
        self.index = index
        self.subindex = subindex
        self.abort_code = abort_code


class LimitError(ServoError, ValueError):
    """A setpoint is outside the software limits (or jumps too far); nothing was sent."""
