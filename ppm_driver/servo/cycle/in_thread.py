"""The SYNC cycle: every ``cycle_time``, SYNC on the deadline, then RPDO1 of each drive.

The drives answer the SYNC with their TPDOs and apply the RPDO at the next SYNC (CiA 402
cyclic synchronous position).  A late cycle never sends two SYNCs closer than half a period
(drives locked to SYNC report a lost synchronisation): the cycle is skipped and counted.

The cycle reads the frames from a :class:`~ppm_driver.servo.cycle.table.CycleTable` that the
master writes (:class:`~ppm_driver.servo.drive.axis.AxisDrive` on every change) and records there
the targets each SYNC applies; nothing on its path takes a lock of the master.  It runs

* in a process of its own (:class:`~ppm_driver.servo.cycle.in_process.CycleProcess`, the
  default where the bus can be opened by two processes: ``socketcan``, ``ppm_ipc``): no
  thread of the master's interpreter (ROS executors, planner, logging) can delay it; or
* as a thread of the master (:class:`CycleThread`): for a bus object given to the
  DriveSystem, python-can's in-process ``virtual`` bus, interfaces one process holds
  exclusively, or ``cycle_process: false``.
"""

import logging
from typing import Optional

import can

from ppm_driver.servo.core import SystemCore
from ppm_driver.rt import PeriodicThread
from ppm_driver.servo.cycle.table import CycleTable, SyncCycle, table_size
from ppm_driver.servo.errors import BusError
from ppm_driver.servo.status import FaultCause

#: Interfaces that two processes can open at once (the cycle process needs its own).
SHAREABLE_INTERFACES = ('socketcan', 'ppm_ipc')


def uses_cycle_process(config, bus_given: bool) -> bool:
    """Return whether the SYNC cycle of ``config`` runs in a process of its own."""
    return bool(config.cycle_process) and not bus_given \
        and config.interface in SHAREABLE_INTERFACES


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
