"""The CANopen master: three CiA 402 drives on one bus, brought up, cycled and supervised.

:class:`DriveSystem` is the facade; its parts share one
:class:`~ppm_driver.servo.core.SystemCore`:

* :mod:`.drive` is one drive: its state and SDO access, the bring-up writes (NMT, SDO
  parameters, PDO mapping, at :meth:`DriveSystem.configure` and when a drive boots later),
  and the walks through the CiA 402 transitions;
* :mod:`.power_stage` enables, disables, quick-stops, homes and resets faults;
* :mod:`.cyclic_interface` checks the setpoints, queues them for their SYNC and reads the
  TPDO feedback;
* :mod:`.cycle` sends SYNC and RPDO1 every ``cycle_time``: a process of its own where the bus
  allows, else a thread;
* :mod:`.supervision` runs the CAN callbacks (python-can's receive thread), the supervisor
  thread (master heartbeat, timeouts, bus reopening), the watch for another master, the fault
  latch and the thread that logs and calls the listeners;
* :mod:`.setpoints` and :mod:`.supervision.checks` are the checks, pure functions.

Any fault (drive fault state, a listed EMCY, following error, heartbeat or PDO loss,
unexpected reboot or NMT state, bus-off or lost bus, another master, enable or homing failure,
an internal error) is latched: every drive gets a quick stop command in the next cycle,
:meth:`DriveSystem.send_setpoints`, :meth:`DriveSystem.enable` and :meth:`DriveSystem.home`
refuse, and only :meth:`DriveSystem.reset_fault` clears it.  After a reset the drives stand in
SWITCHED ON; motion needs an explicit :meth:`DriveSystem.enable` and fresh setpoints near the
actual positions.
"""

import queue
import threading
import time
from typing import Iterable, Optional, Sequence, Tuple

import can
import canopen

from ppm_driver.servo.drive.configure import BringUp
from ppm_driver.canbus import CanBusError, open_bus
from ppm_driver.servo.config import ServoConfig, check_servo_values
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle.backend import CycleBackend, uses_cycle_process
from ppm_driver.servo.cyclic_interface import CyclicInterface
from ppm_driver.servo.cycle.in_process import CycleProcess
from ppm_driver.servo.cycle.in_thread import CycleThread
from ppm_driver.servo.drive.axis import AxisDrive, Phase
from ppm_driver.servo.drive.state_walk import StateWalker
from ppm_driver.servo.drive.eds_check import load_drive_dictionary
from ppm_driver.servo.errors import BusError, ServoError
from ppm_driver.servo.power_stage import PowerStage
from ppm_driver.servo.status import DriveProbe, SystemStatus
from ppm_driver.servo.supervision.events import FaultListener
from ppm_driver.servo.supervision.supervisor import Monitor

#: Receive timeout of the Notifier thread, bounding how long close() waits for it [s].
NOTIFIER_CYCLE_S = 0.1
#: How long close() waits for each thread [s].
THREAD_JOIN_S = 2.0

__all__ = ['DriveSystem']


class DriveSystem:
    """Three CiA 402 drives on one CAN bus, driven in cyclic synchronous position mode.

    :param config: the servo configuration (bus, cycle, timeouts, axes).
    :param bus: an open python-can bus to use (tests: ``virtual``); the system then does not
        shut it down (nor reopen it when lost), and runs the SYNC cycle as a thread.  None:
        :meth:`open` opens ``config.interface`` / ``config.channel``.

    The SYNC cycle runs in a process of its own for the interfaces two processes can open
    (``socketcan``, ``ppm_ipc``) unless ``cycle_process`` is false (see
    :mod:`.cycle.backend`).
    Nothing here changes process-wide settings: ``python_switch_interval`` is for the entry
    points to apply.
    """

    def __init__(self, config: ServoConfig, bus: Optional[can.BusABC] = None) -> None:
        self.config = config
        self._given_bus = bus
        self._core = SystemCore(config)
        self._walker = StateWalker(self._core)
        self._bringup = BringUp(self._core, self._walker)
        self._power = PowerStage(self._core, self._walker)
        self._cycle: CycleBackend = CycleProcess(self._core) \
            if uses_cycle_process(config, bus is not None) else CycleThread(self._core)
        self._cyclic = CyclicInterface(self._core, self._cycle.table)
        self._monitor = Monitor(self._core, self._cycle, reconnect=bus is None)
        self._supervisor: Optional[threading.Thread] = None
        self._opened_at = 0.0

    # ------------------------------------------------------------------------------------
    # Life cycle

    def open(self) -> None:
        """Open the bus, create the remote nodes, start supervision (no frame is sent yet).

        Raises :class:`BusError` when the bus cannot be opened.
        """
        core = self._core
        if core.network is not None:
            return
        eds = str(self.config.eds_path())
        dictionaries = [load_drive_dictionary(self.config.eds_path(), axis.node_id)
                        for axis in self.config.axes]       # ServoConfigError naming the line
        try:
            bus = self._given_bus or open_bus(self.config.interface, self.config.channel,
                                              self.config.bitrate)
        except CanBusError as exc:
            raise BusError(str(exc)) from exc
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
        network.listeners.append(self._monitor.listener)
        drives = []
        for slot, axis in enumerate(self.config.axes):
            node = canopen.RemoteNode(axis.node_id, dictionaries[slot])
            network.add_node(node)
            drive = AxisDrive(axis, self.config, node, eds)
            drive.attach_cycle(self._cycle.table, slot)
            self._monitor.attach(drive)
            drives.append(drive)
        self._monitor.forget_foreign_master()
        network.connect()
        with core.lock:
            core.network = network
            core.drives = tuple(drives)
            core.jobs = queue.Queue()
            core.closing.clear()
            core.bus_ok = True
            core.master_active = False
        self._opened_at = time.monotonic()
        try:
            self._cycle.launch()       # the cycle process opens its own bus meanwhile
        except BusError:
            self.close()
            raise
        core.events.start()
        self._bringup.start_worker()
        self._supervisor = threading.Thread(target=self._monitor.supervise,
                                            name='ppm-servo-supervisor', daemon=True)
        self._supervisor.start()

    def close(self) -> None:
        """Stop SYNC, the heartbeat and the threads; close the bus if this object opened it.

        The drives, missing the master's heartbeat, stop by themselves (object 0x1016).
        """
        core = self._core
        network = core.network
        if network is None:
            return
        core.closing.set()
        self._cycle.close()
        self._bringup.stop_worker(THREAD_JOIN_S)
        if self._supervisor is not None:
            self._supervisor.join(THREAD_JOIN_S)
            self._supervisor = None
        if network.notifier is not None:
            network.notifier.stop(1.0)
        if self._given_bus is None and network.bus is not None:
            network.bus.shutdown()
        with core.lock:
            core.network = None
            core.bus_ok = False
            core.master_active = False
            for drive in core.drives:
                drive.phase = Phase.ABSENT
        core.events.stop()

    def __enter__(self) -> 'DriveSystem':
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------
    # Bring-up

    def configure(self) -> None:
        """Reset, configure and start every drive; they end in SWITCHED ON (no torque).

        First it listens ``timeouts.master_listen`` for another master (a SYNC, or a heartbeat
        of our master node ID) and refuses with :class:`SecondMasterError` if it hears one;
        then the master heartbeat starts, NMT reset node, the boot-up messages
        (``timeouts.boot``), SYNC, and the configuration of each drive (see
        :mod:`ppm_driver.servo.drive.configure`).  A drive that has not booted in time raises
        :class:`DriveTimeoutError` after the others are configured; it is configured as soon
        as its boot-up message arrives, without a restart.  Any other failure raises the
        :class:`ServoError` of the first drive that failed.
        """
        check_servo_values(self.config)
        self._core.require_open()
        self._monitor.refuse_second_master(self._opened_at + self.config.timeouts.master_listen)
        self._bringup.reset_and_configure(self.start_sync)

    def wait_configured(self, timeout: float) -> None:
        """Wait until every drive is configured (e.g. after a late boot); DriveTimeoutError."""
        self._bringup.wait_configured(timeout)

    # ------------------------------------------------------------------------------------
    # Power stage

    def enable(self, timeout: Optional[float] = None) -> None:
        """Enable torque on all drives (CiA 402 transitions 2, 3, 4 as needed).

        The mode display 0x6061 must show 8 and the statusword must show remote control (bit
        9); the target of each drive is set to its actual position first, so nothing moves.
        Enabled means OPERATION ENABLED with statusword bit 12 set (the drive follows the
        target).  Raises the latched fault if there is one; a drive that refuses (e.g. safe
        torque off) raises :class:`DriveError` naming the cause, which is latched as a fault
        (all axes stop).
        """
        self._power.enable(timeout)

    def disable(self, timeout: Optional[float] = None) -> None:
        """Disable torque: drives in OPERATION ENABLED go to SWITCHED ON (transition 5)."""
        self._power.disable(timeout)

    def quick_stop(self) -> None:
        """Command a quick stop on every drive (does not wait).

        Drives in OPERATION ENABLED decelerate on their quick stop ramp, then go to SWITCH ON
        DISABLED (quick stop option code 2).  Setpoints are refused afterwards until
        :meth:`enable` is called again.
        """
        self._power.quick_stop()

    def home(self, timeout: Optional[float] = None,
             axes: Optional[Iterable[str]] = None) -> None:
        """Home the drives (mode 6) and leave them in SWITCHED ON, back in mode 8.

        :param timeout: homing timeout [s]; default ``timeouts.homing``.
        :param axes: names of the axes to home together; default all.  Moving one slider
            moves the platform: home together unless the cell's integrator says otherwise.
        """
        self._power.home(timeout, axes)

    def reset_fault(self, timeout: Optional[float] = None) -> None:
        """Clear the latched faults; drives end in SWITCHED ON (fault reset, transition 15).

        With nothing latched and no drive in a fault state it leaves the drives alone (an
        enabled, moving cell stays so).  Refuses (raising what is still wrong) while the bus
        is down or a drive is silent or not configured; a drive that stays in FAULT raises
        :class:`DriveFaultError` with its error code 0x603F.  Motion then needs
        :meth:`enable`.
        """
        self._power.reset_fault(timeout)

    # ------------------------------------------------------------------------------------
    # SYNC

    def start_sync(self) -> None:
        """Start the cycle (SYNC + RPDOs every ``cycle_time``); BusError if it cannot."""
        core = self._core
        core.require_open()
        with core.lock:
            for drive in core.drives:
                drive.last_tpdo = None
        self._cycle.start()

    def stop_sync(self) -> None:
        """Stop the cycle (the drives then see no SYNC and get no new setpoints)."""
        self._cycle.stop()

    @property
    def first_open_sync(self) -> int:
        """Return the number of the first SYNC whose RPDOs are not taken yet.

        Setpoints queued for it or a later SYNC reach the drives (see :meth:`send_setpoints`).
        """
        return self._cyclic.first_open_sync

    @property
    def sync_running(self) -> bool:
        """Whether the cycle (SYNC producer) runs."""
        return self._cycle.running

    @property
    def sync_period(self) -> float:
        """Period of the SYNC producer [s]."""
        return self._cycle.period

    # ------------------------------------------------------------------------------------
    # Cyclic interface (what motion's AxisInterface needs)

    def send_setpoints(self, positions: Sequence[float], sync: Optional[int] = None) -> None:
        """Set the target positions [m] of the three axes.

        :param sync: None: sent with the next SYNC.  A SYNC number (see
            :meth:`wait_for_cycle`): the targets the drives apply at that SYNC, queued ahead
            (up to :data:`~ppm_driver.servo.cycle.table.QUEUE_CYCLES` cycles), so that the
            cycle sends them on time however late this process runs; a SYNC whose frames are
            already taken gets them with the next SYNC.  Queued setpoints end with any
            immediate target (enable, fault reset, ``sync=None``).

        Raises :class:`LimitError` (nothing changes) for a value outside the software limits
        or a jump larger than the axis can move since the previous setpoint (in SYNC cycles
        when queued); the latched fault (:class:`DriveFaultError` / :class:`BusError`) while
        faulted; and :class:`DriveError` when the axes are not enabled.
        """
        self._cyclic.send_setpoints(positions, sync)

    def actual_positions(self, sync: Optional[int] = None) -> Tuple[float, float, float]:
        """Latest position actual values [m] (TPDO1); DriveError before the first one.

        :param sync: a SYNC number: the positions the drives reported answering that SYNC
            (or the last one before it that is kept; the latest when none is that old).
        """
        return self._cyclic.actual_positions(sync)

    def answered_syncs(self) -> Tuple[Optional[int], ...]:
        """Return per drive the SYNC its newest TPDO1 answered (None: none matched yet)."""
        return self._cyclic.answered_syncs()

    def actual_velocities(self) -> Tuple[float, float, float]:
        """Latest velocity actual values [m/s] (TPDO2, or differences of TPDO1 positions)."""
        return self._cyclic.actual_velocities()

    def wait_for_cycle(self, timeout: float, cycles: int = 1) -> int:
        """Wait until ``cycles`` more SYNC cycles were sent; return the cycle count.

        A streamer can lock its setpoints to the SYNC clock with it.  Raises
        :class:`BusError` if the cycles do not come within ``timeout`` [s].
        """
        try:
            return self._core.wait_for_cycle(timeout, cycles)
        except BusError as exc:
            raise BusError(f'{exc} (SYNC running: {self.sync_running})') from None

    # ------------------------------------------------------------------------------------
    # Supervision interface

    def add_fault_listener(self, callback: FaultListener) -> None:
        """Call ``callback(error)`` for every new fault (from the servo event thread).

        ``error`` is a :class:`DriveError` subclass or a :class:`BusError`.  The callback
        runs on a thread of its own, so a slow one delays no SYNC and no heartbeat; an
        exception it raises is logged.
        """
        self._core.events.add_listener(callback)

    def faults(self) -> Tuple[ServoError, ...]:
        """Return the latched faults since the last reset, oldest first."""
        with self._core.lock:
            return self._core.latch.errors

    @property
    def faulted(self) -> bool:
        """Whether a fault is latched."""
        with self._core.lock:
            return bool(self._core.latch)

    def status(self) -> SystemStatus:
        """Return a consistent snapshot of every axis and of the bus."""
        core = self._core
        with core.lock:
            latch = core.latch
            return SystemStatus(
                axes=tuple(d.status(latch.cause_for(d.node_id)) for d in core.drives),
                faulted=bool(latch),
                faults=tuple(str(f) for f in latch.errors), bus_ok=core.bus_ok,
                bus_error=core.bus_error, error_frames=core.error_frames,
                sync_running=self.sync_running, cycles=core.cycle_count,
                cycle_overruns=self._cycle.overruns,
                fault_causes=tuple(f.cause for f in latch.faults),
                cycle_process=self._cycle.echoes_sync, cycle_realtime=self._cycle.realtime)

    def probe(self) -> Tuple[DriveProbe, ...]:
        """Read device type, statusword, mode, position and error code of each drive by SDO.

        Changes nothing on the bus (no NMT command, no SYNC, no heartbeat): safe next to a
        running driver.  Needs :meth:`open`; drives in NMT stopped do not answer SDO.
        """
        self._core.require_open()
        return tuple(drive.probe() for drive in self._core.drives)
