"""Emergency (EMCY) error codes: the ones this package produces or reacts to, and decoding.

Codes are CiA 301 "emergency error codes" with the drive-specific ones of CiA 402.
"""

from typing import Dict

from canopen.emcy import EmcyError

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


def describe_emcy(code: int) -> str:
    """Return a short description of an emergency error code, e.g. ``'following error'``."""
    if code in _KNOWN:
        return _KNOWN[code]
    group = EmcyError(code, 0, b'', 0.0).get_desc()
    return f'{group.lower()} error' if group else 'unknown error'


def format_emcy(code: int, register: int = 0) -> str:
    """Return ``'EMCY 0x8611 (following error), error register 0x20'``."""
    return f'EMCY 0x{code:04X} ({describe_emcy(code)}), error register 0x{register:02X}'
