"""A fake drive built from a vendor's EDS/DCF file: its object dictionary and its profile.

The file is loaded with :func:`ppm_driver.device_file.load_object_dictionary` (tolerant of
vendors' quirks, one-line errors), once per drive, with ``$NODEID`` standing for the drive's
node ID.  The drive then has exactly the file's objects (others abort 0x06020000), with the
file's data types, access (read-only objects abort 0x06010002) and ``LowLimit``/``HighLimit``
(:class:`~ppm_driver.fake_drives.dictionary.ObjectRules` aborts 0x06090031 above, 0x06090032
below), its PDO counts and mapping sizes, and its factory PDO configuration.

Values: a DCF's ``ParameterValue``, else the ``DefaultValue``, as canopen's LocalNode takes
them.  A DCF describes one drive at its own node ID: a node-relative COB-ID (``$NODEID`` in
the default) keeps the DCF's function code and takes this drive's node ID.  An object the
file gives no value gets a neutral one: the model's
:data:`~ppm_driver.fake_drives.model.NEUTRAL_VALUES` for its parameters, otherwise 0 (or the
low limit when 0 is outside the file's range).

Profile (:func:`file_profile`): the behaviour of a base profile (``strict`` by default), with
the file's supported modes (0x6502), the file's velocity unit where it states one (0x60A9:
rpm or rev/s times a power of ten, scaled by the profile's counts per revolution, the
acceleration unit that per second) and otherwise the profile's units (a vendor's manual
states them, e.g. Copley's 0.1 counts/s and 10 counts/s^2: set ``velocity_unit_counts`` and
``acceleration_unit_counts``).
"""

import dataclasses
import pathlib
from typing import Iterator, Optional, Tuple, Union

import canopen
from canopen.objectdictionary import datatypes

from ppm_driver import cia402
from ppm_driver.device_file import DeviceFileError, load_object_dictionary
from ppm_driver.fake_drives.errors import FakeDriveConfigError
from ppm_driver.fake_drives.model import NEUTRAL_VALUES
from ppm_driver.fake_drives.profiles import DriveProfile, SI_UNIT_RPM

#: 0x60A9 codes (CiA 402 / CiA 303-2): position "revolution", time "minute" and "second".
SI_REVOLUTION, SI_MINUTE, SI_SECOND = 0xB4, 0x47, 0x03
#: CiA 402 modes of operation by their bit in 0x6502 (bit n-1 for mode n, n = 1..10).
MODES = range(1, 11)
#: Lowest seven bits of a predefined-connection-set COB-ID: the node ID.
NODE_ID_BITS = 0x7F

PathLike = Union[str, pathlib.Path]


def file_object_dictionary(path: PathLike, node_id: int) -> canopen.ObjectDictionary:
    """Load a vendor's file as the object dictionary of the fake drive ``node_id``.

    FakeDriveConfigError (one line naming the file and the line) when it cannot be loaded.
    """
    try:
        dictionary = load_object_dictionary(path, node_id)
    except DeviceFileError as exc:
        raise FakeDriveConfigError(f'fake drive {node_id}: {exc}') from None
    for variable in _variables(dictionary):
        variable.value = _drive_value(variable, node_id)
    return dictionary


def file_profile(base: DriveProfile, dictionary: canopen.ObjectDictionary) -> DriveProfile:
    """Return ``base`` as a drive with the file's objects, modes and unit behaves.

    The factory PDOs are the file's (not the profile's own), the file's objects decide which
    exist (``absent_objects`` of the base profile are kept: a profile can take more away).
    """
    modes = _value(dictionary, cia402.OD_SUPPORTED_DRIVE_MODES)
    supported = (frozenset(mode for mode in MODES if modes >> (mode - 1) & 1)
                 if modes is not None else base.supported_modes)
    profile = dataclasses.replace(
        base, name=f'{base.name} ({_product(dictionary)})', file_dictionary=True,
        factory_pdos=False, supported_modes=supported, read_only_values={})
    code = _value(dictionary, cia402.OD_SI_UNIT_VELOCITY)
    if code is None:
        return dataclasses.replace(profile, si_unit_velocity=None, velocity_in_rpm=False)
    counts_per_unit = si_velocity_counts(code, base.counts_per_revolution)
    if counts_per_unit is None:
        raise FakeDriveConfigError(f'0x60A9 = 0x{code:08X} of {_product(dictionary)}: the '
                                   f'fake drives know revolution-based units only')
    if code == SI_UNIT_RPM:
        return dataclasses.replace(profile, si_unit_velocity=code, velocity_in_rpm=True)
    return dataclasses.replace(profile, si_unit_velocity=code, velocity_in_rpm=False,
                               velocity_unit_counts=counts_per_unit,
                               acceleration_unit_counts=counts_per_unit)


def si_velocity_counts(code: int, counts_per_revolution: int) -> Optional[float]:
    """Return counts/s in one unit of a 0x60A9 code (rpm or rev/s with a prefix), else None."""
    exponent = code >> 24
    exponent = exponent - 256 if exponent >= 128 else exponent
    position, time_code = (code >> 16) & 0xFF, (code >> 8) & 0xFF
    if position != SI_REVOLUTION or time_code not in (SI_MINUTE, SI_SECOND):
        return None
    per_second = 1.0 / 60.0 if time_code == SI_MINUTE else 1.0
    return counts_per_revolution * per_second * 10.0 ** exponent


def _variables(
        dictionary: canopen.ObjectDictionary) -> Iterator[canopen.objectdictionary.ODVariable]:
    for entry in dictionary.values():
        if isinstance(entry, canopen.objectdictionary.ODVariable):
            yield entry
        else:
            yield from entry.values()


def _drive_value(variable: canopen.objectdictionary.ODVariable, node_id: int) -> object:
    """Return the value the fake drive starts with (see the module docstring)."""
    if variable.value is not None:
        if variable.relative and isinstance(variable.value, int):
            return variable.value & ~NODE_ID_BITS | node_id
        return variable.value
    if variable.default is not None:
        return variable.default
    key = (variable.index, variable.subindex)
    if key in NEUTRAL_VALUES:
        return _within_limits(variable, NEUTRAL_VALUES[key])
    if variable.data_type in datatypes.NUMBER_TYPES:
        return _within_limits(variable, 0)
    return None


def _within_limits(variable: canopen.objectdictionary.ODVariable, value: int) -> int:
    if variable.data_type in datatypes.FLOAT_TYPES:
        return value
    low, high = _type_range(variable)
    low = low if variable.min is None else max(low, variable.min)
    high = high if variable.max is None else min(high, variable.max)
    return min(max(value, low), high)


def _type_range(variable: canopen.objectdictionary.ODVariable) -> Tuple[int, int]:
    bits = len(variable)
    if variable.data_type in datatypes.SIGNED_TYPES:
        return -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    return 0, (1 << bits) - 1


def _value(dictionary: canopen.ObjectDictionary, index: int) -> Optional[int]:
    if index not in dictionary:
        return None
    entry = dictionary[index]
    value = entry.value if entry.value is not None else entry.default
    return value if isinstance(value, int) else None


def _product(dictionary: canopen.ObjectDictionary) -> str:
    info = dictionary.device_information
    return ' '.join(str(part) for part in (info.vendor_name, info.product_name) if part) \
        or 'device file'
