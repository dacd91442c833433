"""The streamer's real-time clock in SYNC cycles of the hub's DriveSystem, streaming ahead."""

import math
import threading
import time
from typing import Optional

from ppm_driver import motion
from ppm_driver.cell.hub import DriveHub
from ppm_driver.rt import use_realtime_priority
from ppm_driver.servo import BusError, DriveSystem


class SyncClock:
    """The streamer's clock: time counted in SYNC cycles of the hub's DriveSystem, ahead.

    The drives apply a setpoint per SYNC, so the streamer computes each setpoint for the SYNC
    that will apply it (its *tag*) and the hub queues it for that SYNC
    (``DriveSystem.send_setpoints(..., sync=tag)``).  It plans :attr:`lead_cycles` SYNCs
    ahead of the bus: the cycle (a process of its own) sends the queued setpoints on time
    while this process is late by up to that many cycles (a busy executor, the planner, the
    machine), and after such a delay the streamer catches up at once (the clock does not wait
    while it is behind).  Later than that, it skips to the next SYNC it can still reach; the
    drives hold the last setpoint for the SYNCs between (:meth:`take_missed` counts them, and
    the StreamerRunner aborts a goal in motion rather than resume it at speed).  The
    hub hands the streamer the positions the drives reported for the setpoint
    ``lead_cycles + 2`` tags back: the streamer's path tolerance compares with that one
    (:func:`feedback_delay_cycles`).  While no system is attached or SYNC is not running
    it falls back to the monotonic clock (setpoints go with the next SYNC); the time never goes
    backwards.  The first wait on a new system gives the calling thread (the streamer's) the
    SCHED_FIFO priority ``master_thread_priority`` of the servo configuration.
    """

    #: Longest wait for one SYNC cycle before falling back to the monotonic clock [s].
    SYNC_TIMEOUT = 0.1
    #: SYNC cycles the setpoints are planned ahead of the bus (100 ms at 500 Hz).
    LEAD_CYCLES = 50

    def __init__(self, hub: DriveHub) -> None:
        self._hub = hub
        self.lead_cycles = self.LEAD_CYCLES
        self._now = time.monotonic()
        self._system: Optional[DriveSystem] = None
        self._tag: Optional[int] = None
        self.skipped_cycles = 0       # SYNCs no setpoint was made for (later than the lead)
        self._missed = 0              # of those, not yet taken by take_missed()
        self._realtime_thread: Optional[int] = None
        hub.set_clock(self)

    def now(self) -> float:
        """Return the current time [s] (advanced by :meth:`sleep_until`)."""
        return self._now

    def take_missed(self) -> int:
        """Return the SYNCs skipped since the last call (the drives held a setpoint)."""
        missed, self._missed = self._missed, 0
        return missed

    def tag_for(self, system: DriveSystem) -> Optional[int]:
        """Return the SYNC the current setpoint is for, if the clock runs on ``system``."""
        return self._tag if system is self._system else None

    def sleep_until(self, deadline: float) -> None:
        """Wait until ``deadline`` [s]: whole SYNC cycles when synchronised, else sleep."""
        system = self._hub.attached_system()
        if system is not None and system.sync_running:
            try:
                self._advance(system, deadline)
                return
            except BusError:   # no SYNC within SYNC_TIMEOUT: fall back for this period
                self._system, self._tag = None, None
        self._system, self._tag = None, None
        remaining = deadline - self._now
        if remaining > 0.0:
            time.sleep(remaining)
            self._now = deadline

    def _advance(self, system: DriveSystem, deadline: float) -> None:
        period = system.sync_period
        count = system.wait_for_cycle(self.SYNC_TIMEOUT, 0)
        earliest = system.first_open_sync         # the first SYNC whose frames are not taken
        count = max(count, earliest - 2)
        if system is not self._system or self._tag is None:
            if self._realtime_thread != threading.get_ident():
                # The streamer's thread keeps the drives' queue filled: it runs at the
                # priority of the master's receive thread, whose SYNCs it waits for.
                self._realtime_thread = threading.get_ident()
                use_realtime_priority(system.config.master_thread_priority, 'ppm-streamer')
            self._system, self._tag = system, earliest
            self._now = max(self._now, deadline)
            return
        cycles = max(0, math.ceil((deadline - self._now) / period - 1e-9))
        tag = self._tag + cycles
        if tag < earliest:                        # later than the lead: skip ahead
            self.skipped_cycles += earliest - tag
            self._missed += earliest - tag
            cycles += earliest - tag
            tag = earliest
        ahead = tag - (count + 1 + self.lead_cycles)
        if ahead > 0:
            count = system.wait_for_cycle(self.SYNC_TIMEOUT + ahead * period, ahead)
        self._tag = tag
        self._now += cycles * period


#: SYNC cycles from a setpoint's SYNC to the TPDO that reports it: applied at its SYNC,
#: sampled at the next one (CiA 402 drives answer with the position before the new target).
FEEDBACK_PIPELINE_CYCLES = 2


def feedback_delay_cycles(drives: object, tolerances: 'motion.Tolerances') -> int:
    """Return the streamer's ``feedback_delay_cycles`` [SYNC cycles] for ``drives``.

    With the in-process hub (bringup) the SyncClock streams ahead and the hub aligns the
    positions: ``LEAD_CYCLES + FEEDBACK_PIPELINE_CYCLES``; otherwise the motion
    configuration's own value (``tolerances``: a motion.Tolerances).
    """
    if isinstance(drives, DriveHub):
        return SyncClock.LEAD_CYCLES + FEEDBACK_PIPELINE_CYCLES
    return tolerances.feedback_delay_cycles
