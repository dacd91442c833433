"""Two CAN endpoints run as separate processes on vcan0 by test_vcan_harness.py.

``receive CHANNEL READY_FILE TIMEOUT_S``: open three receivers on the channel (python-can
socketcan bus with a kernel filter, a raw AF_CAN socket with a kernel filter set by hand, and an
unfiltered python-can bus), create READY_FILE, collect frames until the END frame, print JSON.

``send CHANNEL READY_FILE TIMEOUT_S``: wait for READY_FILE, send FRAMES then the END frame, print
JSON.
"""

import json
import os
from pathlib import Path
import socket
import struct
import sys
import time

import can

FILTER_ID = 0x181             # TPDO1 of node 1: the one COB-ID the filtered receivers accept
FILTER_MASK = 0x7FF
FRAMES = ((0x080, b''), (0x181, b'\x01\x02\x03'), (0x701, b'\x05'), (0x601, b'\x40\x41\x60'),
          (0x181, b'\x04'))
END_FRAME = (FILTER_ID, b'END')
CAN_FRAME_FORMAT = '=IB3x8s'  # struct can_frame: id, length, padding, data
POLL_TIMEOUT_S = 0.5


def _frame(arbitration_id: int, data: bytes) -> list:
    return [arbitration_id, data.hex()]


def _raw_filtered_socket(channel: str) -> socket.socket:
    raw = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    raw.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER,
                   struct.pack('=II', FILTER_ID, FILTER_MASK))
    raw.bind((channel,))
    raw.settimeout(POLL_TIMEOUT_S)
    return raw


def _receive_until_end(read, deadline: float) -> list:
    frames = []
    while time.monotonic() < deadline:
        frame = read()
        if frame is None:
            continue
        frames.append(_frame(*frame))
        if frame == END_FRAME:
            break
    return frames


def receive(channel: str, ready_file: Path, timeout_s: float) -> dict:
    """Collect what each of the three receivers gets; timeout_s bounds the whole wait."""
    kernel_filter = [{'can_id': FILTER_ID, 'can_mask': FILTER_MASK, 'extended': False}]
    with can.Bus(interface='socketcan', channel=channel, can_filters=kernel_filter) as filtered, \
            can.Bus(interface='socketcan', channel=channel) as unfiltered, \
            _raw_filtered_socket(channel) as raw:
        ready_file.write_text(str(os.getpid()))
        deadline = time.monotonic() + timeout_s

        def read_bus(bus: can.BusABC):
            message = bus.recv(POLL_TIMEOUT_S)
            return None if message is None else (message.arbitration_id, bytes(message.data))

        def read_raw():
            try:
                can_id, length, data = struct.unpack(CAN_FRAME_FORMAT, raw.recv(16))
            except socket.timeout:
                return None
            return can_id & socket.CAN_SFF_MASK, data[:length]

        return {'pid': os.getpid(),
                'unfiltered': _receive_until_end(lambda: read_bus(unfiltered), deadline),
                'filtered': _receive_until_end(lambda: read_bus(filtered), deadline),
                'raw_filtered': _receive_until_end(read_raw, deadline)}


def send(channel: str, ready_file: Path, timeout_s: float) -> dict:
    """Wait up to timeout_s for the receiver, then send FRAMES and the END frame."""
    deadline = time.monotonic() + timeout_s
    while not ready_file.exists():
        if time.monotonic() > deadline:
            raise SystemExit(f'receiver not ready after {timeout_s} s')
        time.sleep(0.05)
    with can.Bus(interface='socketcan', channel=channel) as bus:
        for arbitration_id, data in FRAMES + (END_FRAME,):
            bus.send(can.Message(arbitration_id=arbitration_id, data=data,
                                 is_extended_id=False))
    return {'pid': os.getpid(), 'receiver_pid': int(ready_file.read_text()),
            'sent': [_frame(*frame) for frame in FRAMES + (END_FRAME,)]}


def main(argv: list[str]) -> int:
    """Run the endpoint named by argv[0]; print its JSON report."""
    if len(argv) != 4 or argv[0] not in ('receive', 'send'):
        print(__doc__, file=sys.stderr)
        return 2
    endpoint = receive if argv[0] == 'receive' else send
    print(json.dumps(endpoint(argv[1], Path(argv[2]), float(argv[3]))))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
