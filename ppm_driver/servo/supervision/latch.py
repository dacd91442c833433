"""The fault latch, and the thread that logs and tells the listeners.

:class:`FaultLatch` keeps the faults since the last reset, each once (by a key such as
``('heartbeat', 3)``), with its :class:`~ppm_driver.servo.status.FaultCause`.  It is guarded by
the drive system's lock.

:class:`EventDispatcher` is the only thread of the servo layer that writes log lines or calls
fault listeners: the CAN receive thread, the SYNC cycle and the supervisor (which sends the
master heartbeat) only queue, so a slow log handler or listener never delays a SYNC or a
heartbeat.
"""

import logging
import queue
import threading
from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple, Union

from ppm_driver.servo.errors import BusError, DriveError, DriveFaultError, ServoError
from ppm_driver.servo.status import FaultCause

FaultListener = Callable[[ServoError], None]

#: How long the dispatcher waits for an event before checking whether to stop [s].
DISPATCH_POLL_S = 0.1
#: How long stop() waits for the dispatcher to drain its queue [s].
DISPATCH_STOP_S = 2.0


@dataclass(frozen=True)
class LatchedFault:
    """A latched fault: the error, its cause, and the drive it concerns (None: the bus)."""

    error: ServoError
    cause: FaultCause
    node_id: Optional[int]


class FaultLatch:
    """The faults since the last reset, oldest first (the owner's lock guards it)."""

    def __init__(self) -> None:
        self._faults: List[LatchedFault] = []
        self._keys: set = set()

    def __bool__(self) -> bool:
        return bool(self._faults)

    def __len__(self) -> int:
        return len(self._faults)

    def latch(self, error: ServoError, key: tuple, cause: FaultCause,
              node_id: Optional[int] = None) -> bool:
        """Latch ``error`` unless a fault with ``key`` is latched; return whether it is new."""
        if key in self._keys:
            return False
        self._keys.add(key)
        self._faults.append(LatchedFault(error, cause, node_id))
        return True

    def clear(self) -> None:
        """Forget every fault (after a successful reset)."""
        self._faults.clear()
        self._keys.clear()

    @property
    def faults(self) -> Tuple[LatchedFault, ...]:
        """The latched faults, oldest first."""
        return tuple(self._faults)

    @property
    def errors(self) -> Tuple[ServoError, ...]:
        """The latched errors, oldest first."""
        return tuple(fault.error for fault in self._faults)

    def cause_for(self, node_id: int) -> Optional[FaultCause]:
        """Return why the drive ``node_id`` is stopped, None when nothing is latched.

        Its own first fault if it has one, else a fault of every axis (bus, second master),
        else STOPPED: the drive is healthy and stopped because another drive faulted.
        """
        if not self._faults:
            return None
        for fault in self._faults:
            if fault.node_id == node_id:
                return fault.cause
        for fault in self._faults:
            if fault.cause.concerns_every_axis:
                return fault.cause
        return FaultCause.STOPPED

    def refusal(self, action: str) -> ServoError:
        """Return the error that refuses ``action`` while faulted (of the first fault's type)."""
        first = self._faults[0].error
        message = f'cannot {action}: faulted ({first}); reset the fault, then enable'
        if isinstance(first, BusError):
            return BusError(message)
        if isinstance(first, DriveError):
            return DriveFaultError(message, node_id=first.node_id, axis=first.axis,
                                   emcy_code=getattr(first, 'emcy_code', None))
        return DriveFaultError(message)


_Event = Union[Tuple[int, str], ServoError, None]


class EventDispatcher:
    """Logs notices and calls the fault listeners from its own thread.

    :param logger: where notices and faults are logged.
    """

    def __init__(self, logger: logging.Logger) -> None:
        self._logger = logger
        self._queue: 'queue.Queue[_Event]' = queue.Queue()
        self._listeners: List[FaultListener] = []
        self._lock = threading.Lock()
        self._thread: Optional[threading.Thread] = None

    def add_listener(self, listener: FaultListener) -> None:
        """Call ``listener(error)`` for every fault from now on."""
        with self._lock:
            self._listeners.append(listener)

    def notice(self, level: int, message: str) -> None:
        """Queue a log line (any thread; never blocks)."""
        self._queue.put((level, message))

    def fault(self, error: ServoError) -> None:
        """Queue a new fault for the log and the listeners (any thread; never blocks)."""
        self._queue.put(error)

    def start(self) -> None:
        """Start the thread (no-op if it runs)."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._thread = threading.Thread(target=self._run, name='ppm-servo-events',
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Deliver what is queued, then stop the thread."""
        thread, self._thread = self._thread, None
        if thread is not None:
            self._queue.put(None)
            thread.join(DISPATCH_STOP_S)

    @property
    def running(self) -> bool:
        """Whether the thread runs."""
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        while True:
            try:
                event = self._queue.get(timeout=DISPATCH_POLL_S)
            except queue.Empty:
                continue
            if event is None:
                return
            try:
                self._deliver(event)
            except Exception:   # noqa: B902 - a bad log handler must not end the thread
                self._logger.exception('servo event not delivered')

    def _deliver(self, event: _Event) -> None:
        if isinstance(event, tuple):
            level, message = event
            self._logger.log(level, '%s', message)
            return
        self._logger.error('fault: %s', event)
        with self._lock:
            listeners = list(self._listeners)
        for listener in listeners:
            try:
                listener(event)
            except Exception:   # noqa: B902 - a listener must not stop the others
                self._logger.exception('fault listener %r failed', listener)
