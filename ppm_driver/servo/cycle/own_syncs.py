"""Tell the SYNCs our cycle process sent from another master's, by the time each left.

Our SYNC cycle process (:mod:`.in_process`) records each SYNC's number and time in the cycle
table's ring *before* it sends it, so the frame's timestamp (``ppm_ipc``: the time it was
sent; SocketCAN: when the kernel received it) falls after that SYNC's record and before the
next one's.  Each of our SYNC numbers is therefore claimed by exactly one received frame; a
second frame in the same interval, or one before our first SYNC, came from someone else.

The match is by time, not by counting received against sent SYNCs: frames still queued for
the receive thread when a count would be reset (a reconnect, a configure) arrive later and
would push such a count past the SYNCs sent on a loaded machine.  Only a frame without a
timestamp is judged by counting.
"""

from typing import Optional

from ppm_driver.servo.cycle.table import RING_CYCLES, STALE_STAMP_S, CycleTable


class OwnSyncs:
    """Claims each SYNC of ``table`` once; anything else is another master's SYNC.

    :param table: the cycle table our cycle process records its SYNCs in.
    """

    def __init__(self, table: CycleTable) -> None:
        self._table = table
        self._claimed = 0           # highest SYNC number a received frame was matched to
        self._counted = 0           # SYNCs received without a timestamp (counted instead)
        self.verdict = ''           # why the last frame judged foreign was not ours

    def is_ours(self, timestamp: Optional[float]) -> bool:
        """Return whether a SYNC received with ``timestamp`` [s, time.time()] is ours.

        True also for a frame older than the ring (processed that late: nothing to judge it
        by).  A frame without a timestamp is judged by counting.  :attr:`verdict` says why
        a frame was not ours.
        """
        table = self._table
        if not timestamp:
            self._counted += 1
            self.verdict = f'SYNC {self._counted} received, {table.syncs_sent} sent'
            return self._counted <= table.syncs_sent
        number = table.sync_at(timestamp)
        if number is None:
            self.verdict = f'stamped {timestamp:.6f}, before our first SYNC in the ring'
            return self._older_than_ring(timestamp)
        if number <= self._claimed:
            self.verdict = (f'stamped {timestamp:.6f}, in the cycle of our SYNC {number} '
                            f'(sent {table.sync_time(number)}), whose frame came already')
            return False
        self._claimed = number
        return True

    def restart(self) -> None:
        """Judge afresh (a configure); frames still queued for SYNCs sent before stay ours."""
        sent = self._table.syncs_sent
        self._claimed = min(self._claimed, sent)     # lower only if the table is new
        self._counted = sent

    def _older_than_ring(self, timestamp: float) -> bool:
        newest = self._table.syncs_sent
        if newest < RING_CYCLES:
            return False                     # before our first SYNC: not ours
        # The oldest entry may already hold the next SYNC (recorded before it is counted):
        # the one after it is the oldest that stays.  Unsure (read while rewritten): ours.
        oldest = self._table.sync_time(newest - RING_CYCLES + 2)
        return oldest is None or timestamp > oldest - STALE_STAMP_S
