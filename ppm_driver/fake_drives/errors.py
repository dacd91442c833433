"""Exceptions of the simulated drives (one small tree, like python-can's ``can/exceptions.py``).

::

    FakeDriveError              base of every error raised by ppm_driver.fake_drives
     +-- FakeDriveConfigError   bad node ID, profile or option; ValueError
     +-- FakeBusError           the bus for the fake drives cannot be opened; also a
                                ppm_driver.canbus.CanBusError

What the fake drives refuse on the bus (SDO aborts, ignored commands) is behaviour, not an
exception: the master sees it as a real drive's refusal.
"""

from ppm_driver.canbus.errors import CanBusError


class FakeDriveError(Exception):
    """Base class of every error raised by the simulated drives."""


class FakeDriveConfigError(FakeDriveError, ValueError):
    """A node ID, profile or option of the fake drives is invalid; the message says which."""


class FakeBusError(FakeDriveError, CanBusError):
    """The CAN bus of the fake drives cannot be opened."""
