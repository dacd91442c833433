"""Our SYNCs are told from another master's by the time each left."""

import pytest

from ppm_driver.servo.cycle.table import CycleTable, RING_CYCLES, table_size
from ppm_driver.servo.cycle.own_syncs import OwnSyncs

PERIOD_S = 0.002
START_S = 1000.0


def send_syncs(table: CycleTable, count: int) -> list:
    """Record ``count`` more SYNCs as the cycle does (before sending); return their times."""
    first = table.syncs_sent + 1
    times = []
    for number in range(first, first + count):
        sync_time = START_S + number * PERIOD_S
        table.record_sync(number, sync_time, [None])
        table.set_counters(number, 0, 0, 0.0)
        times.append(sync_time)
    return times


@pytest.fixture
def table() -> CycleTable:
    """Return an empty table for one drive."""
    return CycleTable(bytearray(table_size(1)), 1)


def test_each_of_our_syncs_is_ours_once(table: CycleTable) -> None:
    """Frames stamped just after our SYNCs are ours; a second frame in a cycle is not."""
    own = OwnSyncs(table)
    times = send_syncs(table, 5)
    assert [own.is_ours(t + 0.0001) for t in times] == [True] * 5
    assert not own.is_ours(times[-1] + 0.0005)        # a second SYNC after our last one


def test_frames_still_queued_at_a_restart_stay_ours(table: CycleTable) -> None:
    """Echoes of our SYNCs received after a restart (a configure) are ours, not foreign."""
    own = OwnSyncs(table)
    times = send_syncs(table, 10)
    for sync_time in times[:4]:
        assert own.is_ours(sync_time + 0.0001)
    own.restart()                                  # a configure while 6 echoes are queued
    later = send_syncs(table, 3)
    assert all(own.is_ours(t + 0.0001) for t in times[4:] + later)


def test_a_foreign_master_interleaved_with_ours_is_found(table: CycleTable) -> None:
    """Another master at our rate, half a period off: its first SYNC is caught."""
    own = OwnSyncs(table)
    verdicts = []
    for sync_time in send_syncs(table, 4):
        verdicts.append(own.is_ours(sync_time + 0.0001))
        verdicts.append(own.is_ours(sync_time + PERIOD_S / 2))
    assert verdicts[0] and not verdicts[1]


def test_a_sync_before_our_first_one_is_foreign(table: CycleTable) -> None:
    """Before our cycle sent anything (the listen before start), any SYNC is foreign."""
    own = OwnSyncs(table)
    assert not own.is_ours(START_S)
    send_syncs(table, 1)
    assert not own.is_ours(START_S)                # stamped before our first SYNC


def test_a_frame_older_than_the_ring_is_not_judged(table: CycleTable) -> None:
    """A frame processed later than the ring reaches is let through, a new-looking one not."""
    own = OwnSyncs(table)
    times = send_syncs(table, RING_CYCLES + 10)
    assert own.is_ours(times[0] + 0.0001)           # older than the ring: no judgement
    assert not own.is_ours(times[0] - 3600.0)       # far older: another clock, not ours


def test_without_timestamps_syncs_are_counted(table: CycleTable) -> None:
    """An interface without timestamps: more SYNCs received than sent is another master."""
    own = OwnSyncs(table)
    send_syncs(table, 2)
    assert own.is_ours(None) and own.is_ours(0.0)
    assert not own.is_ours(None)


def test_a_late_frame_while_the_oldest_entry_is_rewritten_is_ours(table: CycleTable) -> None:
    """A frame older than the ring, judged while the cycle records over the oldest entry.

    The next SYNC is recorded before it is counted, so the oldest entry may already be its.
    """
    own = OwnSyncs(table)
    times = send_syncs(table, RING_CYCLES + 10)
    newest = table.syncs_sent
    table.record_sync(newest + 1, START_S + (newest + 1) * PERIOD_S, [None])   # not counted
    assert own.is_ours(times[0] + 0.0001)


def test_a_sync_recorded_but_not_yet_counted_is_ours(table: CycleTable) -> None:
    """A frame received between the ring record and the counters' update is ours.

    The cycle records a SYNC before it sends it and counts it after: a receive thread that
    handles the frame in between sees the count of the SYNC before.
    """
    own = OwnSyncs(table)
    times = send_syncs(table, 3)
    assert all(own.is_ours(t + 0.0001) for t in times)
    number = table.syncs_sent + 1
    table.record_sync(number, START_S + number * PERIOD_S, [None])   # sent, not yet counted
    assert table.syncs_sent == number - 1
    assert table.sync_at(START_S + number * PERIOD_S + 0.0001) == number
    assert own.is_ours(START_S + number * PERIOD_S + 0.0001), own.verdict
    assert not own.is_ours(START_S + number * PERIOD_S + 0.0005)    # a second one: foreign
