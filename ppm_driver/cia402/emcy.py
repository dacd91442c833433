"""Emergency (EMCY) error codes: the ones this package produces or reacts to, and decoding.

Codes are CiA 301 "emergency error codes" with the drive-specific ones of CiA 402.
"""

from typing import Dict, Tuple

EMCY_NO_ERROR = 0x0000
EMCY_GENERIC = 0x1000
EMCY_CONTINUOUS_OVER_CURRENT = 0x2310
EMCY_DC_LINK_OVER_VOLTAGE = 0x3210
EMCY_DC_LINK_UNDER_VOLTAGE = 0x3220
EMCY_DRIVE_TEMPERATURE = 0x4310
EMCY_MOTOR_BLOCKED = 0x7121
EMCY_POSITION_SENSOR = 0x7320
EMCY_CAN_OVERRUN = 0x8110         # CAN overrun (frames lost)
EMCY_CAN_ERROR_PASSIVE = 0x8120   # the drive's CAN controller is error passive
EMCY_HEARTBEAT_ERROR = 0x8130     # life guard or heartbeat consumer error
EMCY_CAN_BUS_OFF_RECOVERED = 0x8140   # recovered from bus-off
EMCY_FOLLOWING_ERROR = 0x8611
EMCY_REFERENCE_LIMIT = 0x8612

_KNOWN: Dict[int, str] = {
    EMCY_NO_ERROR: 'error reset / no error',
    EMCY_GENERIC: 'generic error',
    EMCY_CONTINUOUS_OVER_CURRENT: 'continuous over-current',
    EMCY_DC_LINK_OVER_VOLTAGE: 'DC link over-voltage',
    EMCY_DC_LINK_UNDER_VOLTAGE: 'DC link under-voltage',
    EMCY_DRIVE_TEMPERATURE: 'drive over-temperature',
    EMCY_MOTOR_BLOCKED: 'motor blocked',
    EMCY_POSITION_SENSOR: 'position sensor fault',
    EMCY_CAN_OVERRUN: 'CAN overrun',
    EMCY_CAN_ERROR_PASSIVE: 'CAN in error passive mode',
    EMCY_HEARTBEAT_ERROR: 'heartbeat or life guard error',
    EMCY_CAN_BUS_OFF_RECOVERED: 'recovered from bus-off',
    EMCY_FOLLOWING_ERROR: 'following error',
    EMCY_REFERENCE_LIMIT: 'reference (position) limit',
}


#: Error code groups of CiA 301 (table "emergency error codes"): (code, mask, name); the
#: first whose ``code & mask`` matches names a code that is not in :data:`_KNOWN`.
_GROUPS: Tuple[Tuple[int, int, str], ...] = (
    (0x0000, 0xFF00, 'error reset / no error'),
    (0x1000, 0xFF00, 'generic error'),
    (0x2000, 0xF000, 'current'),
    (0x3000, 0xF000, 'voltage'),
    (0x4000, 0xF000, 'temperature'),
    (0x5000, 0xFF00, 'device hardware'),
    (0x6000, 0xF000, 'device software'),
    (0x7000, 0xFF00, 'additional modules'),
    (0x8000, 0xF000, 'monitoring'),
    (0x9000, 0xFF00, 'external error'),
    (0xF000, 0xFF00, 'additional functions'),
    (0xFF00, 0xFF00, 'device specific'),
)


def describe_emcy(code: int) -> str:
    """Return a short description of an emergency error code, e.g. ``'following error'``.

    A code this package does not know is named by its CiA 301 group (``0x3310`` is a
    ``'voltage error'``), or ``'unknown error'`` outside every group.
    """
    if code in _KNOWN:
        return _KNOWN[code]
    for group_code, mask, group in _GROUPS:
        if code & mask == group_code:
            return f'{group} error'
    return 'unknown error'


def format_emcy(code: int, register: int = 0) -> str:
    """Return ``'EMCY 0x8611 (following error), error register 0x20'``."""
    return f'EMCY 0x{code:04X} ({describe_emcy(code)}), error register 0x{register:02X}'
