"""RPDO1 frames and a recording bus for the tests of the cycle."""

import struct

from ppm_driver.servo.cycle.step import SyncCycle
from ppm_driver.servo.cycle.table import CycleTable

COB_RPDO1 = 0x201


def rpdo1(target: int, controlword: int = 0x0F) -> bytes:
    """Return RPDO1 data: controlword (16 bit) and target (32 bit, at byte 2)."""
    return struct.pack('<Hi', controlword, target)


class Bus:
    """Records the frames a cycle sends."""

    def __init__(self) -> None:
        self.frames = []

    def send(self, cob_id: int, data: bytes) -> None:
        """Keep one frame."""
        self.frames.append((cob_id, bytes(data)))

    def targets(self) -> list:
        """Return the target of every RPDO1 sent, in order."""
        return [struct.unpack('<Hi', data)[1] for cob_id, data in self.frames
                if cob_id == COB_RPDO1]


def run(table: CycleTable, bus: Bus, cycles: int) -> SyncCycle:
    """Run ``cycles`` cycles (no spacing: period 0)."""
    cycle = SyncCycle(table, bus.send, 0.0)
    for _ in range(cycles):
        assert cycle.step()
    return cycle
