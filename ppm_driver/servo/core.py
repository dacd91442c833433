"""What the parts of a :class:`~ppm_driver.servo.system.DriveSystem` share.

One :class:`SystemCore` holds the configuration, the lock (with a condition notified on every
change), the canopen network and the drives, the node guarding of the drives that have no
consumer heartbeat, the fault latch and the event dispatcher.  The
bring-up (:mod:`.drive.configure`), the state walker (:mod:`.drive.state_walk`), the SYNC
cycle (:mod:`.cycle`) and the supervision (:mod:`.supervision`) each get it; every shared
field is read and written with ``core.lock`` held, except on the cycle path, which reads only
the cycle table (see :mod:`.cycle.backend`).
"""

import logging
import queue
import threading
from typing import Dict, Optional, Tuple

import can
import canopen

from ppm_driver.cia402.profile import Command
from ppm_driver.servo.config import ServoConfig
from ppm_driver.servo.drive.axis import AxisDrive
from ppm_driver.servo.errors import (BusError, DriveFaultError, SecondMasterError,
                                     ServoError)
from ppm_driver.servo.supervision.events import EventDispatcher
from ppm_driver.servo.supervision.guarding import NodeGuard
from ppm_driver.servo.supervision.latch import FaultLatch
from ppm_driver.servo.status import FaultCause

LOGGER = logging.getLogger('ppm_driver.servo')

# NMT command specifiers (CiA 301).
NMT_START = 0x01
NMT_STOP = 0x02
NMT_ENTER_PRE_OPERATIONAL = 0x80
NMT_RESET_NODE = 0x81


class SystemCore:
    """Shared state of one drive system (see the module docstring)."""

    def __init__(self, config: ServoConfig) -> None:
        self.config = config
        self.lock = threading.RLock()
        self.changed = threading.Condition(self.lock)
        self.network: Optional[canopen.Network] = None
        self.drives: Tuple[AxisDrive, ...] = ()
        self.latch = FaultLatch()
        self.events = EventDispatcher(LOGGER)
        self.jobs: 'queue.Queue[Optional[AxisDrive]]' = queue.Queue()   # late bring-ups
        self.closing = threading.Event()
        self.cycle_count = 0
        #: Counts quick_stop() calls; an enable or homing that sees it change stops at once.
        self.stop_generation = 0
        self.bus_ok = False
        self.bus_error: Optional[str] = None
        self.error_frames = 0
        self.pickup_enabled = False      # a boot-up message brings a drive up
        self.master_active = False       # our SYNC and heartbeat are on the bus
        self.foreign_master: Optional[SecondMasterError] = None   # first sign of another
        #: Drives supervised by node guarding instead of heartbeats, by node ID.
        self.guards: Dict[int, NodeGuard] = {}

    # ------------------------------------------------------------------------------------
    # Faults

    def report_fault(self, error: ServoError, key: tuple, cause: FaultCause,
                     drive: Optional[AxisDrive] = None) -> None:
        """Latch a fault and quick-stop every axis; queue it for the log and the listeners."""
        with self.lock:
            node_id = drive.node_id if drive is not None else getattr(error, 'node_id', None)
            if not self.latch.latch(error, key, cause, node_id):
                return
            if drive is not None:
                drive.fault = str(error)
            for each in self.drives:
                each.expect_enabled = False
                each.controlword = Command.QUICK_STOP.controlword
                each.last_setpoint_time = None
            self.changed.notify_all()
        self.events.fault(error)

    def drive_fault(self, drive: AxisDrive, message: str, kind: str, cause: FaultCause,
                    emcy_code: Optional[int] = None) -> None:
        """Latch a fault of one drive (reported once per ``kind`` and drive)."""
        error = DriveFaultError(f'{drive.label()}: {message}', node_id=drive.node_id,
                                axis=drive.name, emcy_code=emcy_code)
        self.report_fault(error, (kind, drive.node_id), cause, drive)

    def internal_error(self, where: str, exc: BaseException) -> None:
        """Latch an unexpected exception of a servo thread as a fault; the thread goes on."""
        self.report_fault(ServoError(f'internal error in the {where}: {exc!r}; the drives '
                                     f'are stopped'), ('internal', where),
                          FaultCause.INTERNAL)

    def notice(self, level: int, message: str) -> None:
        """Queue a log line (from any thread, never blocks)."""
        self.events.notice(level, message)

    # ------------------------------------------------------------------------------------
    # Bus access

    def require_open(self) -> canopen.Network:
        """Return the network; BusError when the system is not open."""
        network = self.network
        if network is None:
            raise BusError('the drive system is not open: open the CAN bus first')
        return network

    def send_nmt(self, drive: AxisDrive, command: int) -> None:
        """Send an NMT command to one drive; BusError if it cannot be sent."""
        try:
            drive.node.nmt.send_command(command)
        except (can.CanError, OSError, RuntimeError) as exc:
            raise BusError(f'cannot send NMT command 0x{command:02X} to {drive.label()}: '
                           f'{exc}') from exc

    def wait_for_cycle(self, timeout: float, cycles: int = 1) -> int:
        """Wait until ``cycles`` more SYNC cycles were sent; return the cycle count."""
        with self.lock:
            goal = self.cycle_count + cycles
            if not self.changed.wait_for(lambda: self.cycle_count >= goal, timeout):
                raise BusError(f'no SYNC cycle within {timeout:g} s')
            return self.cycle_count
