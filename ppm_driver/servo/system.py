"""The CANopen master: three CiA 402 drives on one bus, brought up, cycled and supervised.

:class:`DriveSystem` is the facade; its parts share one
:class:`~ppm_driver.servo.core.SystemCore`:

* :mod:`.bringup` configures each drive (NMT, SDO parameters, PDO mapping, SWITCHED ON), at
  :meth:`DriveSystem.configure` and whenever a drive boots later (worker thread);
* :mod:`.statemachine` walks drives through the CiA 402 transitions and waits on them;
* :mod:`.cyclic` sends SYNC and RPDO1 every ``cycle_time``: a process of its own
  (:mod:`.cycle_process`) where the bus allows, else a thread;
* :mod:`.monitor` runs the CAN callbacks (python-can's receive thread) and the supervisor
  thread (master heartbeat, timeouts, bus reopening, another master on the bus);
* :mod:`.faults` latches faults and logs / calls the listeners from its own thread;
* :mod:`.supervision` and :mod:`.setpoints` are the checks, pure functions.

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
from typing import Iterable, List, Optional, Sequence, Tuple

import can
import canopen

from ppm_driver import cia402
from ppm_driver.servo.drive.configure import BringUp
from ppm_driver.canbus.bus import open_bus
from ppm_driver.cia402.profile import Command, OperationMode, State
from ppm_driver.servo.config import ServoConfig, check_servo_values
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle.in_process import CycleProcess
from ppm_driver.servo.cycle.table import QUEUE_CYCLES
from ppm_driver.servo.cycle.in_thread import CycleThread, uses_cycle_process
from ppm_driver.servo.drive.axis import AxisDrive, Phase
from ppm_driver.servo.errors import (BusError, DriveError, DriveFaultError,
                                     QuickStopInterruptError, ServoError)
from ppm_driver.servo.supervision.latch import FaultListener
from ppm_driver.servo.supervision.supervisor import Monitor
from ppm_driver.servo.setpoints import check_setpoints, check_step
from ppm_driver.servo.drive.state_walk import StateWalker, with_error_code
from ppm_driver.servo.status import AxisStatus, DriveProbe, FaultCause, SystemStatus
from ppm_driver.cia402.profile import FAULT_STATES

#: Cycles to hold controlword 0 before a fault reset, so that bit 7 rises.
FAULT_RESET_EDGE_CYCLES = 2
#: Receive timeout of the Notifier thread, bounding how long close() waits for it [s].
NOTIFIER_CYCLE_S = 0.1
#: How long close() waits for each thread [s].
THREAD_JOIN_S = 2.0

__all__ = ['AxisStatus', 'DriveProbe', 'DriveSystem', 'FaultCause', 'SystemStatus']


class DriveSystem:
    """Three CiA 402 drives on one CAN bus, driven in cyclic synchronous position mode.

    :param config: the servo configuration (bus, cycle, timeouts, axes).
    :param bus: an open python-can bus to use (tests: ``virtual``); the system then does not
        shut it down (nor reopen it when lost), and runs the SYNC cycle as a thread.  None:
        :meth:`open` opens ``config.interface`` / ``config.channel``.

    The SYNC cycle runs in a process of its own for the interfaces two processes can open
    (``socketcan``, ``ppm_ipc``) unless ``cycle_process`` is false (see :mod:`.cyclic`).
    Nothing here changes process-wide settings: ``python_switch_interval`` is for the entry
    points to apply.
    """

    def __init__(self, config: ServoConfig, bus: Optional[can.BusABC] = None) -> None:
        self.config = config
        self._given_bus = bus
        self._core = SystemCore(config)
        self._walker = StateWalker(self._core)
        self._bringup = BringUp(self._core, self._walker)
        self._cycle = CycleProcess(self._core) if uses_cycle_process(config, bus is not None) \
            else CycleThread(self._core)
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
        bus = self._given_bus or open_bus(self.config.interface, self.config.channel,
                                          self.config.bitrate)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
        network.listeners.append(self._monitor.listener)
        drives = []
        for slot, axis in enumerate(self.config.axes):
            node = canopen.RemoteNode(axis.node_id, eds)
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
        core = self._core
        timeout = self.config.timeouts.enable if timeout is None else timeout
        deadline = time.monotonic() + timeout
        self._require_ready('enable')
        self._raise_if_faulted('enable')
        with core.lock:
            since = core.stop_generation
            if self.config.homing_required:
                unhomed = [d.label() for d in core.drives if not d.homed]
                if unhomed:
                    raise DriveError(f'cannot enable: {", ".join(unhomed)} not homed '
                                     f'(homing_required is set: home the axes first)')
            for drive in core.drives:
                if drive.mode is not OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
                    raise DriveError(f'cannot enable: {drive.label()} is in mode '
                                     f'{drive.mode.name}', node_id=drive.node_id,
                                     axis=drive.name)
        try:
            self._walker.enable(core.drives, deadline, since)
        except QuickStopInterruptError:
            raise
        except DriveError as exc:
            self._latch(exc, ('enable', exc.node_id), FaultCause.ENABLE_FAILED)
            raise
        with core.lock:
            self._walker.check_not_stopped(core.drives, since, 'enable')
            for drive in core.drives:
                drive.hold_position()
                drive.expect_enabled = True

    def disable(self, timeout: Optional[float] = None) -> None:
        """Disable torque: drives in OPERATION ENABLED go to SWITCHED ON (transition 5)."""
        core = self._core
        timeout = self.config.timeouts.state if timeout is None else timeout
        core.require_open()
        with core.lock:
            for drive in core.drives:
                drive.expect_enabled = False
            enabled = [d for d in core.drives
                       if d.phase is Phase.READY and d.state is State.OPERATION_ENABLED]
        self._walker.walk(enabled, State.SWITCHED_ON, timeout)

    def quick_stop(self) -> None:
        """Command a quick stop on every drive (does not wait).

        Drives in OPERATION ENABLED decelerate on their quick stop ramp, then go to SWITCH ON
        DISABLED (quick stop option code 2).  Setpoints are refused afterwards until
        :meth:`enable` is called again.
        """
        with self._core.lock:
            self._core.stop_generation += 1
            for drive in self._core.drives:
                drive.expect_enabled = False
                drive.controlword = Command.QUICK_STOP.controlword
            self._core.changed.notify_all()

    def home(self, timeout: Optional[float] = None,
             axes: Optional[Iterable[str]] = None) -> None:
        """Home the drives (mode 6) and leave them in SWITCHED ON, back in mode 8.

        :param timeout: homing timeout [s]; default ``timeouts.homing``.
        :param axes: names of the axes to home together; default all.  Moving one slider
            moves the platform: home together unless the cell's integrator says otherwise.
        """
        core, walker, timeouts = self._core, self._walker, self.config.timeouts
        timeout = timeouts.homing if timeout is None else timeout
        self._require_ready('home')
        self._raise_if_faulted('home')
        drives = self._select(axes)
        with core.lock:
            since = core.stop_generation
            if any(d.expect_enabled for d in core.drives):
                raise DriveError('cannot home while enabled: disable the drives first')
            for drive in drives:
                reason = drive.skipped_objects.get((cia402.OD_HOMING_METHOD, 0))
                if reason is not None:
                    raise DriveError(f'cannot home {drive.label()}: its homing method 0x6098 '
                                     f'could not be set ({reason})', node_id=drive.node_id,
                                     axis=drive.name)
        walker.walk(drives, State.SWITCHED_ON, timeouts.state, since=since)
        try:
            walker.run_homing(drives, timeout, since)
        except QuickStopInterruptError:
            for drive in drives:   # back to mode 8 for the next enable; no fault to latch
                walker.set_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION, timeouts.state)
            raise
        except DriveError as exc:
            self._latch(exc, ('homing', exc.node_id), FaultCause.HOMING_FAILED)
            raise
        walker.leave_homing(drives)

    def reset_fault(self, timeout: Optional[float] = None) -> None:
        """Clear the latched faults; drives end in SWITCHED ON (fault reset, transition 15).

        With nothing latched and no drive in a fault state it leaves the drives alone (an
        enabled, moving cell stays so).  Refuses (raising what is still wrong) while the bus
        is down or a drive is silent or not configured; a drive that stays in FAULT raises
        :class:`DriveFaultError` with its error code 0x603F.  Motion then needs
        :meth:`enable`.
        """
        core = self._core
        timeout = self.config.timeouts.state if timeout is None else timeout
        core.require_open()
        with core.lock:
            if not core.latch and not any(d.state in FAULT_STATES for d in core.drives):
                return                                    # nothing to reset
            if not core.bus_ok:
                raise BusError(f'cannot reset: bus not usable ({core.bus_error})')
            for drive in core.drives:
                if drive.phase is not Phase.READY:
                    raise DriveFaultError(f'cannot reset: {drive.label()} is not configured '
                                          f'({drive.phase.value})', node_id=drive.node_id,
                                          axis=drive.name)
                if not drive.heartbeat_ok:
                    raise DriveFaultError(f'cannot reset: {drive.label()} is silent (no '
                                          f'heartbeat)', node_id=drive.node_id, axis=drive.name)
            for drive in core.drives:
                drive.expect_enabled = False
                drive.controlword = Command.DISABLE_VOLTAGE.controlword
            faults_before = len(core.latch)
        core.wait_for_cycle(timeout, cycles=FAULT_RESET_EDGE_CYCLES)
        try:
            self._walker.walk(core.drives, State.SWITCHED_ON, timeout, allow_fault_reset=True)
        except DriveError as exc:
            drive = next((d for d in core.drives if d.node_id == exc.node_id), None)
            raise with_error_code(drive, exc) from exc
        with core.lock:
            if len(core.latch) > faults_before:
                raise core.latch.errors[faults_before]
            core.latch.clear()
            for drive in core.drives:
                drive.fault = None
                drive.warning = None
                drive.pdo_ok = True
                drive.hold_position()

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
        return self._cycle.table.syncs_sent + 2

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
        core = self._core
        values = check_setpoints(self.config.axes, positions)
        now = time.monotonic()
        with core.lock:
            self._raise_if_faulted('send setpoints')
            for drive in core.drives:
                if not (drive.expect_enabled and drive.state is State.OPERATION_ENABLED
                        and drive.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION):
                    raise DriveError(f'{drive.label()} is not enabled in cyclic synchronous '
                                     f'position mode (state {drive.state.value}); enable the '
                                     f'drives first', node_id=drive.node_id, axis=drive.name)
            queue = sync is not None
            if queue:
                first = self.first_open_sync
                if sync - first >= QUEUE_CYCLES - 1:
                    raise DriveError(f'setpoints for SYNC {sync} are more than {QUEUE_CYCLES} '
                                     f'cycles ahead of the bus (next SYNC {first - 1})')
                sync = max(sync, first)          # late: with the next SYNC that can take it
            period = self.config.cycle_time
            for drive, value in zip(core.drives, values):
                previous = drive.last_setpoint_time
                if queue and drive.last_setpoint_sync is not None and previous is not None:
                    check_step(drive.axis, period, drive.last_setpoint, 0.0, value,
                               (sync - drive.last_setpoint_sync) * period)
                else:
                    check_step(drive.axis, period, drive.last_setpoint, previous, value, now)
            for drive, value in zip(core.drives, values):
                counts = drive.scaling.position_to_counts(value)
                if not (queue and drive.queue_target(sync, counts)):
                    drive.target_counts = counts
                drive.last_setpoint = value
                drive.last_setpoint_time = now
                drive.last_setpoint_sync = sync if queue else None

    def actual_positions(self, sync: Optional[int] = None) -> Tuple[float, float, float]:
        """Latest position actual values [m] (TPDO1); DriveError before the first one.

        :param sync: a SYNC number: the positions the drives reported answering that SYNC
            (or the last one before it that is kept; the latest when none is that old).
        """
        with self._core.lock:
            first, second, third = (
                _feedback(d, d.position() if sync is None else d.position_at(sync),
                          'position') for d in self._core.drives)
        return first, second, third

    def answered_syncs(self) -> Tuple[Optional[int], ...]:
        """Return per drive the SYNC its newest TPDO1 answered (None: none matched yet)."""
        with self._core.lock:
            return tuple(d.positions_by_sync[-1][0] if d.positions_by_sync else None
                         for d in self._core.drives)

    def actual_velocities(self) -> Tuple[float, float, float]:
        """Latest velocity actual values [m/s] (TPDO2, or differences of TPDO1 positions)."""
        with self._core.lock:
            first, second, third = (_feedback(d, d.velocity(), 'velocity')
                                    for d in self._core.drives)
        return first, second, third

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

    # ------------------------------------------------------------------------------------
    # Internals

    def _require_ready(self, action: str) -> None:
        core = self._core
        core.require_open()
        with core.lock:
            for drive in core.drives:
                if drive.phase is not Phase.READY:
                    raise DriveError(f'cannot {action}: {drive.label()} is not configured '
                                     f'({drive.phase.value}); configure the drives first',
                                     node_id=drive.node_id, axis=drive.name)

    def _raise_if_faulted(self, action: str) -> None:
        with self._core.lock:
            if self._core.latch:
                raise self._core.latch.refusal(action)

    def _latch(self, exc: DriveError, key: tuple, cause: FaultCause) -> None:
        drive = next((d for d in self._core.drives if d.node_id == exc.node_id), None)
        self._core.report_fault(exc, key, cause, drive)

    def _select(self, axes: Optional[Iterable[str]]) -> List[AxisDrive]:
        drives = self._core.drives
        if axes is None:
            return list(drives)
        names = list(axes)
        selected = [d for d in drives if d.name in names]
        unknown = set(names) - {d.name for d in selected}
        if unknown or not selected:
            raise DriveError(f'unknown axes {sorted(unknown)}; axes are '
                             f'{", ".join(self.config.axis_names)}')
        return selected


def _feedback(drive: AxisDrive, value: Optional[float], what: str) -> float:
    if value is None:
        raise DriveError(f'no {what} received from {drive.label()} yet',
                         node_id=drive.node_id, axis=drive.name)
    return value
