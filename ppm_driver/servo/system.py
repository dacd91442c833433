"""The CANopen master: three CiA 402 drives on one bus, brought up, cycled and supervised.

Threads (all daemon; every shared field is guarded by one lock):

* the python-can Notifier thread (canopen's network) runs the callbacks for TPDOs,
  heartbeats, EMCYs and error frames: they only record and flag faults, never block;
* the cycle thread sends, every ``cycle_time``, SYNC and then RPDO1 (controlword + target
  position) of each configured drive; the drives answer the SYNC with their TPDOs and apply
  the RPDO at the next SYNC (CiA 402 cyclic synchronous position);
* the supervisor thread checks heartbeat and PDO timeouts, watches the receive thread and
  reopens a lost bus, and calls the fault listeners;
* the worker thread configures drives that boot after :meth:`DriveSystem.configure` (late
  boot-up, or a drive that rebooted).

Any fault (drive fault state, EMCY, following error, heartbeat or PDO loss, unexpected reboot
or NMT state, bus error, enable or homing failure) is latched: every drive gets a quick stop
command in the next cycle, :meth:`DriveSystem.send_setpoints` and :meth:`DriveSystem.enable`
refuse, and only :meth:`DriveSystem.reset_fault` clears it.  After a reset the drives stand in
SWITCHED ON; motion needs an explicit :meth:`DriveSystem.enable` and fresh setpoints near the
actual positions.
"""

import functools
import logging
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, List, Optional, Sequence, Tuple

import can
import canopen
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES

from ppm_driver.servo import cia402
from ppm_driver.servo.bus import describe_error_frame, is_severe_error_frame, open_bus
from ppm_driver.servo.cia402 import Command, OperationMode, State, StatusBit
from ppm_driver.servo.config import ServoConfig
from ppm_driver.servo.cycle import PeriodicThread
from ppm_driver.servo.drive import (COB_HEARTBEAT, EXCHANGING, NMT_OPERATIONAL, AxisDrive,
                                    EmcyRecord, Phase)
from ppm_driver.servo.emcy import format_emcy
from ppm_driver.servo.errors import (BusError, DriveError, DriveFaultError, DriveTimeoutError,
                                     LimitError, ServoError)

LOGGER = logging.getLogger(__name__)

FaultListener = Callable[[ServoError], None]

# NMT command specifiers (CiA 301).
NMT_START = 0x01
NMT_RESET_NODE = 0x81
#: Heartbeat state byte the master produces: operational.
MASTER_HEARTBEAT_STATE = 0x05
#: Longest sleep of the supervisor between checks [s].
SUPERVISION_PERIOD_MAX_S = 0.02
#: Pause between attempts to reopen a lost bus [s].
RECONNECT_INTERVAL_S = 1.0
#: A setpoint may move at most max_velocity * elapsed * this factor from the previous one.
SETPOINT_STEP_MARGIN = 2.0
#: Cycles to hold controlword 0 before a fault reset, so that bit 7 rises.
FAULT_RESET_EDGE_CYCLES = 2
#: Cycles the drive needs to see a new homing start before its statusword counts.
HOMING_ACK_CYCLES = 2
#: Receive timeout of the Notifier thread, bounding how long close() waits for it [s].
NOTIFIER_CYCLE_S = 0.1
#: Poll interval of the waits, bounding how late a wait notices its deadline [s].
WAIT_SLICE_S = 0.05
#: States a drive takes on a fault.
FAULT_STATES = (State.FAULT, State.FAULT_REACTION_ACTIVE)


@dataclass(frozen=True)
class AxisStatus:
    """Snapshot of one axis.  Position [m], velocity [m/s]; None before the first TPDO."""

    name: str
    node_id: int
    phase: str                  # bring-up: absent, booting, configuring, ready
    nmt_state: Optional[str]
    state: str                  # CiA 402 state name, e.g. 'OPERATION ENABLED'
    statusword: Optional[int]
    mode: int                   # commanded mode of operation (6 homing, 8 CSP)
    enabled: bool
    homed: bool
    heartbeat_ok: bool
    fault: Optional[str]
    last_emcy: Optional[str]    # latest emergency since the last error reset, decoded
    last_emcy_code: Optional[int]
    position: Optional[float]
    velocity: Optional[float]


@dataclass(frozen=True)
class SystemStatus:
    """Snapshot of the whole system."""

    axes: Tuple[AxisStatus, ...]
    faulted: bool
    faults: Tuple[str, ...]
    bus_ok: bool
    bus_error: Optional[str]
    error_frames: int
    sync_running: bool
    cycles: int
    cycle_overruns: int


@dataclass(frozen=True)
class DriveProbe:
    """What an SDO probe of one drive found (see :meth:`DriveSystem.probe`)."""

    name: str
    node_id: int
    reachable: bool
    error: Optional[str] = None          # why it is not reachable or not a CiA 402 drive
    device_type: Optional[int] = None    # 0x1000
    statusword: Optional[int] = None     # 0x6041
    state: Optional[str] = None          # decoded CiA 402 state
    mode: Optional[int] = None           # 0x6061
    position: Optional[float] = None     # 0x6064 converted [m]
    error_code: Optional[int] = None     # 0x603F


class _BusListener(can.Listener):
    """Feeds error frames and receive-thread failures to the DriveSystem."""

    def __init__(self, system: 'DriveSystem') -> None:
        self._system = system

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self._system._on_error_frame(msg)

    def on_error(self, exc: Exception) -> None:
        self._system._on_receive_failure(exc)
        raise NotImplementedError   # not handled: the receive thread stops; supervisor reopens

    def stop(self) -> None:
        """Nothing to release."""


class DriveSystem:
    """Three CiA 402 drives on one CAN bus, driven in cyclic synchronous position mode.

    :param config: the servo configuration (bus, cycle, timeouts, axes).
    :param bus: an open python-can bus to use (tests: ``virtual``); the system then does not
        shut it down.  None: :meth:`open` opens ``config.interface`` / ``config.channel``.
    """

    def __init__(self, config: ServoConfig, bus: Optional[can.BusABC] = None) -> None:
        self.config = config
        self._given_bus = bus
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._network: Optional[canopen.Network] = None
        self._drives: Tuple[AxisDrive, ...] = ()
        self._listener = _BusListener(self)
        self._fault_listeners: List[FaultListener] = []
        self._events: 'queue.Queue[ServoError]' = queue.Queue()
        # Log lines from the CAN and cycle threads, written by the supervisor: those threads
        # never block on I/O (a slow stderr must not stall the bus or hold the lock).
        self._notices: 'queue.Queue[Tuple[int, str]]' = queue.Queue()
        self._jobs: 'queue.Queue[Optional[AxisDrive]]' = queue.Queue()
        self._faults: List[ServoError] = []
        self._fault_keys: set = set()
        self._bus_ok = False
        self._bus_error: Optional[str] = None
        self._error_frames = 0
        self._send_failing = False
        self._pickup_enabled = False
        self._closing = threading.Event()
        self._cycle = PeriodicThread(config.cycle_time, self._on_cycle, 'ppm-servo-cycle',
                                     config.cycle_thread_priority)
        self._cycle_count = 0
        self._pending_targets: List[Tuple[AxisDrive, int]] = []   # sent, applied at next SYNC
        self._next_heartbeat = 0.0
        self._threads: List[threading.Thread] = []
        self._eds = str(config.eds_path())

    # ------------------------------------------------------------------------------------
    # Life cycle

    def open(self) -> None:
        """Open the bus, create the remote nodes, start the master heartbeat and supervision.

        Raises :class:`BusError` when the bus cannot be opened.
        """
        if self._network is not None:
            return
        if self.config.python_switch_interval > 0:
            # Process-wide: how long a thread may hold the GIL while another (the SYNC
            # thread) waits for it; Python's 5 ms default shows up as SYNC jitter.
            sys.setswitchinterval(self.config.python_switch_interval)
        bus = self._given_bus or open_bus(self.config.interface, self.config.channel,
                                          self.config.bitrate)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
        network.listeners.append(self._listener)
        drives = []
        for axis in self.config.axes:
            node = canopen.RemoteNode(axis.node_id, self._eds)
            network.add_node(node)
            drive = AxisDrive(axis, self.config, node)
            node.nmt.add_heartbeat_callback(functools.partial(self._on_heartbeat, drive))
            node.emcy.add_callback(functools.partial(self._on_emcy, drive))
            node.tpdo[1].add_callback(functools.partial(self._on_tpdo1, drive))
            node.tpdo[2].add_callback(functools.partial(self._on_tpdo2, drive))
            drives.append(drive)
        network.connect()
        self._network = network
        self._drives = tuple(drives)
        self._jobs = queue.Queue()
        self._closing.clear()
        self._bus_ok = True
        for target, name in ((self._supervise, 'ppm-servo-supervisor'),
                             (self._work, 'ppm-servo-worker')):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def close(self) -> None:
        """Stop SYNC, the heartbeat and the threads; close the bus if this object opened it.

        The drives, missing the master's heartbeat, stop by themselves (object 0x1016).
        """
        network = self._network
        if network is None:
            return
        self._closing.set()
        self._cycle.stop()
        self._jobs.put(None)
        for thread in self._threads:
            thread.join(2.0)
        self._threads = []
        if network.notifier is not None:
            network.notifier.stop(1.0)
        if self._given_bus is None and network.bus is not None:
            network.bus.shutdown()
        with self._lock:
            self._network = None
            self._bus_ok = False
            for drive in self._drives:
                drive.phase = Phase.ABSENT

    def __enter__(self) -> 'DriveSystem':
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------
    # Bring-up

    def configure(self) -> None:
        """Reset, configure and start every drive; they end in SWITCHED ON (no torque).

        NMT reset node, wait for the boot-up messages (``timeouts.boot``), SDO configuration
        (heartbeat producer 0x1017, heartbeat consumer of the master 0x1016, mode 8, limits,
        homing parameters, following error window, PDO mappings), NMT start, SYNC, then CiA
        402 transitions 2 and 3.  A drive that has not booted in time raises
        :class:`DriveTimeoutError` after the others are configured; it is configured as soon as
        its boot-up message arrives, without a restart.
        """
        self._require_open()
        with self._lock:
            self._pickup_enabled = False
            for drive in self._drives:
                drive.phase = Phase.BOOTING
                drive.booted = False
                drive.homed = False
                drive.expect_enabled = False
        for drive in self._drives:
            self._send_nmt(drive, NMT_RESET_NODE)
        with self._lock:
            self._changed.wait_for(lambda: all(d.booted for d in self._drives),
                                   self.config.timeouts.boot)
            booted = [d for d in self._drives if d.booted]
            missing = [d for d in self._drives if not d.booted]
            for drive in missing:
                drive.phase = Phase.ABSENT
            self._pickup_enabled = True     # from now on a boot-up message brings a drive up
        self.start_sync()
        errors = self._configure_parallel(booted)
        if missing:
            names = ', '.join(d.label() for d in missing)
            raise DriveTimeoutError(
                f'no boot-up message from {names} within {self.config.timeouts.boot:g} s; '
                f'it is configured when it boots', node_id=missing[0].node_id,
                axis=missing[0].name)
        if errors:
            raise errors[0]

    def wait_configured(self, timeout: float) -> None:
        """Wait until every drive is configured (e.g. after a late boot); DriveTimeoutError."""
        with self._lock:
            if not self._changed.wait_for(
                    lambda: all(d.phase is Phase.READY for d in self._drives), timeout):
                missing = [d for d in self._drives if d.phase is not Phase.READY]
                raise DriveTimeoutError(
                    f'{", ".join(d.label() for d in missing)} not configured within '
                    f'{timeout:g} s', node_id=missing[0].node_id, axis=missing[0].name)

    def enable(self, timeout: Optional[float] = None) -> None:
        """Enable torque on all drives (CiA 402 transitions 2, 3, 4 as needed).

        The target of each drive is set to its actual position first, so nothing moves.
        Raises the latched fault if there is one; a drive that refuses (e.g. safe torque off)
        raises :class:`DriveTimeoutError`, which is latched as a fault (all axes stop).
        """
        timeout = self.config.timeouts.enable if timeout is None else timeout
        self._require_ready('enable')
        self._raise_if_faulted('enable')
        with self._lock:
            if self.config.homing_required:
                unhomed = [d.label() for d in self._drives if not d.homed]
                if unhomed:
                    raise DriveError(f'cannot enable: {", ".join(unhomed)} not homed '
                                     f'(homing_required is set; run home() first)')
            for drive in self._drives:
                if drive.mode is not OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
                    raise DriveError(f'cannot enable: {drive.label()} is in mode '
                                     f'{drive.mode.name}', node_id=drive.node_id,
                                     axis=drive.name)
                self._hold_position(drive)
        try:
            self._walk(self._drives, State.OPERATION_ENABLED, timeout)
        except DriveError as exc:
            self._report_fault(exc, ('enable', exc.node_id))
            raise
        with self._lock:
            for drive in self._drives:
                drive.expect_enabled = True

    def disable(self, timeout: Optional[float] = None) -> None:
        """Disable torque: drives in OPERATION ENABLED go to SWITCHED ON (transition 5)."""
        timeout = self.config.timeouts.state if timeout is None else timeout
        self._require_open()
        with self._lock:
            for drive in self._drives:
                drive.expect_enabled = False
            enabled = [d for d in self._drives
                       if d.phase is Phase.READY and d.state is State.OPERATION_ENABLED]
        self._walk(enabled, State.SWITCHED_ON, timeout)

    def quick_stop(self) -> None:
        """Command a quick stop on every drive (does not wait).

        Drives in OPERATION ENABLED decelerate on their quick stop ramp, then go to SWITCH ON
        DISABLED (quick stop option code 2).  Setpoints are refused afterwards until
        :meth:`enable` is called again.
        """
        with self._lock:
            for drive in self._drives:
                drive.expect_enabled = False
                drive.controlword = Command.QUICK_STOP.controlword

    def home(self, timeout: Optional[float] = None,
             axes: Optional[Iterable[str]] = None) -> None:
        """Home the drives (mode 6) and leave them in SWITCHED ON, back in mode 8.

        :param timeout: homing timeout [s]; default ``timeouts.homing``.
        :param axes: names of the axes to home together; default all.  Moving one slider
            moves the platform: home together unless the cell's integrator says otherwise.
        """
        timeout = self.config.timeouts.homing if timeout is None else timeout
        self._require_ready('home')
        self._raise_if_faulted('home')
        drives = self._select(axes)
        with self._lock:
            if any(d.expect_enabled for d in self._drives):
                raise DriveError('cannot home while enabled: call disable() first')
        self._walk(drives, State.SWITCHED_ON, self.config.timeouts.state)
        for drive in drives:
            self._set_mode(drive, OperationMode.HOMING)
        try:
            self._walk(drives, State.OPERATION_ENABLED, self.config.timeouts.enable)
            with self._lock:
                start_cycle = self._cycle_count
                for drive in drives:
                    drive.homed = False
                    drive.expect_enabled = True
                    drive.controlword = (Command.ENABLE_OPERATION.controlword
                                         | cia402.ControlBit.HOMING_START)
            self._wait_homing(drives, start_cycle, timeout)
        except DriveError as exc:
            self._report_fault(exc, ('homing', exc.node_id))
            raise
        with self._lock:
            for drive in drives:
                drive.expect_enabled = False
                drive.controlword = Command.ENABLE_OPERATION.controlword
        self._walk(drives, State.SWITCHED_ON, self.config.timeouts.state)
        for drive in drives:
            self._set_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION)
        with self._lock:
            for drive in drives:
                drive.homed = True
                self._hold_position(drive)

    def reset_fault(self, timeout: Optional[float] = None) -> None:
        """Clear the latched faults; drives end in SWITCHED ON (fault reset, transition 15).

        Refuses (raising what is still wrong) while the bus is down or a drive is silent or
        not configured.  Motion then needs :meth:`enable`.
        """
        timeout = self.config.timeouts.state if timeout is None else timeout
        self._require_open()
        with self._lock:
            if not self._bus_ok:
                raise BusError(f'cannot reset: bus not usable ({self._bus_error})')
            for drive in self._drives:
                if drive.phase is not Phase.READY:
                    raise DriveFaultError(f'cannot reset: {drive.label()} is not configured '
                                          f'({drive.phase.value})', node_id=drive.node_id,
                                          axis=drive.name)
                if not drive.heartbeat_ok:
                    raise DriveFaultError(f'cannot reset: {drive.label()} is silent (no '
                                          f'heartbeat)', node_id=drive.node_id, axis=drive.name)
            for drive in self._drives:
                drive.expect_enabled = False
                drive.controlword = Command.DISABLE_VOLTAGE.controlword
            faults_before = len(self._faults)
        self.wait_for_cycle(timeout, cycles=FAULT_RESET_EDGE_CYCLES)
        self._walk(self._drives, State.SWITCHED_ON, timeout, allow_fault_reset=True)
        with self._lock:
            if len(self._faults) > faults_before:
                raise self._faults[faults_before]
            self._faults.clear()
            self._fault_keys.clear()
            for drive in self._drives:
                drive.fault = None
                drive.pdo_ok = True
                self._hold_position(drive)

    def start_sync(self) -> None:
        """Start the cycle thread (RPDOs + SYNC every ``cycle_time``)."""
        self._require_open()
        with self._lock:
            for drive in self._drives:
                drive.last_tpdo = None
        self._cycle.start()

    def stop_sync(self) -> None:
        """Stop the cycle thread (the drives then see no SYNC and get no new setpoints)."""
        self._cycle.stop()

    @property
    def sync_running(self) -> bool:
        """Whether the cycle thread (SYNC producer) runs."""
        return self._cycle.running

    @property
    def sync_period(self) -> float:
        """Period of the SYNC producer [s]."""
        return self._cycle.period

    # ------------------------------------------------------------------------------------
    # Cyclic interface (what motion's AxisInterface needs)

    def send_setpoints(self, positions: Sequence[float]) -> None:
        """Set the target positions [m] of the three axes, sent with the next SYNC.

        Raises :class:`LimitError` (nothing changes) for a value outside the software limits
        or a jump larger than the axis can move since the previous setpoint; the latched
        fault (:class:`DriveFaultError` / :class:`BusError`) while faulted; and
        :class:`DriveError` when the axes are not enabled.
        """
        values = self._check_setpoints(positions)
        now = time.monotonic()
        with self._lock:
            self._raise_if_faulted('send setpoints')
            for drive in self._drives:
                if not (drive.expect_enabled and drive.state is State.OPERATION_ENABLED
                        and drive.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION):
                    raise DriveError(f'{drive.label()} is not enabled in cyclic synchronous '
                                     f'position mode (state {drive.state.value}); call '
                                     f'enable()', node_id=drive.node_id, axis=drive.name)
            for drive, value in zip(self._drives, values):
                self._check_step(drive, value, now)
            for drive, value in zip(self._drives, values):
                drive.target_counts = drive.scaling.position_to_counts(value)
                drive.last_setpoint = value
                drive.last_setpoint_time = now

    def actual_positions(self) -> Tuple[float, float, float]:
        """Latest position actual values [m] (TPDO1); DriveError before the first one."""
        with self._lock:
            first, second, third = (_feedback(d, d.position(), 'position')
                                    for d in self._drives)
        return first, second, third

    def actual_velocities(self) -> Tuple[float, float, float]:
        """Latest velocity actual values [m/s] (TPDO2, or differences of TPDO1 positions)."""
        with self._lock:
            first, second, third = (_feedback(d, d.velocity(), 'velocity')
                                    for d in self._drives)
        return first, second, third

    def wait_for_cycle(self, timeout: float, cycles: int = 1) -> int:
        """Wait until ``cycles`` more SYNC cycles were sent; return the cycle count.

        A streamer can lock its setpoints to the SYNC clock with it.  Raises
        :class:`BusError` if the cycles do not come within ``timeout`` [s].
        """
        with self._lock:
            goal = self._cycle_count + cycles
            if not self._changed.wait_for(lambda: self._cycle_count >= goal, timeout):
                raise BusError(f'no SYNC cycle within {timeout:g} s (SYNC running: '
                               f'{self.sync_running})')
            return self._cycle_count

    # ------------------------------------------------------------------------------------
    # Supervision interface

    def add_fault_listener(self, callback: FaultListener) -> None:
        """Call ``callback(error)`` for every new fault (from the supervisor thread).

        ``error`` is a :class:`DriveError` subclass or a :class:`BusError`.  Callbacks must
        return quickly; exceptions they raise are logged.
        """
        with self._lock:
            self._fault_listeners.append(callback)

    def faults(self) -> Tuple[ServoError, ...]:
        """Return the latched faults since the last reset, oldest first."""
        with self._lock:
            return tuple(self._faults)

    @property
    def faulted(self) -> bool:
        """Whether a fault is latched."""
        with self._lock:
            return bool(self._faults)

    def status(self) -> SystemStatus:
        """Return a consistent snapshot of every axis and of the bus."""
        with self._lock:
            axes = tuple(self._axis_status(d) for d in self._drives)
            return SystemStatus(
                axes=axes, faulted=bool(self._faults),
                faults=tuple(str(f) for f in self._faults), bus_ok=self._bus_ok,
                bus_error=self._bus_error, error_frames=self._error_frames,
                sync_running=self.sync_running, cycles=self._cycle_count,
                cycle_overruns=self._cycle.overruns)

    def probe(self) -> Tuple[DriveProbe, ...]:
        """Read device type, statusword, mode, position and error code of each drive by SDO.

        Changes nothing on the bus (no NMT command, no SYNC): safe next to a running driver.
        Needs :meth:`open`; drives in NMT stopped do not answer SDO.
        """
        self._require_open()
        results = []
        for drive in self._drives:
            try:
                device_type = drive.sdo_read(cia402.OD_DEVICE_TYPE)
                statusword = drive.sdo_read(cia402.OD_STATUSWORD)
                results.append(DriveProbe(
                    name=drive.name, node_id=drive.node_id, reachable=True,
                    error=None if device_type & 0xFFFF == cia402.DEVICE_PROFILE_402
                    else f'device type 0x{device_type:08X} is not CiA 402',
                    device_type=device_type, statusword=statusword,
                    state=cia402.state_from_statusword(statusword).value,
                    mode=drive.sdo_read(cia402.OD_MODES_OF_OPERATION_DISPLAY),
                    position=drive.scaling.counts_to_position(
                        drive.sdo_read(cia402.OD_POSITION_ACTUAL_VALUE)),
                    error_code=drive.sdo_read(cia402.OD_ERROR_CODE)))
            except DriveError as exc:
                results.append(DriveProbe(name=drive.name, node_id=drive.node_id,
                                          reachable=False, error=str(exc)))
        return tuple(results)

    # ------------------------------------------------------------------------------------
    # Internals: bring-up

    def _require_open(self) -> canopen.Network:
        if self._network is None:
            raise BusError('the drive system is not open (call open() first)')
        return self._network

    def _require_ready(self, action: str) -> None:
        self._require_open()
        with self._lock:
            for drive in self._drives:
                if drive.phase is not Phase.READY:
                    raise DriveError(f'cannot {action}: {drive.label()} is not configured '
                                     f'({drive.phase.value}); call configure()',
                                     node_id=drive.node_id, axis=drive.name)

    def _raise_if_faulted(self, action: str) -> None:
        with self._lock:
            if not self._faults:
                return
            first = self._faults[0]
            message = f'cannot {action}: faulted ({first}); call reset_fault()'
            if isinstance(first, BusError):
                raise BusError(message)
            if isinstance(first, DriveError):
                raise DriveFaultError(message, node_id=first.node_id, axis=first.axis,
                                      emcy_code=getattr(first, 'emcy_code', None))
            raise DriveFaultError(message)

    def _select(self, axes: Optional[Iterable[str]]) -> List[AxisDrive]:
        if axes is None:
            return list(self._drives)
        names = list(axes)
        drives = [d for d in self._drives if d.name in names]
        unknown = set(names) - {d.name for d in drives}
        if unknown or not drives:
            raise DriveError(f'unknown axes {sorted(unknown)}; axes are '
                             f'{", ".join(self.config.axis_names)}')
        return drives

    def _send_nmt(self, drive: AxisDrive, command: int) -> None:
        try:
            drive.node.nmt.send_command(command)
        except (can.CanError, OSError, RuntimeError) as exc:
            raise BusError(f'cannot send NMT command 0x{command:02X} to {drive.label()}: '
                           f'{exc}') from exc

    def _configure_drive(self, drive: AxisDrive) -> None:
        """SDO configuration, NMT start, first TPDO, transitions to SWITCHED ON."""
        try:
            self._configure_steps(drive)
        except ServoError as exc:
            with self._lock:
                drive.phase = Phase.ABSENT      # picked up again by its next boot-up
                drive.fault = str(exc)
            raise

    def _configure_steps(self, drive: AxisDrive) -> None:
        self._require_open()
        with self._lock:
            drive.phase = Phase.CONFIGURING
            drive.mode = OperationMode.CYCLIC_SYNCHRONOUS_POSITION
            drive.controlword = Command.DISABLE_VOLTAGE.controlword
            drive.position_counts = None
            drive.statusword = None
            drive.state = State.UNKNOWN
            drive.fault = None
        drive.check_device_type()
        drive.write_parameters()
        drive.configure_pdos(self.config.velocity_pdo)
        self._send_nmt(drive, NMT_START)
        deadline = max(self.config.timeouts.state, 3 * self.config.heartbeat_period)
        with self._lock:
            if not self._changed.wait_for(lambda: drive.nmt_state == NMT_OPERATIONAL,
                                          deadline):
                raise DriveTimeoutError(
                    f'{drive.label()}: no heartbeat in NMT OPERATIONAL within {deadline:g} s '
                    f'after NMT start (last state {drive.nmt_state})',
                    node_id=drive.node_id, axis=drive.name)
            drive.last_heartbeat = time.monotonic()
            drive.heartbeat_ok = True
            drive.pdo_ok = True
            drive.last_tpdo = None
            drive.phase = Phase.STARTING
            if not self._changed.wait_for(lambda: drive.position_counts is not None,
                                          self.config.timeouts.state):
                raise DriveTimeoutError(
                    f'{drive.label()}: no TPDO within {self.config.timeouts.state:g} s after '
                    f'NMT start (is SYNC running?)', node_id=drive.node_id, axis=drive.name)
            self._hold_position(drive)
            faulted = drive.state in FAULT_STATES
            if faulted:
                # Configured, but faulted: the first TPDO latched the fault; reset_fault()
                # brings it to SWITCHED ON like the others.
                drive.phase = Phase.READY
                self._changed.notify_all()
        if faulted:
            LOGGER.warning('%s configured but in %s', drive.label(), drive.state.value)
            return
        self._walk([drive], State.SWITCHED_ON, self.config.timeouts.state)
        with self._lock:
            drive.phase = Phase.READY
            self._changed.notify_all()
        LOGGER.info('%s configured, SWITCHED ON', drive.label())

    def _configure_parallel(self, drives: Sequence[AxisDrive]) -> List[ServoError]:
        """Configure drives concurrently (each has its own SDO channel); return the errors."""
        errors: List[ServoError] = []

        def configure(drive: AxisDrive) -> None:
            try:
                self._configure_drive(drive)
            except ServoError as exc:
                errors.append(exc)

        threads = [threading.Thread(target=configure, args=(d,), name=f'ppm-config-{d.name}')
                   for d in drives]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        return errors

    def _bring_up_late(self, drive: AxisDrive) -> None:
        """Worker job: configure a drive whose boot-up arrived after configure()."""
        try:
            self._configure_drive(drive)
        except ServoError as exc:
            LOGGER.error('late bring-up of %s failed: %s', drive.label(), exc)

    def _set_mode(self, drive: AxisDrive, mode: OperationMode) -> None:
        drive.sdo_write(cia402.OD_MODES_OF_OPERATION, 0, int(mode))
        deadline = time.monotonic() + self.config.timeouts.state
        while True:
            shown = drive.sdo_read(cia402.OD_MODES_OF_OPERATION_DISPLAY)
            if shown == int(mode):
                break
            if time.monotonic() > deadline:
                raise DriveTimeoutError(f'{drive.label()}: mode display shows {shown}, not '
                                        f'{int(mode)} ({mode.name})', node_id=drive.node_id,
                                        axis=drive.name)
            time.sleep(self.config.cycle_time)
        with self._lock:
            drive.mode = mode

    def _hold_position(self, drive: AxisDrive) -> None:
        """Make the commanded target the actual position (called with the lock held)."""
        if drive.position_counts is not None:
            drive.target_counts = drive.position_counts
        drive.sent_targets.clear()
        drive.following_error_count = 0
        drive.last_setpoint = drive.position()
        drive.last_setpoint_time = None

    def _walk(self, drives: Sequence[AxisDrive], goal: State, timeout: float,
              allow_fault_reset: bool = False) -> None:
        """Drive each of ``drives`` to ``goal`` through the CiA 402 transition table."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                pending = [d for d in drives if d.state is not goal]
                if not pending:
                    return
                for drive in pending:
                    self._command_next(drive, goal, allow_fault_reset, deadline - timeout / 2)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    drive = pending[0]
                    hint = ''
                    if goal is State.OPERATION_ENABLED and drive.state is State.SWITCHED_ON:
                        hint = ('; transition 4 refused: safe torque off active or enable '
                                'input low?')
                    raise DriveTimeoutError(
                        f'{drive.label()} did not reach {goal.value} within {timeout:g} s '
                        f'(stuck in {drive.state.value}{hint})',
                        node_id=drive.node_id, axis=drive.name)
                self._changed.wait(min(remaining, WAIT_SLICE_S))

    def _command_next(self, drive: AxisDrive, goal: State, allow_fault_reset: bool,
                      patience_end: float) -> None:
        state = drive.state
        if drive.phase not in EXCHANGING:
            raise DriveError(f'{drive.label()} is no longer configured ({drive.phase.value})',
                             node_id=drive.node_id, axis=drive.name)
        if state in FAULT_STATES and not allow_fault_reset:
            emcy = drive.last_emcy
            detail = f'; last {format_emcy(emcy.code, emcy.register)}' if emcy else ''
            raise DriveFaultError(f'{drive.label()} is in {state.value}{detail}; call '
                                  f'reset_fault()', node_id=drive.node_id, axis=drive.name,
                                  emcy_code=emcy.code if emcy else None)
        if state is State.QUICK_STOP_ACTIVE and time.monotonic() < patience_end:
            return   # transition 12 follows by itself once the ramp is done
        try:
            transition = cia402.next_transition(state, goal)
        except KeyError:
            return   # not ready to switch on, fault reaction active, unknown: the drive moves
        if transition is not None:
            drive.controlword = transition.command.controlword

    def _wait_homing(self, drives: Sequence[AxisDrive], start_cycle: int,
                     timeout: float) -> None:
        done_bits = StatusBit.HOMING_ATTAINED | StatusBit.TARGET_REACHED
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                if self._faults:
                    raise self._faults[0]
                acknowledged = self._cycle_count >= start_cycle + HOMING_ACK_CYCLES
                if acknowledged and all((d.statusword or 0) & done_bits == done_bits
                                        for d in drives):
                    return
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    late = [d for d in drives if (d.statusword or 0) & done_bits != done_bits]
                    drive = late[0] if late else drives[0]
                    raise DriveTimeoutError(f'{drive.label()}: homing not attained within '
                                            f'{timeout:g} s', node_id=drive.node_id,
                                            axis=drive.name)
                self._changed.wait(min(remaining, WAIT_SLICE_S))

    # ------------------------------------------------------------------------------------
    # Internals: setpoints and feedback

    def _check_setpoints(self, positions: Sequence[float]) -> List[float]:
        try:
            values = [float(p) for p in positions]
        except (TypeError, ValueError) as exc:
            raise LimitError(f'setpoints must be {len(self.config.axes)} numbers [m]: '
                             f'{exc}') from exc
        if len(values) != len(self.config.axes):
            raise LimitError(f'expected {len(self.config.axes)} setpoints [m], got '
                             f'{len(values)}')
        for axis, value in zip(self.config.axes, values):
            if not math.isfinite(value):
                raise LimitError(f'{axis.name}: setpoint {value!r} is not a finite number')
            if not axis.lower_limit <= value <= axis.upper_limit:
                raise LimitError(f'{axis.name}: setpoint {value:.6f} m outside the software '
                                 f'limits [{axis.lower_limit:.6f}, {axis.upper_limit:.6f}] m')
        return values

    def _check_step(self, drive: AxisDrive, value: float, now: float) -> None:
        axis = drive.axis
        previous = drive.last_setpoint
        if previous is None:
            return
        one_cycle = axis.max_velocity * self.config.cycle_time * SETPOINT_STEP_MARGIN
        if drive.last_setpoint_time is None:
            # First setpoint after enable or reset: it must start near the actual position.
            allowed = max(axis.following_error_limit, one_cycle)
        else:
            elapsed = max(self.config.cycle_time, now - drive.last_setpoint_time)
            allowed = axis.max_velocity * elapsed * SETPOINT_STEP_MARGIN
        allowed += drive.scaling.resolution
        if abs(value - previous) > allowed:
            raise LimitError(
                f'{axis.name}: setpoint {value:.6f} m jumps {abs(value - previous):.6f} m from '
                f'{previous:.6f} m (at most {allowed:.6f} m; max_velocity '
                f'{axis.max_velocity} m/s): stale or discontinuous trajectory refused')

    def _axis_status(self, drive: AxisDrive) -> AxisStatus:
        emcy = drive.last_emcy
        return AxisStatus(
            name=drive.name, node_id=drive.node_id, phase=drive.phase.value,
            nmt_state=drive.nmt_state, state=drive.state.value, statusword=drive.statusword,
            mode=int(drive.mode), enabled=drive.expect_enabled, homed=drive.homed,
            heartbeat_ok=drive.heartbeat_ok, fault=drive.fault,
            last_emcy=format_emcy(emcy.code, emcy.register) if emcy else None,
            last_emcy_code=emcy.code if emcy else None,
            position=drive.position(), velocity=drive.velocity())

    # ------------------------------------------------------------------------------------
    # Internals: faults

    def _report_fault(self, error: ServoError, key: tuple,
                      drive: Optional[AxisDrive] = None) -> None:
        """Latch a fault, quick-stop every axis, queue it for the listeners (lock taken)."""
        with self._lock:
            if key in self._fault_keys:
                return
            self._fault_keys.add(key)
            self._faults.append(error)
            if drive is not None:
                drive.fault = str(error)
            for each in self._drives:
                each.expect_enabled = False
                each.controlword = Command.QUICK_STOP.controlword
                each.last_setpoint_time = None
            self._changed.notify_all()
        self._events.put(error)      # logged and passed to the listeners by the supervisor

    def _drive_fault(self, drive: AxisDrive, message: str, kind: str,
                     emcy_code: Optional[int] = None) -> None:
        error = DriveFaultError(f'{drive.label()}: {message}', node_id=drive.node_id,
                                axis=drive.name, emcy_code=emcy_code)
        self._report_fault(error, (kind, drive.node_id), drive)

    # CAN thread callbacks --------------------------------------------------------------

    def _on_tpdo1(self, drive: AxisDrive, pdo_map: canopen.pdo.PdoMap) -> None:
        statusword = pdo_map[cia402.OD_STATUSWORD].raw
        position = pdo_map[cia402.OD_POSITION_ACTUAL_VALUE].raw
        received = pdo_map.timestamp     # reception time of the frame (time.time() clock)
        now = time.monotonic()
        with self._lock:
            previous_state = drive.state
            if not self.config.velocity_pdo and drive.position_counts is not None \
                    and drive.last_tpdo is not None and now > drive.last_tpdo:
                drive.velocity_counts = round((position - drive.position_counts)
                                              / self.config.cycle_time)
            drive.statusword = statusword
            drive.state = cia402.state_from_statusword(statusword)
            drive.position_counts = position
            drive.last_tpdo = now
            if drive.phase in EXCHANGING:
                self._check_feedback(drive, previous_state, received)
            self._changed.notify_all()

    def _on_tpdo2(self, drive: AxisDrive, pdo_map: canopen.pdo.PdoMap) -> None:
        velocity = pdo_map[cia402.OD_VELOCITY_ACTUAL_VALUE].raw
        with self._lock:
            drive.velocity_counts = velocity

    def _check_feedback(self, drive: AxisDrive, previous_state: State,
                        received: Optional[float]) -> None:
        state, statusword = drive.state, drive.statusword or 0
        if state in FAULT_STATES:
            if previous_state not in FAULT_STATES:
                emcy = drive.last_emcy
                detail = f' ({format_emcy(emcy.code, emcy.register)})' if emcy else ''
                self._drive_fault(drive, f'drive in {state.value}{detail}', 'state',
                                  emcy.code if emcy else None)
            return
        if drive.expect_enabled and state is not State.OPERATION_ENABLED:
            self._drive_fault(drive, f'left OPERATION ENABLED (now {state.value}): safe torque '
                              f'off or drive-internal stop', 'state')
            return
        if state is not State.OPERATION_ENABLED:
            return
        if drive.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
            if statusword & StatusBit.CSP_FOLLOWING_ERROR:
                self._drive_fault(drive, 'following error reported by the drive (statusword '
                                  'bit 13)', 'following')
                return
            # The master's own check, like 0x6065 / 0x6066: against the target of the SYNC
            # this TPDO answers (a lagging receive thread does not make an error), beyond the
            # limit for the following error time.
            position = drive.position_counts or 0
            target = drive.target_at(received)
            if target is not None:
                error = abs(target - position)
            else:
                error = min((abs(t - position) for _, t in drive.sent_targets), default=0)
            window = drive.scaling.magnitude_to_counts(drive.axis.following_error_limit)
            if drive.expect_enabled and error > window:
                drive.following_error_count += 1
                needed = max(1, math.ceil(drive.axis.following_error_timeout
                                          / self.config.cycle_time))
                if drive.following_error_count >= needed:
                    self._drive_fault(
                        drive, f'following error {error * drive.scaling.resolution:.6f} m '
                        f'exceeds {drive.axis.following_error_limit:.6f} m', 'following')
            else:
                drive.following_error_count = 0
        elif drive.mode is OperationMode.HOMING and statusword & StatusBit.HOMING_ERROR:
            self._drive_fault(drive, 'homing error (statusword bit 13)', 'homing')

    def _on_heartbeat(self, drive: AxisDrive, nmt_state: int) -> None:
        now = time.monotonic()
        with self._lock:
            drive.last_heartbeat = now
            drive.heartbeat_ok = True
            if nmt_state == 0:
                drive.nmt_state = NMT_STATES[127]   # boot-up: now pre-operational
                self._on_boot_up(drive)
            else:
                drive.nmt_state = NMT_STATES.get(nmt_state, f'UNKNOWN {nmt_state}')
                if drive.phase in EXCHANGING and drive.nmt_state != NMT_OPERATIONAL:
                    self._drive_fault(drive, f'left NMT OPERATIONAL (now {drive.nmt_state})',
                                      'nmt')
            self._changed.notify_all()

    def _on_boot_up(self, drive: AxisDrive) -> None:
        if drive.phase is Phase.BOOTING:
            drive.booted = True
        elif drive.phase in (Phase.READY, Phase.STARTING, Phase.CONFIGURING):
            self._drive_fault(drive, 'rebooted unexpectedly (boot-up message); it is '
                              'reconfigured to SWITCHED ON', 'reboot')
            drive.phase = Phase.ABSENT
            drive.homed = False
            self._jobs.put(drive)
        elif self._pickup_enabled:
            self._notices.put((logging.INFO, f'{drive.label()} booted late: configuring it'))
            drive.phase = Phase.CONFIGURING
            self._jobs.put(drive)

    def _on_emcy(self, drive: AxisDrive, entry: EmcyError) -> None:
        with self._lock:
            if entry.code & 0xFF00 == 0:
                drive.last_emcy = None   # error reset / no error: no active emergency
                return
            drive.last_emcy = EmcyRecord(entry.code, entry.register, bytes(entry.data),
                                         time.monotonic())
            if drive.phase not in EXCHANGING:
                self._notices.put((logging.WARNING, f'{drive.label()}: '
                                   f'{format_emcy(entry.code, entry.register)} during bring-up'))
                return
            self._drive_fault(drive, f'{format_emcy(entry.code, entry.register)}',
                              f'emcy-{entry.code:04X}', entry.code)

    def _on_error_frame(self, msg: can.Message) -> None:
        description = describe_error_frame(msg)
        with self._lock:
            self._error_frames += 1
            self._bus_error = description
        if is_severe_error_frame(msg):
            self._report_fault(BusError(f'CAN bus error: {description}'), ('bus-frame',))
        else:
            self._notices.put((logging.WARNING, f'CAN error frame: {description}'))

    def _on_receive_failure(self, exc: Exception) -> None:
        with self._lock:
            self._bus_ok = False
            self._bus_error = f'receive failed: {exc}'
        self._report_fault(BusError(f'CAN receive failed: {exc}'), ('bus-receive',))

    # Cycle thread ---------------------------------------------------------------------

    def _on_cycle(self) -> None:
        network = self._network
        if network is None:
            return
        # SYNC first, on the deadline, then the RPDOs the drives apply at the next SYNC
        # (CiA 402 cyclic synchronous position): the SYNC timing does not depend on how long
        # the RPDOs take.  No lock on this path (it would wait for the receive thread): single
        # attribute reads and deque appends are atomic in CPython, and a controlword/target
        # pair from two neighbouring updates is harmless.
        try:
            # Recorded before SYNC leaves, so that a TPDO answering this SYNC (stamped later)
            # always finds its target, even if this thread is preempted right after sending.
            sync_time = time.time()
            for drive, target in self._pending_targets:
                drive.sent_targets.append((sync_time, target))
            self._pending_targets = []
            network.sync.transmit()
            frames = [(d, d.controlword, d.target_counts) for d in self._drives
                      if d.phase in EXCHANGING]
            for drive, controlword, target in frames:
                rpdo = drive.node.rpdo[1]
                values = {cia402.OD_CONTROLWORD: controlword,
                          cia402.OD_TARGET_POSITION: target}
                if drive.rpdo1_packer is not None:
                    layout, indices = drive.rpdo1_packer
                    rpdo.data = bytearray(layout.pack(*(values[i] for i in indices)))
                else:
                    for index, value in values.items():
                        rpdo[index].raw = value
                rpdo.transmit()
                self._pending_targets.append((drive, target))
        except (can.CanError, OSError, RuntimeError) as exc:
            with self._lock:
                self._bus_ok = False
                self._bus_error = f'send failed: {exc}'
                first_failure = not self._send_failing
                self._send_failing = True
            if first_failure:
                self._report_fault(BusError(f'CAN send failed: {exc}'), ('bus-send',))
            return
        with self._lock:
            if self._send_failing:
                self._notices.put((logging.INFO, 'CAN sending works again'))
                self._send_failing = False
                self._bus_ok = network.notifier is not None and network.notifier.exception \
                    is None
            self._cycle_count += 1
            self._changed.notify_all()

    # Master heartbeat -------------------------------------------------------------------

    def _send_master_heartbeat(self, now: float) -> None:
        """Send the master's heartbeat when due (from the supervisor: it means "supervising").

        Sent by the supervisor thread rather than a kernel cyclic task on purpose: a hung
        driver process must stop its heartbeat so that the drives stop themselves (0x1016).
        """
        network = self._network
        if network is None or now < self._next_heartbeat:
            return
        self._next_heartbeat = max(self._next_heartbeat + self.config.master_heartbeat_period,
                                   now)
        try:
            network.send_message(COB_HEARTBEAT + self.config.master_node_id,
                                 [MASTER_HEARTBEAT_STATE])
        except (can.CanError, OSError, RuntimeError) as exc:
            LOGGER.warning('master heartbeat not sent: %s', exc)

    # Supervisor and worker threads -----------------------------------------------------

    def _supervise(self) -> None:
        period = min(SUPERVISION_PERIOD_MAX_S, self.config.heartbeat_period / 5,
                     self.config.master_heartbeat_period / 5)
        next_reconnect = 0.0
        while not self._closing.wait(period):
            now = time.monotonic()
            self._send_master_heartbeat(now)
            self._check_timeouts(now)
            network = self._network
            if network is not None and network.notifier is not None \
                    and network.notifier.exception is not None:
                with self._lock:
                    self._bus_ok = False
                self._report_fault(BusError(f'CAN receive thread stopped: '
                                            f'{network.notifier.exception}'), ('bus-receive',))
                if self._given_bus is None and now >= next_reconnect:
                    next_reconnect = now + RECONNECT_INTERVAL_S
                    self._reconnect(network)
            self._dispatch_events()

    def _check_timeouts(self, now: float) -> None:
        timeout = self.config.heartbeat_timeout
        pdo_timeout = self.config.pdo_timeout
        sync_running = self.sync_running
        with self._lock:
            for drive in self._drives:
                if drive.phase not in EXCHANGING:
                    continue
                if drive.heartbeat_ok and drive.last_heartbeat is not None \
                        and now - drive.last_heartbeat > timeout:
                    drive.heartbeat_ok = False
                    drive.state = State.UNKNOWN     # nothing heard: the state is not known
                    self._drive_fault(drive, f'heartbeat lost (none for {timeout:g} s = '
                                      f'{self.config.heartbeat_loss_periods:g} periods)',
                                      'heartbeat')
                if pdo_timeout > 0 and sync_running and drive.last_tpdo is not None:
                    silent = now - drive.last_tpdo > pdo_timeout
                    if silent and drive.pdo_ok:
                        drive.pdo_ok = False
                        drive.state = State.UNKNOWN
                        self._drive_fault(drive, f'no TPDO for {pdo_timeout:g} s', 'pdo')
                    elif not silent:
                        drive.pdo_ok = True

    def _reconnect(self, network: canopen.Network) -> None:
        LOGGER.warning('reopening CAN bus %s/%s', self.config.interface, self.config.channel)
        try:
            if network.notifier is not None:
                network.notifier.stop(1.0)
            if network.bus is not None:
                network.bus.shutdown()
            network.bus = open_bus(self.config.interface, self.config.channel,
                                   self.config.bitrate)
            network.connect()
        except BusError as exc:
            LOGGER.error('%s', exc)
            network.notifier = None
            return
        with self._lock:
            self._bus_ok = True
            self._bus_error = None
        LOGGER.info('CAN bus reopened')

    def _dispatch_events(self) -> None:
        while True:
            try:
                level, message = self._notices.get_nowait()
            except queue.Empty:
                break
            LOGGER.log(level, '%s', message)
        while True:
            try:
                error = self._events.get_nowait()
            except queue.Empty:
                return
            LOGGER.error('fault: %s', error)
            with self._lock:
                listeners = list(self._fault_listeners)
            for listener in listeners:
                try:
                    listener(error)
                except Exception:   # noqa: B902 - a listener must not stop supervision
                    LOGGER.exception('fault listener %r failed', listener)

    def _work(self) -> None:
        while True:
            drive = self._jobs.get()
            if drive is None or self._closing.is_set():
                return
            self._bring_up_late(drive)


def _feedback(drive: AxisDrive, value: Optional[float], what: str) -> float:
    if value is None:
        raise DriveError(f'no {what} received from {drive.label()} yet',
                         node_id=drive.node_id, axis=drive.name)
    return value
