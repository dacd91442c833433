"""CAN frames: bits of a frame on the wire, error frames decoded."""

import can
import pytest

from ppm_driver.canbus.frames import (bus_off_error_frame, describe_error_frame, frame_bits,
                                      is_severe_error_frame)

#: Classic base frame without stuffing: 44 bits + 8 per data byte + 3 intermission bits.
NOMINAL_BITS = 47


def test_all_zero_frame_bits_counted_by_hand() -> None:
    """ID 0, no data: 34 zero bits up to the CRC (CRC of zeros is 0) need 6 stuff bits."""
    assert frame_bits(can.Message(arbitration_id=0, data=b'', is_extended_id=False)) == 53
    assert frame_bits(can.Message(arbitration_id=0, data=b'', is_extended_id=False),
                      stuffing=False) == NOMINAL_BITS


@pytest.mark.parametrize('length', range(9))
def test_stuffing_stays_within_the_worst_case(length: int) -> None:
    """Nominal 47 + 8n bits; stuff bits at most (34 + 8n - 1) // 4."""
    for arbitration_id, fill in ((0x080, 0x00), (0x181, 0xFF), (0x2AA, 0x55), (0x7FF, 0x0F)):
        msg = can.Message(arbitration_id=arbitration_id, data=bytes([fill]) * length,
                          is_extended_id=False)
        nominal = NOMINAL_BITS + 8 * length
        assert frame_bits(msg, stuffing=False) == nominal
        assert nominal <= frame_bits(msg) <= nominal + (34 + 8 * length - 1) // 4


def test_extended_frame_is_longer() -> None:
    """An extended frame carries 20 more header bits than a base frame."""
    base = can.Message(arbitration_id=0x123, data=b'\x01', is_extended_id=False)
    extended = can.Message(arbitration_id=0x123, data=b'\x01', is_extended_id=True)
    assert frame_bits(extended, stuffing=False) - frame_bits(base, stuffing=False) == 20


def test_error_frames_classified() -> None:
    """Bus-off is severe; a protocol violation or an error-passive controller is counted."""
    assert is_severe_error_frame(bus_off_error_frame())
    assert 'bus-off' in describe_error_frame(bus_off_error_frame())
    protocol = can.Message(arbitration_id=0x008, is_error_frame=True, data=bytes(8))
    assert not is_severe_error_frame(protocol)
    assert describe_error_frame(protocol) == 'protocol violation'
    passive = can.Message(arbitration_id=0x004, is_error_frame=True,
                          data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0]))
    assert not is_severe_error_frame(passive)
    assert 'error passive' in describe_error_frame(passive)
