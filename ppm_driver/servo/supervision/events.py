"""The servo layer's one thread that writes log lines and calls the fault listeners.

:class:`EventDispatcher`: the CAN receive thread, the SYNC cycle and the supervisor (which
sends the master heartbeat) only queue notices and faults, so a slow log handler or listener
never delays a SYNC or a heartbeat.
"""

import logging
import queue
import threading
from typing import Callable, List, Optional, Tuple, Union

from ppm_driver.servo.errors import ServoError

#: A fault listener: called with each new latched fault.
FaultListener = Callable[[ServoError], None]

#: How long the dispatcher waits for an event before checking whether to stop [s].
DISPATCH_POLL_S = 0.1
#: How long stop() waits for the dispatcher to drain its queue [s].
DISPATCH_STOP_S = 2.0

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
