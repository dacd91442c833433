"""Real-time settings of a process and its threads, and a thread on absolute deadlines.

* :func:`use_realtime_priority`: SCHED_FIFO for the calling thread;
* :func:`set_switch_interval`: how long a Python thread may hold the interpreter lock while
  another waits (process-wide, so the entry points call it, never a library);
* :class:`PeriodicThread`: a callback every period, on deadlines ``start + k * period``.
"""

import logging
import os
import sys
import threading
import time
from typing import Callable, Optional

LOGGER = logging.getLogger(__name__)

#: How long stop() waits for the thread to finish [s].
STOP_TIMEOUT_S = 2.0


def use_realtime_priority(priority: int, name: str) -> bool:
    """Run the calling thread at SCHED_FIFO ``priority`` (1..99); return whether it does.

    0 (or less) leaves the thread as it is.  Without CAP_SYS_NICE (or on a system without
    SCHED_FIFO) a warning naming the thread is logged and it runs with the normal scheduler.
    """
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        LOGGER.warning('%s: cannot use SCHED_FIFO priority %d (%s); running with the normal '
                       'scheduler', name, priority, exc)
        return False
    return True


def set_switch_interval(seconds: float) -> bool:
    """Set Python's thread switch interval to ``seconds`` [s]; return whether it was set.

    0 (or less) leaves the interpreter's interval (5 ms by default) as it is.  A short one
    (e.g. 0.0005) keeps the CAN receive, SYNC and streaming threads from waiting
    milliseconds for the interpreter lock while another thread computes.
    """
    if not seconds > 0:
        return False
    sys.setswitchinterval(seconds)
    return True


class PeriodicThread:
    """Call ``callback()`` every ``period`` seconds, on deadlines ``start + k * period``.

    A callback that overruns by more than one period makes the thread skip the missed
    deadlines (counted in :attr:`overruns`) instead of bursting to catch up.

    :param period: period [s].
    :param callback: called from the thread; an exception it raises is counted and given to
        ``on_error`` (logged when there is none); the thread goes on.
    :param name: thread name.
    :param priority: 0 for the normal scheduler, 1..99 for SCHED_FIFO at that priority
        (needs CAP_SYS_NICE; without it a warning is logged and the thread runs normally).
    :param on_error: ``on_error(exc)`` reports a failed callback without blocking (e.g. it
        queues a fault); it runs on this thread, so it must not do I/O itself.
    """

    def __init__(self, period: float, callback: Callable[[], None], name: str,
                 priority: int = 0,
                 on_error: Optional[Callable[[Exception], None]] = None) -> None:
        if not period > 0:
            raise ValueError(f'period must be positive, got {period!r}')
        self.period = period
        self._callback = callback
        self._name = name
        self._priority = priority
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.cycles = 0
        self.overruns = 0
        self.errors = 0
        self.realtime = False

    @property
    def running(self) -> bool:
        """Whether the thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the thread (no-op if it runs)."""
        if self.running:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and wait for it (up to STOP_TIMEOUT_S)."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(STOP_TIMEOUT_S)

    def _run(self) -> None:
        self.realtime = use_realtime_priority(self._priority, self._name)
        deadline = time.perf_counter()
        while not self._stop.is_set():
            deadline += self.period
            delay = deadline - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif -delay > self.period:
                skipped = int(-delay // self.period)
                self.overruns += skipped
                deadline += skipped * self.period
            if self._stop.is_set():
                break
            try:
                self._callback()
            except Exception as exc:   # noqa: B902 - a cycle must never kill the thread
                self.errors += 1
                self._report(exc)
            self.cycles += 1

    def _report(self, exc: Exception) -> None:
        if self._on_error is None:
            LOGGER.error('%s: cycle callback failed: %r', self._name, exc)
            return
        try:
            self._on_error(exc)
        except Exception:   # noqa: B902 - nor may its error report
            self.errors += 1
