"""EMCY codes: descriptions of known codes, CiA 301 groups for others, the one-line format."""

import subprocess
import sys

import pytest

from ppm_driver import cia402


@pytest.mark.parametrize('code, description', [
    (cia402.EMCY_FOLLOWING_ERROR, 'following error'),
    (cia402.EMCY_NO_ERROR, 'error reset / no error'),
    (cia402.EMCY_CAN_ERROR_PASSIVE, 'CAN in error passive mode'),
    (cia402.EMCY_MOTOR_BLOCKED, 'motor blocked'),
    (0x3310, 'voltage error'),              # not ours: its CiA 301 group
    (0x2100, 'current error'),
    (0x4210, 'temperature error'),
    (0x5000, 'device hardware error'),
    (0x6100, 'device software error'),
    (0x8200, 'monitoring error'),
    (0xFF01, 'device specific error'),
    (0x0001, 'error reset / no error error'),
    (0x9000, 'external error error'),
    (0x7500, 'unknown error'),              # 0x70xx only is "additional modules"
    (0xA000, 'unknown error'),
])
def test_describe_emcy(code: int, description: str) -> None:
    """Known codes by name, others by their group, outside every group 'unknown error'."""
    assert cia402.describe_emcy(code) == description


def test_format_emcy() -> None:
    """Code and register in hex with the description between them."""
    assert cia402.format_emcy(0x8611, 0x20) == \
        'EMCY 0x8611 (following error), error register 0x20'
    assert cia402.format_emcy(0x2310) == \
        'EMCY 0x2310 (continuous over-current), error register 0x00'


def test_profile_imports_no_bus_library() -> None:
    """The drive profile loads without python-can and canopen (a fresh interpreter says)."""
    script = ('import sys, ppm_driver.cia402; '
              'print(sorted(m for m in ("can", "canopen") if m in sys.modules))')
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == '[]'
