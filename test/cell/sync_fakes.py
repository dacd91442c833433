"""Stand-ins for the DriveSystem's SYNC view and the hub, for the SyncClock and DriveHub tests."""

import types

from ppm_driver.cell.sync_clock import SyncClock


class BusAhead:
    """A DriveSystem's SYNC view for the SyncClock: the bus runs at ``sent`` SYNCs."""

    sync_running = True
    sync_period = 0.002
    config = types.SimpleNamespace(master_thread_priority=0)    # no SCHED_FIFO here

    def __init__(self) -> None:
        self.sent = 100

    @property
    def first_open_sync(self) -> int:
        """The first SYNC whose frames are not taken."""
        return self.sent + 2

    def wait_for_cycle(self, timeout: float, cycles: int = 0) -> int:
        """Return the SYNC count (the bus waits for nobody here)."""
        return self.sent


class HubOf:
    """The part of DriveHub a SyncClock uses."""

    def __init__(self, system: BusAhead) -> None:
        self.system = system

    def set_clock(self, clock: SyncClock) -> None:
        """Nothing to remember."""

    def attached_system(self) -> BusAhead:
        """Return the system."""
        return self.system


class AnsweringSystem(BusAhead):
    """BusAhead whose drives answered up to ``answered`` and report the SYNC asked for."""

    def __init__(self) -> None:
        super().__init__()
        self.answered = (None, None, None)
        self.asked: list = []

    def answered_syncs(self) -> tuple:
        """Per drive the SYNC its newest TPDO answered."""
        return self.answered

    def actual_positions(self, sync=None) -> tuple:
        """Positions that name the SYNC they answer (x 1e-3 m)."""
        self.asked.append(sync)
        return (sync * 1e-3,) * 3

    def send_setpoints(self, positions, sync=None) -> None:
        """Accept anything."""
