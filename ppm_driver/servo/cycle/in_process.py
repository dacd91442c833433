"""The SYNC cycle in a process of its own, so that nothing in the master's process delays it.

:class:`CycleProcess` (master side) starts ``python -m ppm_driver.servo.cycle.in_process`` when
the bus opens; the child opens its own, send-only connection to the same bus and, while the
master lets it (the table's ``run`` flag), sends SYNC on its deadline and then the RPDO1
frames the master wrote into the shared table (:mod:`.table`, a ``memfd`` both map).
Its interpreter runs nothing else: no ROS executor, planner, logging or lock of the master
can hold its GIL, and its thread alone takes ``cycle_thread_priority`` (SCHED_FIFO).

The master keeps everything else: SDO, NMT, the master heartbeat (a hung master still stops
the drives, 0x1016), the TPDOs and all supervision.  Our own SYNCs reach the master's receive
thread like any frame of another sender: they count the cycles there, and a SYNC beyond the
number the child has sent is another master's.

Lifetime: the child has its own session (a terminal's Ctrl-C for the master does not stop
the SYNC the master's orderly shutdown still needs) and exits when its standard input closes:
when the master closes it, and when the master dies, even by SIGKILL.  A child that dies is
reported by the supervisor (a latched fault) and started again.
"""

import argparse
import logging
import mmap
import os
import signal
import sys
import time
from typing import List, Optional, Sequence

import can

from ppm_driver.canbus import CanBusError, open_bus
from ppm_driver.child_process import ChildStartError, LifelineChild
from ppm_driver.servo.core import SystemCore
from ppm_driver.rt import PeriodicThread, set_switch_interval
from ppm_driver.servo.cycle.step import SyncCycle
from ppm_driver.servo.cycle.table import CycleTable, table_size
from ppm_driver.servo.errors import BusError, ServoError
from ppm_driver.servo.status import FaultCause

LOGGER = logging.getLogger(__name__)

#: What the child prints once its bus is open.
READY_LINE = 'ppm-servo-cycle ready'
#: How long the master waits for the child's ready line [s] (imports, bus opening).
START_TIMEOUT_S = 30.0
#: How long the master waits for the child to exit after closing its stdin [s].
EXIT_TIMEOUT_S = 2.0
#: Pause between restarts of a child that died [s].
RESTART_INTERVAL_S = 1.0
#: Table header flag the child sets when its cycle thread got SCHED_FIFO.
REALTIME_FLAG = 0x1


class CycleProcess:
    """The SYNC cycle as a child process (see the module docstring); master side."""

    #: Our own SYNC frames come back to the master's receive thread.
    echoes_sync = True

    def __init__(self, core: SystemCore) -> None:
        config = core.config
        self.core = core
        self.period = config.cycle_time
        slots = len(config.axes)
        self._fd = os.memfd_create('ppm-servo-cycle', os.MFD_CLOEXEC)
        os.ftruncate(self._fd, table_size(slots))
        self._map = mmap.mmap(self._fd, table_size(slots))
        self.table = CycleTable(self._map, slots)
        self._child: Optional[LifelineChild] = None
        self._ready = False
        self._want_running = False
        self._next_restart = 0.0
        self._errors_seen = 0
        self._syncs_at_failure = 0
        self._send_failing = False

    # ------------------------------------------------------------------------------------
    # Life cycle

    def launch(self) -> None:
        """Start the child (it opens the bus; :meth:`start` waits until it has)."""
        if self._child is not None and self._child.running:
            return
        config = self.core.config
        arguments = ['--table-fd', str(self._fd), '--slots', str(self.table.slots),
                     '--interface', config.interface, '--channel', config.channel,
                     '--bitrate', str(config.bitrate), '--period', repr(config.cycle_time),
                     '--priority', str(config.cycle_thread_priority),
                     '--switch-interval', repr(config.python_switch_interval)]
        try:
            self._child = LifelineChild('ppm_driver.servo.cycle.in_process', arguments,
                                        'the SYNC cycle process', pass_fds=(self._fd,),
                                        exit_timeout=EXIT_TIMEOUT_S)
        except ChildStartError as exc:
            raise BusError(str(exc)) from exc
        self._ready = False

    def start(self) -> None:
        """Let the child send SYNC and the RPDOs; BusError if it does not come up."""
        self.launch()
        self._wait_ready()
        self._want_running = True
        self.table.set_running(True)

    def stop(self) -> None:
        """No more SYNC, no more setpoints (the child stays, silent)."""
        self._want_running = False
        self.table.set_running(False)

    def close(self) -> None:
        """Stop the child and wait for it (killed if it does not exit)."""
        self.stop()
        child, self._child = self._child, None
        if child is not None:
            child.close()

    def _wait_ready(self) -> None:
        if self._ready:
            return
        try:
            self._child.wait_ready(READY_LINE, START_TIMEOUT_S)
        except ChildStartError as exc:
            self.close()
            raise BusError(f'SYNC cycle process for {self.core.config.interface}/'
                           f'{self.core.config.channel} did not start: {exc.reason}') from exc
        self._ready = True

    def _child_error(self) -> str:
        return self._child.last_error() if self._child is not None else ''

    # ------------------------------------------------------------------------------------
    # State

    @property
    def running(self) -> bool:
        """Whether the child runs and sends SYNC."""
        return self._want_running and self._child is not None and self._child.running

    @property
    def overruns(self) -> int:
        """Cycles the child skipped (late by more than a period, or too close to the last)."""
        return self.table.counters()[1]

    @property
    def realtime(self) -> bool:
        """Whether the child's cycle thread runs at SCHED_FIFO."""
        return bool(self.table.flags() & REALTIME_FLAG)

    def supervise(self) -> None:
        """Watch the child (supervisor thread): a dead one is a fault and is started again."""
        core, child = self.core, self._child
        if child is None:
            return
        syncs, _, errors, _ = self.table.counters()
        if errors > self._errors_seen:
            self._errors_seen, self._syncs_at_failure = errors, syncs
            if not self._send_failing:
                self._send_failing = True
                with core.lock:
                    core.bus_ok = False
                    core.bus_error = 'send failed in the SYNC cycle process'
                core.report_fault(BusError('CAN send failed in the SYNC cycle process'),
                                  ('bus-send',), FaultCause.BUS_LOST)
        elif self._send_failing and syncs > self._syncs_at_failure + 1:
            self._send_failing = False
            with core.lock:
                core.bus_ok = core.network is not None
                core.bus_error = None
            core.notice(logging.INFO, 'CAN sending works again')
        code = child.returncode
        if code is None:
            return
        now = time.monotonic()
        core.report_fault(ServoError(f'the SYNC cycle process exited (status {code}: '
                                     f'{self._child_error() or "no message"}); it is started '
                                     f'again'), ('cycle-process',), FaultCause.INTERNAL)
        if now < self._next_restart:
            return
        self._next_restart = now + RESTART_INTERVAL_S
        want = self._want_running
        self.close()
        try:
            self.launch()
            if want:
                self.start()
        except BusError as exc:
            core.notice(logging.ERROR, str(exc))


# ----------------------------------------------------------------------------------------
# The child


def run_child(argv: Optional[Sequence[str]] = None) -> int:
    """Run the cycle until standard input closes; return the exit status."""
    parser = argparse.ArgumentParser(prog='ppm_driver.servo.cycle.in_process')
    parser.add_argument('--table-fd', type=int, required=True)
    parser.add_argument('--slots', type=int, required=True)
    parser.add_argument('--interface', required=True)
    parser.add_argument('--channel', required=True)
    parser.add_argument('--bitrate', type=int, default=0)
    parser.add_argument('--period', type=float, required=True)
    parser.add_argument('--priority', type=int, default=0)
    parser.add_argument('--switch-interval', type=float, default=0.0)
    args = parser.parse_args(argv)
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_IGN)    # the master decides: stdin closes
    set_switch_interval(args.switch_interval)      # an entry point may
    try:
        table = CycleTable(mmap.mmap(args.table_fd, table_size(args.slots)), args.slots,
                           create=False)
    except (OSError, ValueError) as exc:
        print(f'cannot map the cycle table: {exc}', file=sys.stderr, flush=True)
        return 1
    try:
        bus = open_bus(args.interface, args.channel, args.bitrate or None, receive=False)
    except CanBusError as exc:
        print(exc, file=sys.stderr, flush=True)
        return 1

    def send(cob_id: int, data: bytes) -> None:
        bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))

    cycle = SyncCycle(table, send, args.period)
    thread = PeriodicThread(args.period, lambda: cycle.step(thread.overruns),
                            'ppm-servo-cycle', args.priority, on_error=lambda exc: None)
    thread.start()
    deadline = time.monotonic() + 1.0
    while args.priority > 0 and not thread.realtime and time.monotonic() < deadline \
            and thread.cycles == 0:
        time.sleep(0.001)
    table.set_flags(REALTIME_FLAG if thread.realtime else 0)
    print(READY_LINE, flush=True)
    try:
        while sys.stdin.buffer.read(4096):
            pass                       # nothing is sent on stdin: it only closes
    finally:
        thread.stop()
        bus.shutdown()
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the child (``python -m ppm_driver.servo.cycle.in_process``)."""
    return run_child(argv)


if __name__ == '__main__':
    sys.exit(main())
