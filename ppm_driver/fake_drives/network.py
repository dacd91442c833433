"""The fake drives' canopen network: gated sending, periodic frames, delayed answers.

Every frame a fake drive sends passes its gate (a silent or bus-off drive sends nothing, a
stopped heartbeat stays away).  Periodic frames (heartbeats) are sent by the set's
housekeeping thread, delayed SDO answers by an answer thread: no python-can periodic task and
no timer thread per drive.
"""

import heapq
import itertools
import logging
import threading
import time
from typing import Callable, List, Mapping, Protocol, Tuple

import can
import canopen

LOGGER = logging.getLogger(__name__)

#: Longest wait of the answer thread before it looks for new work [s].
ANSWER_POLL_S = 0.1


class SendGate(Protocol):
    """What decides whether a frame of one node goes out (the drive owning the COB-ID)."""

    def may_send(self, can_id: int) -> bool:
        """Whether the frame with ``can_id`` is sent."""


class PeriodicFrame:
    """A periodic frame (heartbeat) sent by the set's housekeeping thread."""

    def __init__(self, network: 'FakeNetwork', can_id: int, data: bytes,
                 period: float) -> None:
        self._network = network
        self.can_id = can_id
        self.data = bytes(data)
        self.period = period
        self.due = time.monotonic()
        self.active = True

    def stop(self) -> None:
        """Stop sending."""
        self.active = False
        self._network.remove_periodic(self)

    def update(self, data: bytes) -> None:
        """Change the payload."""
        self.data = bytes(data)


class FakeNetwork(canopen.Network):
    """canopen Network whose outgoing frames pass the sending drive's gate.

    :param bus: the open bus.
    :param gates: per node ID, the drive that decides what it may send.
    """

    def __init__(self, bus: can.BusABC, gates: Mapping[int, SendGate]) -> None:
        super().__init__(bus)
        self._gates = gates
        self._periodic: List[PeriodicFrame] = []
        self._periodic_lock = threading.Lock()
        self._later: List[Tuple[float, int, Callable[..., None], tuple]] = []
        self._later_ready = threading.Condition()
        self._order = itertools.count()

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """Send unless the drive owning the COB-ID is silent or off the bus."""
        drive = self._gates.get(can_id & 0x7F)
        if drive is not None and not drive.may_send(can_id):
            return
        try:
            super().send_message(can_id, data, remote)
        except can.CanError as exc:
            LOGGER.debug('fake drive send 0x%03X failed: %s', can_id, exc)

    def send_stamped(self, can_id: int, data: bytes, timestamp: float) -> None:
        """Send like :meth:`send_message`, the frame carrying ``timestamp`` (0: none)."""
        if not timestamp:
            self.send_message(can_id, data)
            return
        drive = self._gates.get(can_id & 0x7F)
        if drive is not None and not drive.may_send(can_id):
            return
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False,
                          timestamp=timestamp)
        try:
            with self.send_lock:
                self.bus.send(msg)
        except can.CanError as exc:
            LOGGER.debug('fake drive send 0x%03X failed: %s', can_id, exc)

    def send_error_frame(self, error_class: int) -> None:
        """Send a SocketCAN-style error frame of the given class (e.g. bus-off)."""
        msg = can.Message(arbitration_id=error_class, is_error_frame=True,
                          is_extended_id=False, data=bytes(8))
        with self.send_lock:
            self.bus.send(msg)

    def send_periodic(self, can_id: int, data: bytes, period: float,
                      remote: bool = False) -> PeriodicFrame:
        """Register a periodic frame (canopen's heartbeat producer calls this)."""
        task = PeriodicFrame(self, can_id, bytes(data or b''), period)
        with self._periodic_lock:
            self._periodic.append(task)
        return task

    def remove_periodic(self, task: PeriodicFrame) -> None:
        """Forget a stopped periodic frame."""
        with self._periodic_lock:
            if task in self._periodic:
                self._periodic.remove(task)

    def send_due(self, now: float) -> None:
        """Send the periodic frames that are due."""
        with self._periodic_lock:
            due = [task for task in self._periodic if task.active and now >= task.due]
            for task in due:
                task.due = max(task.due + task.period, now)
        for task in due:
            self.send_message(task.can_id, task.data)

    def later(self, delay: float, call: Callable[..., None], *args: object) -> None:
        """Run ``call(*args)`` on the answer thread ``delay`` seconds from now (in order)."""
        with self._later_ready:
            heapq.heappush(self._later, (time.monotonic() + delay, next(self._order), call,
                                         args))
            self._later_ready.notify()

    def run_later(self, stop: threading.Event) -> None:
        """Run the delayed calls when due, until ``stop`` is set (the answer thread)."""
        while not stop.is_set():
            with self._later_ready:
                wait = ANSWER_POLL_S
                if self._later:
                    wait = self._later[0][0] - time.monotonic()
                if wait > 0:
                    self._later_ready.wait(min(wait, ANSWER_POLL_S))
                    continue
                _, _, call, args = heapq.heappop(self._later)
            try:
                call(*args)
            except Exception:   # noqa: B902 - a bad answer must not stop the others
                LOGGER.exception('fake drive: delayed answer failed')
