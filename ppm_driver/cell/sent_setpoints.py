"""The setpoints queued for the latest SYNCs, so that feedback can be matched to its setpoint."""

import bisect
import threading
from typing import List, Optional, Sequence, Tuple

Vector3 = Tuple[float, float, float]


class SentSetpoints:
    """The setpoints [m] queued for the latest SYNCs, by SYNC number (thread-safe)."""

    #: SYNCs remembered (a few times SyncClock.LEAD_CYCLES).
    KEPT = 512
    #: A setpoint older than this many SYNCs is not taken as still in force: streaming has
    #: paused since (between goals the drives may have been homed, disabled, re-enabled).
    MAX_HOLD_SYNCS = 128

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._syncs: List[int] = []
        self._setpoints: List[Vector3] = []

    def add(self, sync: int, positions: Sequence[float]) -> None:
        """Remember the setpoint [m] queued for ``sync`` (SYNC numbers only grow; else reset)."""
        setpoint = (float(positions[0]), float(positions[1]), float(positions[2]))
        with self._lock:
            if self._syncs and sync <= self._syncs[-1]:
                self._syncs, self._setpoints = [], []
            self._syncs.append(sync)
            self._setpoints.append(setpoint)
            if len(self._syncs) > 2 * self.KEPT:
                del self._syncs[:self.KEPT], self._setpoints[:self.KEPT]

    def for_sync(self, sync: int) -> Optional[Vector3]:
        """Return the setpoint [m] in force at ``sync``: the last queued for it or before."""
        with self._lock:
            index = bisect.bisect_right(self._syncs, sync) - 1
            if index < 0 or sync - self._syncs[index] > self.MAX_HOLD_SYNCS:
                return None
            return self._setpoints[index]

    def clear(self) -> None:
        """Forget every setpoint (the drives' targets were reset: attach, enable, disable)."""
        with self._lock:
            self._syncs, self._setpoints = [], []
