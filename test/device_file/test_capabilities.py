"""What a device file says a drive has: existence, access, limits, defaults, modes."""

import pathlib
import re

from ppm_driver.device_file import DeviceCapabilities
from support.vendor_files import COPLEY, EPOS4, SHIPPED_EDS, vendor_file


def test_epos4_following_error_timeout_accepts_only_zero() -> None:
    """EPOS4's 0x6066 has LowLimit = HighLimit = 0; its 0x60A9 says rpm; CSP is listed."""
    drive = DeviceCapabilities.from_file(vendor_file(EPOS4), 1)
    timeout = drive.object(0x6066)
    assert timeout.exists and timeout.writable and timeout.limits() == (0, 0)
    assert not timeout.accepts(10) and timeout.accepts(0)
    assert drive.object(0x60A9).initial == 0x00B44700
    assert drive.object(0x60C2, 1).limits() == (0, 100)
    assert not drive.has(0x607C) and not drive.has(0x6091, 1)
    assert drive.supports_mode(8) is True
    assert (drive.pdo_count(True), drive.pdo_count(False)) == (4, 4)


def test_copley_has_no_consumer_heartbeat_and_unsigned_modes() -> None:
    """Copley: no 0x1016, 0x6060 UNSIGNED8, factor objects present, many without default."""
    drive = DeviceCapabilities.from_file(vendor_file(COPLEY), 1)
    assert not drive.has(0x1016, 1)
    assert drive.object(0x6060).data_type == 'UNSIGNED8'
    assert all(drive.has(index, 1) for index in (0x608F, 0x6091, 0x6092, 0x6096, 0x6097))
    assert drive.object(0x60C5).initial is None
    assert drive.supported_modes() == 0x3ED and drive.supports_mode(8)
    assert (drive.pdo_count(True), drive.pdo_count(False)) == (8, 8)


def test_an_object_the_file_lacks_is_not_an_error() -> None:
    """A missing object or sub-index is ``exists`` False, neither readable nor writable."""
    drive = DeviceCapabilities.from_file(SHIPPED_EDS, 1)
    for index, subindex in ((0x6091, 1), (0x6066, 3), (0x7FFF, 0)):
        info = drive.object(index, subindex)
        assert not info.exists and not info.readable and not info.writable
        assert info.limits() is None and not info.accepts(0)


def test_a_file_without_csp_in_6502_says_so(tmp_path: pathlib.Path) -> None:
    """0x6502 without bit 7: mode 8 is not supported; without 0x6502 the file does not say."""
    text = SHIPPED_EDS.read_text()
    section = re.search(r'^\[6502\]\n(?:[^\[].*\n?)*', text, re.M)[0]
    path = tmp_path / 'no_csp.eds'
    path.write_text(text.replace(section, re.sub(r'DefaultValue=\S+', 'DefaultValue=0x21',
                                                 section)))
    assert DeviceCapabilities.from_file(path, 1).supports_mode(8) is False
    path.write_text(text.replace(section, ''))
    assert DeviceCapabilities.from_file(path, 1).supports_mode(8) is None
