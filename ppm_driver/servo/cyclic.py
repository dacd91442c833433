"""The SYNC cycle: every ``cycle_time``, SYNC on the deadline, then RPDO1 of each drive.

The drives answer the SYNC with their TPDOs and apply the RPDO at the next SYNC (CiA 402
cyclic synchronous position).  A late cycle never sends two SYNCs closer than half a period
(drives locked to SYNC report a lost synchronisation): the cycle is skipped and counted.
No lock on this path (it would wait for the receive thread): single attribute reads and
rebinding are atomic in CPython, and a controlword/target pair from two neighbouring updates
is harmless.
"""

import logging
import time
from typing import List, Optional, Tuple

import can

from ppm_driver.servo import cia402
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle import PeriodicThread
from ppm_driver.servo.drive import EXCHANGING, AxisDrive
from ppm_driver.servo.errors import BusError
from ppm_driver.servo.status import FaultCause

#: Shortest interval between two SYNCs, in periods.
MIN_SYNC_SPACING_PERIODS = 0.5


class CycleLoop:
    """The SYNC producer and RPDO sender of one drive system."""

    def __init__(self, core: SystemCore) -> None:
        config = core.config
        self.core = core
        self._thread = PeriodicThread(
            config.cycle_time, self._on_cycle, 'ppm-servo-cycle', config.cycle_thread_priority,
            on_error=lambda exc: core.internal_error('SYNC cycle', exc))
        self._min_spacing = MIN_SYNC_SPACING_PERIODS * config.cycle_time
        self._last_sync: Optional[float] = None        # time.monotonic() after the send
        self._pending: List[Tuple[AxisDrive, int]] = []    # sent, applied at the next SYNC
        self._send_failing = False
        self.skipped = 0

    def start(self) -> None:
        """Start the cycle thread (no-op if it runs)."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the cycle thread (no more SYNC, no more setpoints)."""
        self._thread.stop()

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
        return self._thread.overruns + self.skipped

    def _on_cycle(self) -> None:
        core = self.core
        network = core.network
        if network is None:
            return
        if self._last_sync is not None \
                and time.monotonic() - self._last_sync < self._min_spacing:
            self.skipped += 1
            return
        try:
            # Recorded before SYNC leaves, so that a TPDO answering this SYNC (stamped later)
            # always finds its target, even if this thread is preempted right after sending.
            sync_time = time.time()
            for drive, target in self._pending:
                drive.record_target(sync_time, target)
            self._pending = []
            network.sync.transmit()
            self._last_sync = time.monotonic()
            for drive in core.drives:
                if drive.phase in EXCHANGING:
                    self._pending.append((drive, self._send_rpdo1(drive)))
        except (can.CanError, OSError, RuntimeError) as exc:
            with core.lock:
                core.bus_ok = False
                core.bus_error = f'send failed: {exc}'
                first_failure = not self._send_failing
                self._send_failing = True
            if first_failure:
                core.report_fault(BusError(f'CAN send failed: {exc}'), ('bus-send',),
                                  FaultCause.BUS_LOST)
            return
        with core.lock:
            if self._send_failing:
                core.notice(logging.INFO, 'CAN sending works again')
                self._send_failing = False
                core.bus_ok = network.notifier is not None and network.notifier.exception \
                    is None
            core.cycle_count += 1
            core.changed.notify_all()

    @staticmethod
    def _send_rpdo1(drive: AxisDrive) -> int:
        """Send controlword + target position; return the target sent."""
        controlword, target = drive.controlword, drive.target_counts
        rpdo = drive.node.rpdo[1]
        if drive.rpdo1_packer is not None:
            layout, indices = drive.rpdo1_packer
            values = {cia402.OD_CONTROLWORD: controlword, cia402.OD_TARGET_POSITION: target}
            rpdo.data = bytearray(layout.pack(*(values[i] for i in indices)))
        else:
            rpdo[cia402.OD_CONTROLWORD].raw = controlword
            rpdo[cia402.OD_TARGET_POSITION].raw = target
        rpdo.transmit()
        return target
