"""The SYNC cycle as a thread of the master's process (:class:`CycleThread`).

Used where a second process cannot open the bus (see
:func:`~ppm_driver.servo.cycle.backend.uses_cycle_process`); each period the thread runs one
:class:`~ppm_driver.servo.cycle.step.SyncCycle` step and sends through the master's canopen
network.  A send failure latches a bus fault once; the first SYNC sent after it clears the bus
state again.
"""

import logging
from typing import Optional

import can

from ppm_driver.servo.core import SystemCore
from ppm_driver.rt import PeriodicThread
from ppm_driver.servo.cycle.step import SyncCycle
from ppm_driver.servo.cycle.table import CycleTable, table_size
from ppm_driver.servo.errors import BusError
from ppm_driver.servo.status import FaultCause


class CycleThread:
    """The SYNC producer and RPDO sender as a thread of the master's process."""

    #: Our own SYNC frames come back to the master's receive thread (not on this bus).
    echoes_sync = False

    def __init__(self, core: SystemCore) -> None:
        config = core.config
        self.core = core
        self.table = CycleTable(bytearray(table_size(len(config.axes))), len(config.axes))
        self._cycle: Optional[SyncCycle] = None
        self._thread = PeriodicThread(
            config.cycle_time, self._on_cycle, 'ppm-servo-cycle', config.cycle_thread_priority,
            on_error=lambda exc: core.internal_error('SYNC cycle', exc))
        self._send_failing = False

    def launch(self) -> None:
        """Nothing to prepare in the master's process."""

    def start(self) -> None:
        """Start the cycle thread (no-op if it runs)."""
        self._cycle = SyncCycle(self.table, lambda cob_id, data: self._send(cob_id, data),
                                self.period)
        self.table.set_running(True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the cycle thread (no more SYNC, no more setpoints)."""
        self.table.set_running(False)
        self._thread.stop()

    def close(self) -> None:
        """Stop (the thread has nothing else to release)."""
        self.stop()

    @property
    def running(self) -> bool:
        """Whether the cycle thread runs."""
        return self._thread.running

    @property
    def period(self) -> float:
        """SYNC period [s]."""
        return self._thread.period

    @property
    def overruns(self) -> int:
        """Cycles skipped: the thread was more than a period late, or too close to the last."""
        return self.table.counters()[1]

    @property
    def realtime(self) -> bool:
        """Whether the cycle runs at SCHED_FIFO."""
        return self._thread.realtime

    def supervise(self) -> None:
        """Nothing to watch: the thread reports its own failures."""

    def _send(self, cob_id: int, data: bytes) -> None:
        network = self.core.network
        if network is None:
            raise BusError('bus closed')
        network.send_message(cob_id, data)

    def _on_cycle(self) -> None:
        core, cycle = self.core, self._cycle
        if core.network is None or cycle is None:
            return
        try:
            sent = cycle.step(self._thread.overruns)
        except (can.CanError, OSError, RuntimeError, BusError) as exc:
            with core.lock:
                core.bus_ok = False
                core.bus_error = f'send failed: {exc}'
                first_failure = not self._send_failing
                self._send_failing = True
            if first_failure:
                core.report_fault(BusError(f'CAN send failed: {exc}'), ('bus-send',),
                                  FaultCause.BUS_LOST)
            return
        if not sent:
            return
        with core.lock:
            if self._send_failing:
                core.notice(logging.INFO, 'CAN sending works again')
                self._send_failing = False
                network = core.network
                core.bus_ok = network is not None and network.notifier is not None \
                    and network.notifier.exception is None
            core.cycle_count = cycle.syncs
            core.changed.notify_all()
