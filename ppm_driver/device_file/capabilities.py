"""What a drive has, read from its EDS/DCF file: objects, access, limits, defaults, modes.

:class:`DeviceCapabilities` answers the questions the master and the fake drives ask of a
vendor's file: does the object exist, may it be written, which values does it accept
(``LowLimit``/``HighLimit``, else its type's range), what is its default (or, in a DCF, its
configured ``ParameterValue``), which CiA 402 modes does 0x6502 list.  An object the file
lacks gives an :class:`ObjectInfo` with ``exists`` False, never an exception.
"""

import pathlib
from dataclasses import dataclass
from typing import Dict, Optional, Tuple, Union

import canopen
from canopen.objectdictionary import datatypes

from ppm_driver.device_file.loader import DeviceFile, load_device_file

#: CiA 301 data type names by code (those canopen knows).
DATA_TYPE_NAMES: Dict[int, str] = {
    value: name for name, value in vars(datatypes).items()
    if name.isupper() and isinstance(value, int) and 0 < value <= 0x1B}

#: (smallest, largest) value of each integer data type, by name.
INTEGER_RANGES: Dict[str, Tuple[int, int]] = {
    'BOOLEAN': (0, 1),
    'INTEGER8': (-(1 << 7), (1 << 7) - 1), 'INTEGER16': (-(1 << 15), (1 << 15) - 1),
    'INTEGER24': (-(1 << 23), (1 << 23) - 1), 'INTEGER32': (-(1 << 31), (1 << 31) - 1),
    'INTEGER64': (-(1 << 63), (1 << 63) - 1),
    'UNSIGNED8': (0, (1 << 8) - 1), 'UNSIGNED16': (0, (1 << 16) - 1),
    'UNSIGNED24': (0, (1 << 24) - 1), 'UNSIGNED32': (0, (1 << 32) - 1),
    'UNSIGNED64': (0, (1 << 64) - 1),
}

#: Bit of 0x6502 "supported drive modes" for each CiA 402 mode of operation (0x6060 value).
MODE_BITS: Dict[int, int] = {1: 0, 2: 1, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}
#: Object index of "supported drive modes".
SUPPORTED_DRIVE_MODES = 0x6502

_READABLE = ('ro', 'rw', 'rwr', 'rww', 'const')
_WRITABLE = ('wo', 'rw', 'rwr', 'rww')


@dataclass(frozen=True)
class ObjectInfo:
    """One object (index, sub-index) as a device file describes it.

    :param exists: whether the file has the object; the other fields are empty otherwise.
    :param access: CiA 306 access type in lower case (``ro``, ``wo``, ``rw``, ``rwr``,
        ``rww``, ``const``).
    :param low: ``LowLimit`` of the file, None when it gives none.
    :param high: ``HighLimit`` of the file, None when it gives none.
    :param default: ``DefaultValue``, None when the file gives none.
    :param value: a DCF's ``ParameterValue`` (the configured value), None when absent.
    :param data_type: CiA 301 data type name, e.g. ``'UNSIGNED32'``.
    """

    index: int
    subindex: int
    exists: bool
    name: str = ''
    access: str = ''
    low: Optional[int] = None
    high: Optional[int] = None
    default: Optional[object] = None
    value: Optional[object] = None
    data_type: str = ''
    pdo_mappable: bool = False

    @property
    def readable(self) -> bool:
        """Whether an SDO upload of the object may succeed."""
        return self.exists and self.access in _READABLE

    @property
    def writable(self) -> bool:
        """Whether an SDO download of the object may succeed."""
        return self.exists and self.access in _WRITABLE

    @property
    def initial(self) -> Optional[object]:
        """The value the drive starts with: a DCF's ParameterValue, else DefaultValue."""
        return self.value if self.value is not None else self.default

    def label(self) -> str:
        """``'0x6066:00 (Following error time out)'`` for messages."""
        name = f' ({self.name})' if self.name else ''
        return f'0x{self.index:04X}:{self.subindex:02X}{name}'

    def limits(self) -> Optional[Tuple[int, int]]:
        """(smallest, largest) value accepted: the file's limits within the type's range.

        None for a non-integer object or one the file lacks.
        """
        type_range = INTEGER_RANGES.get(self.data_type)
        if not self.exists or type_range is None:
            return None
        low = type_range[0] if self.low is None else max(self.low, type_range[0])
        high = type_range[1] if self.high is None else min(self.high, type_range[1])
        return low, high

    def accepts(self, value: int) -> bool:
        """Whether ``value`` is within :meth:`limits` (False for an object the file lacks)."""
        limits = self.limits()
        return limits is not None and limits[0] <= value <= limits[1]

    def range_text(self) -> str:
        """``'0..0'`` or ``'0..255'`` (the type's range) for messages."""
        limits = self.limits()
        return 'none' if limits is None else f'{limits[0]}..{limits[1]}'


class DeviceCapabilities:
    """What a drive has, as its EDS/DCF file says.

    :param dictionary: the file's object dictionary (see :func:`load_device_file`).
    :param path: the file, for messages.
    """

    def __init__(self, dictionary: canopen.ObjectDictionary,
                 path: Union[str, pathlib.Path]) -> None:
        self.dictionary = dictionary
        self.path = str(path)

    @classmethod
    def from_file(cls, path: Union[str, pathlib.Path],
                  node_id: Optional[int] = None) -> 'DeviceCapabilities':
        """Load a file (DeviceFileError if it cannot be) and return its capabilities."""
        return cls.from_device_file(load_device_file(path, node_id))

    @classmethod
    def from_device_file(cls, device_file: DeviceFile) -> 'DeviceCapabilities':
        """Return the capabilities of a loaded file."""
        return cls(device_file.dictionary, device_file.path)

    @property
    def product(self) -> str:
        """``'maxon motor ag EPOS4 Module 50/15'`` (vendor and product name, as the file says)."""
        info = self.dictionary.device_information
        return ' '.join(str(part) for part in (info.vendor_name, info.product_name) if part)

    def object(self, index: int, subindex: int = 0) -> ObjectInfo:
        """Return what the file says of index:subindex; ``exists`` is False when it lacks it."""
        try:
            entry = self.dictionary[index]
            if not isinstance(entry, canopen.objectdictionary.ODVariable):
                entry = entry[subindex]
            elif subindex:
                return ObjectInfo(index, subindex, False)
        except KeyError:
            return ObjectInfo(index, subindex, False)
        return ObjectInfo(
            index, subindex, True, name=entry.name, access=(entry.access_type or '').lower(),
            low=entry.min, high=entry.max, default=entry.default, value=entry.value,
            data_type=DATA_TYPE_NAMES.get(entry.data_type, f'0x{entry.data_type:04X}'),
            pdo_mappable=bool(entry.pdo_mappable))

    def has(self, index: int, subindex: int = 0) -> bool:
        """Whether the file has the object."""
        return self.object(index, subindex).exists

    def supported_modes(self) -> Optional[int]:
        """Return 0x6502 (supported drive modes) as the file gives it, None if it cannot."""
        initial = self.object(SUPPORTED_DRIVE_MODES).initial
        return initial if isinstance(initial, int) else None

    def supports_mode(self, mode: int) -> Optional[bool]:
        """Whether 0x6502 lists a mode of operation; None when the file does not say."""
        modes = self.supported_modes()
        if modes is None or mode not in MODE_BITS:
            return None
        return bool(modes >> MODE_BITS[mode] & 1)

    def pdo_count(self, receive: bool) -> int:
        """Return how many RPDOs (``receive``) or TPDOs the file has mapping objects for."""
        base = 0x1600 if receive else 0x1A00
        return sum(1 for number in range(512) if base + number in self.dictionary)
