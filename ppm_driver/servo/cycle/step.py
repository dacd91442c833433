"""The per-SYNC step of the cycle over a :class:`~ppm_driver.servo.cycle.table.CycleTable`.

:class:`SyncCycle` is what the cycle thread (:mod:`.in_thread`) and the cycle process
(:mod:`.in_process`) both run every period: take the RPDO1 frames the drives apply at the
next SYNC from the table's slots and queue, record the SYNC in the ring, send SYNC, then the
frames.  It takes no lock of the master: everything it reads, the master wrote into the table.
"""

import time
from typing import Callable, Optional, Tuple

from ppm_driver.servo.cycle.table import TARGET, CycleTable

#: ``send(cob_id, data)``: puts one frame on the bus (raises on failure).
Sender = Callable[[int, bytes], None]


class SyncCycle:
    """One cycle step over a table, the same in a thread and in the cycle process.

    :param table: the shared table.
    :param send: ``send(cob_id, data)`` puts one frame on the bus (raises on failure).
    :param period: SYNC period [s]; a SYNC less than half of it after the last is skipped.
    """

    #: Shortest interval between two SYNCs, in periods.
    MIN_SPACING_PERIODS = 0.5

    def __init__(self, table: CycleTable, send: Sender, period: float) -> None:
        self.table = table
        self._send = send
        self._min_spacing = self.MIN_SPACING_PERIODS * period
        self._last_sync: Optional[float] = None
        self._pending: list = [None] * table.slots       # targets sent after the last SYNC
        self._current: list = [None] * table.slots       # target each drive holds
        self._generations: list = [None] * table.slots   # generation of each slot seen
        syncs, self.skipped, self.errors, _ = table.counters()
        self.syncs = syncs

    def step(self, overruns: int = 0) -> bool:
        """Run one cycle if the master lets it; return whether a SYNC was sent.

        ``overruns``: deadlines the periodic thread skipped so far (added to the count).
        Raises what ``send`` raises (after counting it).
        """
        table = self.table
        now = time.monotonic()
        if not table.running:
            self._last_sync = None
            self._pending = [None] * table.slots
            table.set_counters(self.syncs, self.skipped + overruns, self.errors, now)
            return False
        if self._last_sync is not None and now - self._last_sync < self._min_spacing:
            self.skipped += 1
            table.set_counters(self.syncs, self.skipped + overruns, self.errors, now)
            return False
        number = self.syncs + 1
        # The frames sent after this SYNC are taken before it leaves: a master woken by this
        # SYNC writes the next ones, always for the next cycle (never raced mid-cycle).
        frames = [self._frame(slot, number + 1) for slot in range(table.slots)]
        # Recorded before SYNC leaves, so that a TPDO answering it (stamped later) always
        # finds its target, even if this thread is preempted right after sending.
        table.record_sync(number, time.time(), self._pending)
        self.syncs = number
        table.set_counters(number, self.skipped + overruns, self.errors, now)
        self._pending = [None] * table.slots
        try:
            self._send(0x080, b'')
            self._last_sync = time.monotonic()
            for slot, frame in enumerate(frames):
                if frame is not None:
                    cob_id, data, target = frame
                    self._send(cob_id, data)
                    self._pending[slot] = target
        except Exception:   # noqa: B902 - counted, then the caller reports it
            self.errors += 1
            table.set_counters(self.syncs, self.skipped + overruns, self.errors, now)
            raise
        return True

    def _frame(self, slot: int, applied_at: int) -> Optional[Tuple[int, bytes, int]]:
        """Return (COB-ID, data, target) of the RPDO a drive applies at SYNC ``applied_at``."""
        entry = self.table.read_slot(slot)
        if entry is None:
            self._current[slot] = None
            return None
        cob_id, data, immediate, generation, target_offset = entry
        if generation != self._generations[slot] or self._current[slot] is None:
            self._generations[slot] = generation       # a new immediate target
            self._current[slot] = immediate
        if target_offset < 0:
            return cob_id, data, immediate
        queued = self.table.queued_target(slot, applied_at, generation)
        if queued is not None:
            self._current[slot] = queued
        target = self._current[slot]
        if target != immediate:
            data = data[:target_offset] + TARGET.pack(target) + data[target_offset + 4:]
        return cob_id, data, target
