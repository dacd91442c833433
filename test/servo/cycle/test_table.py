"""The table the master and its SYNC cycle share: frames, queued targets, the ring."""

import struct

import pytest

from ppm_driver.servo.cycle.table import (CycleTable, QUEUE_CYCLES, RING_CYCLES, SyncCycle,
                                          table_size)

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


@pytest.fixture
def table() -> CycleTable:
    """Return a table for one drive, running, with an immediate target 100 (generation 1)."""
    table = CycleTable(bytearray(table_size(1)), 1)
    table.write_slot(0, COB_RPDO1, rpdo1(100), 100, 1, 2, True)
    table.set_running(True)
    return table


def run(table: CycleTable, bus: Bus, cycles: int) -> SyncCycle:
    """Run ``cycles`` cycles (no spacing: period 0)."""
    cycle = SyncCycle(table, bus.send, 0.0)
    for _ in range(cycles):
        assert cycle.step()
    return cycle


def test_sync_then_the_frames_and_nothing_while_not_running(table: CycleTable) -> None:
    """Each cycle: SYNC first, then RPDO1; a table not running sends nothing."""
    bus = Bus()
    run(table, bus, 2)
    assert [cob for cob, _ in bus.frames] == [0x080, COB_RPDO1] * 2
    table.set_running(False)
    assert not SyncCycle(table, bus.send, 0.0).step()
    assert len(bus.frames) == 4 and table.syncs_sent == 2


def test_queued_targets_go_out_for_their_sync_then_the_last_is_held(table: CycleTable) -> None:
    """A target queued for SYNC n is in the RPDO after SYNC n - 1; after the queue: hold."""
    bus = Bus()
    cycle = run(table, bus, 2)                          # SYNCs 1, 2
    for number in range(5, 9):
        table.queue_target(0, number, 1000 + number, 1)
    for _ in range(8):
        cycle.step()                                    # SYNCs 3..10
    assert bus.targets() == [100, 100, 100, 1005, 1006, 1007, 1008, 1008, 1008, 1008]


def test_the_ring_records_what_each_sync_applied(table: CycleTable) -> None:
    """Entry n holds the target sent after SYNC n - 1 (what the drive applies at SYNC n)."""
    bus = Bus()
    cycle = run(table, bus, 1)
    table.queue_target(0, 3, 300, 1)
    for _ in range(3):
        cycle.step()                                    # SYNCs 2, 3, 4
    assert table.targets_at(0, None, lag_cycles=0) == (100, 300, 300)
    assert table.target_change(0, 2, 3) == 200
    assert table.target_change(0, 1, 3) == 0            # SYNC 1 applied nothing recorded


def test_an_immediate_target_drops_the_queue(table: CycleTable) -> None:
    """A new generation (hold the actual position) ends the targets queued before it."""
    bus = Bus()
    cycle = run(table, bus, 1)
    for number in range(3, 10):
        table.queue_target(0, number, 5000 + number, 1)
    cycle.step()                                        # SYNC 2: sends the target for 3
    table.write_slot(0, COB_RPDO1, rpdo1(42), 42, 2, 2, True)
    for _ in range(3):
        cycle.step()
    assert bus.targets()[-4:] == [5003, 42, 42, 42]


def test_frames_are_taken_before_the_sync_leaves(table: CycleTable) -> None:
    """A master woken by SYNC n writes for the next cycle: never into the frames of SYNC n."""
    bus = Bus()

    def send(cob_id: int, data: bytes) -> None:
        bus.send(cob_id, data)
        if cob_id == 0x080:          # the master reacts to the SYNC at once
            table.write_slot(0, COB_RPDO1, rpdo1(777), 777, 3, 2, True)

    cycle = SyncCycle(table, send, 0.0)
    cycle.step()
    cycle.step()
    assert bus.targets() == [100, 777]


def test_a_slot_mid_write_keeps_the_last_good_frame(table: CycleTable) -> None:
    """An odd sequence (the master preempted while writing) never yields a torn frame."""
    assert table.read_slot(0)[2] == 100
    struct.pack_into('<I', table.buffer, table._slots_offset,
                     struct.unpack_from('<I', table.buffer, table._slots_offset)[0] + 1)
    struct.pack_into('<i', table.buffer, table._slots_offset + 24, -5)   # half written
    assert table.read_slot(0)[2] == 100


def test_ring_and_queue_are_bounded(table: CycleTable) -> None:
    """The ring keeps RING_CYCLES SYNCs; a queue entry is found only for its own SYNC."""
    bus = Bus()
    run(table, bus, 3 * RING_CYCLES)
    assert len(table.targets_at(0, None, 0)) == RING_CYCLES
    table.queue_target(0, 5, 55, 1)
    assert table.queued_target(0, 5, 1) == 55
    assert table.queued_target(0, 5 + QUEUE_CYCLES, 1) is None    # same place, other SYNC
    assert table.queued_target(0, 5, 2) is None                   # other generation


def test_sync_matched_by_time_whenever_processed(table: CycleTable) -> None:
    """A TPDO stamped with SYNC n's time answers n, however many SYNCs came since."""
    bus = Bus()
    cycle = SyncCycle(table, bus.send, 0.0)
    stamps = []
    for _ in range(10):
        cycle.step()
        stamps.append(table.sync_time(table.syncs_sent))
    assert table.sync_at(stamps[3]) == 4
    assert table.sync_at(stamps[3] + 1e-6) == 4
    assert table.sync_at(stamps[0] - 1.0) is None
    assert table.sync_at(None) is None


def test_counters_half_written_are_never_read(table: CycleTable) -> None:
    """A reader never sees a count the cycle is writing (struct writes byte by byte).

    Stands in for the cycle preempted mid-write: the sequence is odd, the count is half of
    0x1FF -> 0x200 (0x100, fewer than were sent): the last consistent count is returned.
    """
    table.set_counters(0x1FF, 0, 0, 1.0)
    assert table.syncs_sent == 0x1FF
    buffer = table.buffer
    sequence = struct.unpack_from('<I', buffer, 48)[0]
    assert sequence % 2 == 0
    struct.pack_into('<I', buffer, 48, sequence + 1)            # the cycle starts writing
    struct.pack_into('<Q', buffer, 16, 0x100)                   # ...and is preempted
    assert table.syncs_sent == 0x1FF
    assert table.counters()[0] == 0x1FF
    table.set_counters(0x200, 0, 0, 2.0)       # a cycle started again after one killed there
    assert table.syncs_sent == 0x200


def test_a_ring_entry_being_rewritten_has_no_time(table: CycleTable) -> None:
    """SYNC 1's entry while the cycle rewrites it for SYNC 1 + RING_CYCLES: no time, not 1's."""
    table.record_sync(1, 10.0, [100])
    table.set_counters(1, 0, 0, 0.0)
    assert table.sync_time(1) == 10.0 and table.sync_at(10.5) == 1
    offset = table._ring_offset + 1 * table._entry_size
    struct.pack_into('<Q', table.buffer, offset, 0)           # the cycle starts rewriting
    struct.pack_into('<d', table.buffer, offset + 8, 99.0)    # ...time half written
    assert table.sync_time(1) is None and table.sync_at(10.5) is None
