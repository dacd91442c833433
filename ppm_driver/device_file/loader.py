"""Load a drive's EDS or DCF file into a canopen ObjectDictionary, tolerant of vendors' quirks.

Vendors' files are read as they are published.  Before ``canopen`` parses one, the text is
repaired where a file departs from CiA 306 in ways that do not change what it describes:

* the encoding: UTF-8 (with or without a byte order mark), else Windows-1252, else Latin-1
  (every byte decodes), so a vendor's non-ASCII character in a name or comment does not stop
  the load;
* the case of keys: CiA 306 keys are case-insensitive, canopen's parser is not, so ``lines=0``
  becomes ``Lines=0`` (every key canopen reads is written in its standard spelling);
* a ``[Comments]`` section whose ``Lines`` count does not match its ``LineN`` keys is commented
  out (the comments describe nothing canopen uses);
* a key given twice in a section keeps its first value (the later lines are commented out);
  a section given twice keeps its first occurrence.

Every repair keeps the line numbers, and is listed in :attr:`DeviceFile.repairs`.  A file
that still cannot be loaded raises :class:`DeviceFileError`, one line naming the file, the
line and what is wrong; the checks here find the faults canopen would report without a line
(a missing or non-numeric ``DataType``, a sub-index section without its object, ...).
"""

import configparser
import io
import pathlib
import re
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple, Union

import canopen
from canopen.objectdictionary import ObjectDictionaryError

from ppm_driver.device_file.errors import DeviceFileError

#: Keys canopen reads, in their standard spelling (CiA 306), by lower-case spelling.
STANDARD_KEYS: Dict[str, str] = {key.lower(): key for key in (
    'ParameterName', 'ObjectType', 'DataType', 'AccessType', 'DefaultValue', 'ParameterValue',
    'LowLimit', 'HighLimit', 'PDOMapping', 'SubNumber', 'CompactSubObj', 'NrOfEntries',
    'StorageLocation', 'ObjFlags', 'Lines', 'VendorName', 'VendorNumber', 'ProductName',
    'ProductNumber', 'RevisionNumber', 'OrderCode', 'SimpleBootUpMaster', 'SimpleBootUpSlave',
    'Granularity', 'DynamicChannelsSupported', 'GroupMessaging', 'NrOfRXPDO', 'NrOfTXPDO',
    'LSS_Supported', 'NodeID', 'Baudrate', 'Factor', 'Description', 'Unit',
    'SupportedObjects')}

#: Keys whose value canopen converts with ``int(value, 0)`` without catching an error.
NUMERIC_KEYS = ('ObjectType', 'DataType', 'PDOMapping', 'SubNumber', 'NrOfEntries',
                'VendorNumber', 'ProductNumber', 'RevisionNumber', 'NrOfRXPDO', 'NrOfTXPDO')

_SECTION = re.compile(r'^\s*\[(?P<name>[^\]]*)\]\s*(?:;.*)?$')
_OPTION = re.compile(r'^(?P<indent>\s*)(?P<key>[^=:;#\s][^=:]*?)\s*[=:](?P<value>.*)$')
_LINE_KEY = re.compile(r'^line(?P<number>\d+)$', re.IGNORECASE)
_INDEX_SECTION = re.compile(r'^[0-9A-Fa-f]{4}$')
_SUB_SECTION = re.compile(r'^(?P<index>[0-9A-Fa-f]{4})sub(?P<sub>[0-9A-Fa-f]+)$', re.IGNORECASE)
_ENCODINGS = ('utf-8-sig', 'cp1252', 'latin-1')
#: CiA 306 object types with a value of their own (VAR, DOMAIN) and with sub-indices.
_VARIABLE_TYPES = (0x2, 0x7)
_COMPOSITE_TYPES = (0x8, 0x9)


@dataclass
class _Section:
    name: str
    line: int
    options: Dict[str, Tuple[str, int]] = field(default_factory=dict)   # key -> (value, line)


@dataclass(frozen=True)
class DeviceFile:
    """A loaded EDS/DCF file: its object dictionary and the repairs its text needed.

    :param path: the file.
    :param dictionary: the object dictionary (COB-IDs with ``$NODEID`` resolved for
        ``node_id``, when one was given).
    :param encoding: the encoding the text was read with.
    :param repairs: one line per repair of the text (``'line 9: key lines written Lines'``).
    """

    path: str
    dictionary: canopen.ObjectDictionary
    encoding: str
    repairs: Tuple[str, ...]


def read_device_text(path: Union[str, pathlib.Path]) -> Tuple[str, str]:
    """Return the text of a device file and its encoding; DeviceFileError if unreadable."""
    try:
        data = pathlib.Path(path).read_bytes()
    except OSError as exc:
        raise DeviceFileError(path, None, f'cannot read: {exc.strerror or exc}') from None
    for encoding in _ENCODINGS:
        try:
            return data.decode(encoding), encoding
        except UnicodeDecodeError:
            continue
    raise DeviceFileError(path, None, 'cannot decode the text')   # latin-1 decodes any byte


def repair_device_text(text: str) -> Tuple[str, Tuple[str, ...]]:
    """Return the text with the quirks of the module docstring repaired, and the repairs.

    The result has as many lines as the input, each at its place.
    """
    lines = text.splitlines()
    repairs: List[str] = []
    sections = _scan(lines, repairs)
    for section in sections:
        if section.name.lower() == 'comments' and not _comments_consistent(section):
            for number in [section.line] + [line for _, line in section.options.values()]:
                lines[number - 1] = ';' + lines[number - 1]
            repairs.append(f'line {section.line}: [Comments] has a Lines count that does not '
                           f'match its LineN keys; commented out')
    return '\n'.join(lines) + '\n', tuple(repairs)


def load_device_file(path: Union[str, pathlib.Path],
                     node_id: Optional[int] = None) -> DeviceFile:
    """Read, repair, check and load an EDS/DCF file; DeviceFileError (one line) if it cannot.

    :param node_id: the node ID ``$NODEID`` stands for (a DCF's own NodeID when None).
    """
    text, encoding = read_device_text(path)
    repaired, repairs = repair_device_text(text)
    lines = repaired.splitlines()
    sections = {section.name.lower(): section for section in _scan(lines, [])}
    _check(path, sections)
    source = io.StringIO(repaired)
    source.name = str(path) if str(path).lower().endswith(('.eds', '.dcf')) else 'device.eds'
    try:
        dictionary = canopen.objectdictionary.import_od(source, node_id)
    except configparser.Error as exc:
        line = getattr(exc, 'lineno', None)
        if isinstance(exc, configparser.ParsingError) and exc.errors:
            line = exc.errors[0][0]
        section = getattr(exc, 'section', None)
        if line is None and isinstance(section, str) and section.lower() in sections:
            line = sections[section.lower()].line
        raise DeviceFileError(path, line, f'canopen cannot parse the file: {exc}') from None
    except (ValueError, KeyError, TypeError, IndexError, ObjectDictionaryError) as exc:
        raise DeviceFileError(path, None, f'canopen cannot load the file: {exc!r}') from None
    return DeviceFile(str(path), dictionary, encoding, repairs)


def load_object_dictionary(path: Union[str, pathlib.Path],
                           node_id: Optional[int] = None) -> canopen.ObjectDictionary:
    """Return the object dictionary of an EDS/DCF file; DeviceFileError (one line) if bad.

    :param node_id: the node ID ``$NODEID`` stands for (a DCF's own NodeID when None).
    """
    return load_device_file(path, node_id).dictionary


# ----------------------------------------------------------------------------------------
# The text, line by line


def _scan(lines: List[str], repairs: List[str]) -> List[_Section]:
    """Return the sections of the text; repair the case of keys and duplicates in ``lines``."""
    sections: List[_Section] = []
    seen: Dict[str, _Section] = {}
    current: Optional[_Section] = None
    duplicate = False
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped or stripped[0] in ';#':
            continue
        match = _SECTION.match(line)
        if match:
            name = match['name'].strip()
            duplicate = name.lower() in seen
            if duplicate:
                lines[number - 1] = ';' + line
                repairs.append(f'line {number}: section [{name}] repeated (first at line '
                               f'{seen[name.lower()].line}); commented out')
                continue
            current = _Section(name, number)
            seen[name.lower()] = current
            sections.append(current)
            continue
        if duplicate:
            lines[number - 1] = ';' + line
            continue
        match = _OPTION.match(line)
        if match is None or current is None:
            continue
        key, value = match['key'], match['value'].split(';')[0].strip()
        standard = _standard_key(key)
        if standard in current.options:
            lines[number - 1] = ';' + line
            repairs.append(f'line {number}: [{current.name}] {key} repeated (first at line '
                           f'{current.options[standard][1]}); commented out')
            continue
        if standard != key:
            lines[number - 1] = f'{match["indent"]}{standard}={match["value"]}'
            repairs.append(f'line {number}: key {key} written {standard}')
        current.options[standard] = (value, number)
    return sections


def _standard_key(key: str) -> str:
    line_key = _LINE_KEY.match(key)
    if line_key:
        return f'Line{line_key["number"]}'
    return STANDARD_KEYS.get(key.lower(), key)


def _comments_consistent(section: _Section) -> bool:
    text = section.options.get('Lines', ('', 0))[0]
    try:
        count = int(text, 0)
    except ValueError:
        return False
    return count >= 0 and all(f'Line{n}' in section.options for n in range(1, count + 1))


def _number(text: str) -> Optional[int]:
    try:
        return int(text.replace(' ', ''), 0)
    except ValueError:
        return None


def _check(path: Union[str, pathlib.Path], sections: Dict[str, _Section]) -> None:
    """Find the faults canopen reports without a line number; DeviceFileError naming it."""
    for section in sections.values():
        object_section = _INDEX_SECTION.match(section.name)
        sub_section = _SUB_SECTION.match(section.name)
        info = section.name.lower() in ('deviceinfo', 'devicecomissioning')
        if not (object_section or sub_section or info):
            continue
        for key in NUMERIC_KEYS:
            if key in section.options and _number(section.options[key][0]) is None:
                value, line = section.options[key]
                raise DeviceFileError(path, line, f'[{section.name}] {key}={value!r} is not a '
                                      f'number')
        if info:
            continue
        if sub_section and sub_section['index'].lower() not in sections:
            raise DeviceFileError(path, section.line, f'[{section.name}] has no object section '
                                  f'[{sub_section["index"]}]')
        if sub_section:
            parent = sections[sub_section['index'].lower()]
            parent_type = _number(parent.options.get('ObjectType', ('0x7', 0))[0])
            if parent_type not in _COMPOSITE_TYPES:
                raise DeviceFileError(path, section.line, f'[{section.name}] is a sub-index of '
                                      f'[{parent.name}], which is not an ARRAY or RECORD')
        if 'ParameterName' not in section.options:
            raise DeviceFileError(path, section.line, f'[{section.name}] has no ParameterName')
        object_type = _number(section.options.get('ObjectType', ('0x7', 0))[0])
        compact = 'CompactSubObj' in section.options
        if sub_section or object_type in _VARIABLE_TYPES or compact:
            for key in ('DataType', 'AccessType'):
                if key not in section.options:
                    raise DeviceFileError(path, section.line, f'[{section.name}] has no {key}')
