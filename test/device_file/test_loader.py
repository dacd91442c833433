"""Loading vendors' EDS/DCF files: their quirks repaired, faults reported in one line."""

import configparser
import pathlib

import canopen
import pytest

from ppm_driver.device_file import (DeviceFileError, load_device_file, load_object_dictionary,
                                    repair_device_text)
from support.vendor_files import COPLEY, EPOS4, SHIPPED_EDS, vendor_file

MINIMAL = """[FileInfo]
FileName=minimal.eds

[DeviceInfo]
VendorName=test
NrOfRXPDO=0
NrOfTXPDO=0

[1000]
ParameterName=Device type
ObjectType=0x7
DataType=0x0007
AccessType=ro
DefaultValue=0x00020192

[6066]
ParameterName=Following error time out
ObjectType=0x7
DataType=0x0006
AccessType=rw
DefaultValue=0
LowLimit=0
HighLimit=0
"""


def write(tmp_path: pathlib.Path, text: str, name: str = 'drive.eds',
          encoding: str = 'utf-8') -> pathlib.Path:
    """Write an EDS text to a file and return its path."""
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


def line_of(text: str, start: str) -> int:
    """Return the 1-based number of the first line of ``text`` that starts with ``start``."""
    return next(number for number, line in enumerate(text.splitlines(), start=1)
                if line.startswith(start))


def test_the_shipped_eds_loads_unrepaired() -> None:
    """The fake drive's file needs no repair and has the objects the master writes."""
    loaded = load_device_file(SHIPPED_EDS, 1)
    assert loaded.repairs == ()
    assert 0x6066 in loaded.dictionary and 0x60C2 in loaded.dictionary


def test_copleys_lower_case_lines_key_is_repaired() -> None:
    """Copley's ``lines=0`` stops canopen; the loader writes it ``Lines`` and loads the file."""
    path = vendor_file(COPLEY)
    with pytest.raises(configparser.NoOptionError, match="No option 'Lines'"):
        canopen.objectdictionary.import_od(str(path), 1)
    loaded = load_device_file(path, 1)
    assert any('lines written Lines' in repair for repair in loaded.repairs)
    assert 0x6502 in loaded.dictionary and 0x1016 not in loaded.dictionary


def test_the_epos4_dcf_loads() -> None:
    """The EPOS4 DCF (maxon's tools) loads as it is; its configured values are kept."""
    dictionary = load_object_dictionary(vendor_file(EPOS4), 1)
    assert dictionary[0x60A9].value == 0x00B44700
    assert (dictionary[0x6066].min, dictionary[0x6066].max) == (0, 0)
    assert 0x607C not in dictionary


@pytest.mark.parametrize('encoding', ['cp1252', 'latin-1'])
def test_a_non_utf8_byte_is_decoded(tmp_path: pathlib.Path, encoding: str) -> None:
    """A vendor's byte outside UTF-8 (in a name) does not stop the load."""
    text = MINIMAL.replace('Following error time out', 'Schleppfehler-Zeit \u00b5s')
    loaded = load_device_file(write(tmp_path, text, encoding=encoding))
    assert loaded.encoding in ('cp1252', 'latin-1')
    assert loaded.dictionary[0x6066].name == 'Schleppfehler-Zeit \u00b5s'


def test_a_comments_section_that_miscounts_is_dropped(tmp_path: pathlib.Path) -> None:
    """``Lines=3`` with one LineN key: the comments are commented out, lines kept in place."""
    text = MINIMAL.replace('[DeviceInfo]', '[Comments]\nLines=3\nLine1=only one\n\n[DeviceInfo]')
    repaired, repairs = repair_device_text(text)
    assert len(repaired.splitlines()) == len(text.splitlines())
    assert repairs and '[Comments]' in repairs[0]
    load_device_file(write(tmp_path, text))


def test_a_repeated_key_keeps_its_first_value(tmp_path: pathlib.Path) -> None:
    """A repeated key (canopen's strict parser refuses it) keeps its first value."""
    text = MINIMAL.replace('HighLimit=0\n', 'HighLimit=0\nHighLimit=5\n')
    loaded = load_device_file(write(tmp_path, text))
    assert loaded.dictionary[0x6066].max == 0
    assert any('HighLimit repeated' in repair for repair in loaded.repairs)


@pytest.mark.parametrize('change, blamed', [
    (('DataType=0x0006', 'DataType=zero'), 'DataType=zero'),
    (('DataType=0x0006\n', ''), '[6066]'),
    (('AccessType=rw\n', ''), '[6066]'),
    (('[6066]', '[6066sub1]'), '[6066sub1]'),
    (('HighLimit=0\n', 'HighLimit=0\nthis line is no key\n'), 'this line is no key'),
])
def test_a_fault_is_one_line_naming_the_file_and_the_line(
        tmp_path: pathlib.Path, change: tuple, blamed: str) -> None:
    """A file canopen cannot load raises DeviceFileError: ``path:line: reason``, one line."""
    text = MINIMAL.replace(*change)
    path = write(tmp_path, text)
    with pytest.raises(DeviceFileError) as caught:
        load_object_dictionary(path)
    line = line_of(text, blamed)
    assert caught.value.line == line
    assert str(caught.value).startswith(f'{path}:{line}: ')
    assert '\n' not in str(caught.value)


def test_a_missing_file_names_it(tmp_path: pathlib.Path) -> None:
    """No file: the message names it, with no line."""
    with pytest.raises(DeviceFileError, match='missing.eds: cannot read') as caught:
        load_object_dictionary(tmp_path / 'missing.eds')
    assert caught.value.line is None
