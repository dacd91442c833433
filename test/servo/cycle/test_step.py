"""The per-SYNC step: SYNC first, then the frames, queued targets at their SYNC."""

from ppm_driver.servo.cycle.step import SyncCycle
from ppm_driver.servo.cycle.table import CycleTable
from .frames import Bus, COB_RPDO1, rpdo1, run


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
