"""The CAN bus below the CANopen layers: opening a bus, error frames, bits on the wire.

* :func:`open_bus` (:mod:`ppm_driver.canbus.bus`): one python-can bus, send-only if asked,
  :class:`BusOpenError` with the command that brings a missing channel up;
* :mod:`ppm_driver.canbus.frames`: SocketCAN error frames decoded, bits of a frame counted;
* :mod:`ppm_driver.canbus.errors`: the exceptions (:class:`CanBusError` and below);
* :mod:`ppm_driver.canbus.ipc`: ``ppm_ipc``, a python-can interface between the processes of
  one machine (for the simulation, the benchmarks and the tests).

The servo master and the fake drives both build on it; it imports neither.
"""

from ppm_driver.canbus.bus import open_bus
from ppm_driver.canbus.errors import BusOpenError, CanBusError
from ppm_driver.canbus.frames import (bus_off_error_frame, describe_error_frame, frame_bits,
                                      is_severe_error_frame)

__all__ = ['BusOpenError', 'CanBusError', 'bus_off_error_frame', 'describe_error_frame',
           'frame_bits', 'is_severe_error_frame', 'open_bus']
