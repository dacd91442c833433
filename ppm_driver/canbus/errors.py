"""Exceptions of the CAN bus layer (one small tree, like python-can's ``can/exceptions.py``).

::

    CanBusError             base of every error raised by ppm_driver.canbus
     +-- BusOpenError       a bus cannot be opened (missing interface, channel down, no driver)

The layers above translate these into their own trees (the servo layer's ``BusError``, the
fake drives' ``FakeBusError``) so that each layer's callers catch one base class.
"""


class CanBusError(Exception):
    """Base class of every error raised by the CAN bus layer."""


class BusOpenError(CanBusError):
    """A CAN bus cannot be opened; the message names it, says why and how to fix it.

    :param message: the whole message (``'cannot open CAN bus socketcan/can0: ...'``).
    :param interface: python-can interface name, e.g. ``'socketcan'``.
    :param channel: channel name, e.g. ``'can0'``.
    :param reason: what python-can said.
    :param hint: what to do about it (``''``, or a sentence in parentheses led by a space).
    """

    def __init__(self, message: str, interface: str, channel: str, reason: str,
                 hint: str = '') -> None:
        super().__init__(message)
        self.interface = interface
        self.channel = channel
        self.reason = reason
        self.hint = hint
