"""Clock abstraction: simulated time for tests, the monotonic clock for the real loop."""

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """A source of time in seconds (only differences matter)."""

    def now(self) -> float:
        """Return the current time [s]."""
        ...

    def sleep_until(self, deadline: float) -> None:
        """Return once :meth:`now` >= ``deadline`` [s] (or at once if it is already)."""
        ...

    def take_missed(self) -> int:
        """Return the cycles the drives got no setpoint for since the last call (and reset).

        A clock that streams ahead of the drives (the node layer's SyncClock) counts the
        cycles it could no longer reach; the others never miss one (0).
        """
        ...


class SimulatedClock:
    """Time that moves only when told to; :meth:`sleep_until` jumps to the deadline."""

    def __init__(self, start: float = 0.0):
        self._now = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        """Return the simulated time [s]."""
        with self._lock:
            return self._now

    def advance(self, seconds: float) -> float:
        """Move time forward by ``seconds`` (>= 0) and return the new time [s]."""
        if seconds < 0.0:
            raise ValueError(f'time cannot go backwards ({seconds} s)')
        with self._lock:
            self._now += seconds
            return self._now

    def sleep_until(self, deadline: float) -> None:
        """Jump to ``deadline`` if it lies in the future."""
        with self._lock:
            self._now = max(self._now, float(deadline))

    def take_missed(self) -> int:
        """Return 0: simulated time misses no cycle."""
        return 0


class MonotonicClock:
    """Wall-clock-independent real time (``time.monotonic``)."""

    def now(self) -> float:
        """Return ``time.monotonic()`` [s]."""
        return time.monotonic()

    def sleep_until(self, deadline: float) -> None:
        """Sleep until ``time.monotonic()`` reaches ``deadline`` [s]."""
        remaining = deadline - time.monotonic()
        if remaining > 0.0:
            time.sleep(remaining)

    def take_missed(self) -> int:
        """Return 0: each setpoint goes out when it is made."""
        return 0
