"""A third bus endpoint that records every frame, and polling waits (a predicate, an NMT state).

Frames are kept with the time python-can stamped them (on the ``virtual`` bus: when they were
sent), so tests can check the order of the bring-up and the spacing of SYNC frames.
"""

import threading
import time
from typing import Callable, List, NamedTuple

import can
from canopen.nmt import NmtError


class Frame(NamedTuple):
    """One recorded frame."""

    can_id: int
    data: bytes
    error: bool
    timestamp: float


class Capture:
    """A bus endpoint recording every frame on a channel."""

    def __init__(self, interface: str, channel: str) -> None:
        self._bus = can.Bus(interface=interface, channel=channel)
        self._frames: List[Frame] = []
        self._start = 0
        self._lock = threading.Lock()
        self._notifier = can.Notifier(self._bus, [self._on_message], timeout=0.1)

    def _on_message(self, msg: can.Message) -> None:
        with self._lock:
            self._frames.append(Frame(msg.arbitration_id, bytes(msg.data), msg.is_error_frame,
                                      msg.timestamp))

    def frames(self) -> List[Frame]:
        """Return the frames since the last :meth:`restart`, in order."""
        with self._lock:
            return self._frames[self._start:]

    def restart(self) -> None:
        """Forget the frames so far (for the next scenario)."""
        with self._lock:
            self._start = len(self._frames)

    def close(self) -> None:
        """Stop capturing."""
        self._notifier.stop(1.0)
        self._bus.shutdown()


def wait_until(predicate: Callable[[], bool], timeout: float, interval: float = 0.01) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` [s] passes; return its last value."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(interval)
    return True


def wait_for_nmt_state(node, state: str, timeout: float) -> str:
    """Wait for a heartbeat of canopen ``node`` reporting NMT ``state``; return the last seen.

    A heartbeat already on its way when an NMT command was sent still reports the old state,
    so the first heartbeat after a command proves nothing: wait for the one that counts.
    """
    deadline = time.monotonic() + timeout
    seen = ''
    while seen != state:
        left = deadline - time.monotonic()
        if left <= 0.0:
            break
        try:
            seen = node.nmt.wait_for_heartbeat(left)
        except NmtError:              # no heartbeat within the time left
            break
    return seen
