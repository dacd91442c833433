"""The table the master and its SYNC cycle share: frames, queued targets, the ring."""

import struct

from ppm_driver.servo.cycle.step import SyncCycle
from ppm_driver.servo.cycle.table import CycleTable, QUEUE_CYCLES, RING_CYCLES
from .frames import Bus, run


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
