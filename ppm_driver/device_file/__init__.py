"""Drives' EDS/DCF files: loaded tolerant of vendors' quirks, and what they say a drive has.

Below both the master (``servo``) and the fake drives: each reads a vendor's file the same
way.  :func:`load_object_dictionary` returns canopen's ObjectDictionary or raises
:class:`DeviceFileError` with a one-line message naming the file and the line;
:class:`DeviceCapabilities` answers per object whether it exists, its access, limits and
default, and which modes of operation 0x6502 lists.
"""

from ppm_driver.device_file.capabilities import (DeviceCapabilities, INTEGER_RANGES,
                                                 MODE_BITS, ObjectInfo)
from ppm_driver.device_file.errors import DeviceFileError
from ppm_driver.device_file.loader import (DeviceFile, load_device_file, load_object_dictionary,
                                           read_device_text, repair_device_text)

__all__ = ['DeviceCapabilities', 'DeviceFile', 'DeviceFileError', 'INTEGER_RANGES',
           'MODE_BITS', 'ObjectInfo', 'load_device_file', 'load_object_dictionary',
           'read_device_text', 'repair_device_text']
