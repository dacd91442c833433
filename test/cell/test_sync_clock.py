"""SyncClock: SYNC-counted time ahead of the bus, skipped SYNCs, the feedback delay."""

from types import SimpleNamespace

from ppm_driver.cell.hub import DriveHub
from ppm_driver.cell.sync_clock import FEEDBACK_PIPELINE_CYCLES, feedback_delay_cycles, SyncClock

from .sync_fakes import BusAhead, HubOf


def test_sync_clock_counts_the_syncs_it_could_not_reach_once():
    """Late by less than the lead: nothing missed; later: the skipped SYNCs, reported once."""
    bus = BusAhead()
    clock = SyncClock(HubOf(bus))
    clock.sleep_until(clock.now())                   # attaches at the first open SYNC
    while clock.tag_for(bus) < bus.sent + 1 + SyncClock.LEAD_CYCLES:
        clock.sleep_until(clock.now() + bus.sync_period)     # runs ahead to its lead
    start = clock.tag_for(bus)
    bus.sent += SyncClock.LEAD_CYCLES - 10           # late, but within the lead
    clock.sleep_until(clock.now() + bus.sync_period)
    assert clock.take_missed() == 0 and clock.tag_for(bus) == start + 1
    bus.sent += SyncClock.LEAD_CYCLES + 20           # stalled longer than the lead
    tag = clock.tag_for(bus)
    clock.sleep_until(clock.now() + bus.sync_period)
    missed = bus.first_open_sync - (tag + 1)
    assert missed > 0 and clock.take_missed() == missed and clock.take_missed() == 0
    assert clock.tag_for(bus) == bus.first_open_sync and clock.skipped_cycles == missed


def test_feedback_delay_is_the_lead_and_the_pipeline_with_the_hub_only():
    """The hub aligns feedback LEAD_CYCLES + 2 back; other drives keep the motion config's."""
    tolerances = SimpleNamespace(feedback_delay_cycles=3)
    assert feedback_delay_cycles(DriveHub(), tolerances) == \
        SyncClock.LEAD_CYCLES + FEEDBACK_PIPELINE_CYCLES
    assert feedback_delay_cycles(object(), tolerances) == 3
