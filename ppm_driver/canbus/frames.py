"""CAN frames: SocketCAN error frames decoded, and the bits a frame takes on the wire."""

from typing import Iterable, List, Optional

import can

# SocketCAN error frame classes (linux/can/error.h): bits of the error frame's CAN ID.
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100
# data[1] of a CAN_ERR_CRTL frame.
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20

_CLASS_NAMES = (
    (CAN_ERR_TX_TIMEOUT, 'TX timeout'),
    (CAN_ERR_LOSTARB, 'lost arbitration'),
    (CAN_ERR_CRTL, 'controller problem'),
    (CAN_ERR_PROT, 'protocol violation'),
    (CAN_ERR_TRX, 'transceiver status'),
    (CAN_ERR_ACK, 'no ACK on transmission'),
    (CAN_ERR_BUSOFF, 'bus-off'),
    (CAN_ERR_BUSERROR, 'bus error'),
    (CAN_ERR_RESTARTED, 'controller restarted'),
)


def describe_error_frame(msg: can.Message) -> str:
    """Describe a SocketCAN error frame: ``'bus-off'``, ``'controller problem, error passive'``."""
    classes = msg.arbitration_id & 0x1FFFFFFF
    names: List[str] = [name for bit, name in _CLASS_NAMES if classes & bit]
    if classes & CAN_ERR_CRTL and len(msg.data) > 1:
        detail = msg.data[1]
        if detail & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
            names.append('error passive')
    return ', '.join(names) if names else f'error frame 0x{classes:X}'


def is_severe_error_frame(msg: can.Message) -> bool:
    """Return whether an error frame means the bus is unusable: the controller is bus-off.

    Single protocol errors are corrected by CAN's retransmission, and an error-passive
    controller still sends and receives: both are counted and logged only.
    """
    return bool(msg.arbitration_id & CAN_ERR_BUSOFF)


def bus_off_error_frame() -> can.Message:
    """Build the error frame a SocketCAN controller reports on bus-off."""
    return can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True,
                       is_extended_id=False, data=bytes(8))


# ----------------------------------------------------------------------------------------
# Bits on the wire (ISO 11898-1): for bus load figures computed from real frames.

#: Bits after the CRC that are never stuffed: CRC delimiter, ACK slot and delimiter, EOF (7),
#: intermission (3).
_UNSTUFFED_TRAILER_BITS = 1 + 2 + 7 + 3
_CRC15_POLYNOMIAL = 0x4599


def _crc15(bits: Iterable[int]) -> int:
    crc = 0
    for bit in bits:
        feedback = bit ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= _CRC15_POLYNOMIAL
    return crc


def _to_bits(value: int, width: int) -> List[int]:
    return [(value >> shift) & 1 for shift in range(width - 1, -1, -1)]


def frame_bits(msg: can.Message, stuffing: bool = True) -> int:
    """Return the number of bits a classic CAN data or remote frame takes on the bus.

    Counts start of frame to the end of the intermission, with the stuff bits that this very
    frame needs (computed from its identifier, data and CRC) unless ``stuffing`` is False.
    """
    dlc = len(msg.data) if not msg.is_remote_frame else (msg.dlc or 0)
    data_bits: List[int] = []
    if not msg.is_remote_frame:
        for byte in msg.data:
            data_bits += _to_bits(byte, 8)
    rtr = 1 if msg.is_remote_frame else 0
    if msg.is_extended_id:
        ident = msg.arbitration_id
        head = ([0] + _to_bits(ident >> 18, 11) + [1, 1] + _to_bits(ident & 0x3FFFF, 18)
                + [rtr, 0, 0])
    else:
        head = [0] + _to_bits(msg.arbitration_id, 11) + [rtr, 0, 0]
    body = head + _to_bits(dlc, 4) + data_bits
    body += _to_bits(_crc15(body), 15)
    stuff_bits = _count_stuff_bits(body) if stuffing else 0
    return len(body) + stuff_bits + _UNSTUFFED_TRAILER_BITS


def _count_stuff_bits(bits: List[int]) -> int:
    stuffed = 0
    previous: Optional[int] = None
    run = 0
    for bit in bits:
        if bit == previous:
            run += 1
        else:
            previous, run = bit, 1
        if run == 5:
            stuffed += 1
            previous, run = 1 - bit, 1   # the stuff bit starts the next run
    return stuffed
