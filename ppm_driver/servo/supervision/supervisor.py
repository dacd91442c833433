"""Supervision: the CAN callbacks, the supervisor thread, and another master on the bus.

The callbacks run on python-can's receive thread (canopen's network): they record and latch,
never block and never log (log lines go through the core's event dispatcher).  An exception
inside one is latched as an internal fault instead of ending the thread.

The supervisor thread sends the master heartbeat (from here on purpose: a hung driver stops
its heartbeat, so the drives stop themselves, 0x1016), checks heartbeat and PDO timeouts,
and reopens a bus whose receive thread died.  It never waits for a listener.

Another CANopen master on the bus gives itself away by a SYNC (COB-ID 0x080) or a heartbeat
from our master node ID.  python-can never hands us our own frames; the SYNCs of our cycle
process do reach us (another sender), so with it a SYNC is another master's when more of them
arrived than the cycle process has sent (it counts each before sending it); without it any
SYNC is.  Before :meth:`DriveSystem.configure` starts our SYNC and heartbeat it refuses to
start; while we run it is a latched fault.
"""

import functools
import logging
import threading
import time
from typing import Callable, Optional

import can
import canopen
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES

from ppm_driver import cia402
from ppm_driver.canbus.bus import describe_error_frame, is_severe_error_frame, open_bus
from ppm_driver.servo.core import SystemCore
from ppm_driver.rt import use_realtime_priority
from ppm_driver.servo.drive.axis import (COB_HEARTBEAT, COB_SYNC, EXCHANGING, NMT_OPERATIONAL,
                                         NMT_PRE_OPERATIONAL, AxisDrive, EmcyRecord, Phase)
from ppm_driver.cia402.emcy import format_emcy
from ppm_driver.servo.errors import BusError, SecondMasterError
from ppm_driver.servo.cycle.own_syncs import OwnSyncs
from ppm_driver.servo.status import FaultCause
from ppm_driver.cia402.profile import FAULT_STATES
from ppm_driver.servo.supervision.checks import (FEEDBACK_LAG_CYCLES, EmcyClass,
                                                 FeedbackSample, check_feedback, classify_emcy,
                                                 silent_too_long)

#: Heartbeat state byte the master produces: operational.
MASTER_HEARTBEAT_STATE = 0x05
#: Longest sleep of the supervisor between checks [s].
SUPERVISION_PERIOD_MAX_S = 0.02
#: Pause between attempts to reopen a lost bus [s].
RECONNECT_INTERVAL_S = 1.0
#: Longest lag [s] of this process's receive thread behind the bus that the silence checks
#: allow for (see Monitor.note_frame); beyond it, silence counts from now minus this.
MAX_RECEIVE_LAG_S = 0.5


def guarded(where: str) -> Callable:
    """Turn an exception of a callback into a latched internal fault (the thread goes on)."""
    def decorate(method: Callable) -> Callable:
        @functools.wraps(method)
        def wrapper(self: 'Monitor', *args: object) -> None:
            try:
                method(self, *args)
            except Exception as exc:   # noqa: B902 - the receive thread must not die
                self.core.internal_error(where, exc)
        return wrapper
    return decorate


class BusListener(can.Listener):
    """Feeds error frames, foreign masters and receive-thread failures to the monitor."""

    def __init__(self, monitor: 'Monitor') -> None:
        self._monitor = monitor
        self._master_heartbeat = COB_HEARTBEAT + monitor.core.config.master_node_id
        self._priority_thread: Optional[int] = None

    def on_message_received(self, msg: can.Message) -> None:
        """Look at every frame: error frames, and frames only a master sends."""
        if self._priority_thread != threading.get_ident():    # a new receive thread
            self._priority_thread = threading.get_ident()
            use_realtime_priority(self._monitor.core.config.master_thread_priority,
                                  'ppm-servo-receive')
        self._monitor.note_frame(msg.timestamp)
        if msg.is_error_frame:
            self._monitor.on_error_frame(msg)
        elif not msg.is_extended_id:
            # Not msg.is_rx: SocketCAN marks every frame of this host (MSG_DONTROUTE) as not
            # received, also another process's; our own never come back (no loopback to us).
            if msg.arbitration_id == COB_SYNC:
                self._monitor.on_sync(msg)
            elif msg.arbitration_id == self._master_heartbeat:
                self._monitor.on_foreign_master(msg.arbitration_id)

    def on_error(self, exc: Exception) -> None:
        """Receiving failed: report it; the receive thread then stops, the supervisor reopens."""
        self._monitor.on_receive_failure(exc)
        raise NotImplementedError   # not handled: the receive thread stops

    def stop(self) -> None:
        """Nothing to release."""


class Monitor:
    """Callbacks and supervisor thread of one drive system.

    :param core: the shared state.
    :param cycle: the SYNC cycle (a CycleThread or CycleProcess): whether it runs (TPDOs are
        then due), how many SYNCs it sent, whether ours come back to us.
    :param reconnect: whether a lost bus is reopened (only a bus the system opened itself).
    """

    def __init__(self, core: SystemCore, cycle, reconnect: bool) -> None:
        self.core = core
        self._cycle = cycle
        # Our SYNCs come back to us only from a cycle process; then they are told apart.
        self._own_syncs = OwnSyncs(cycle.table) if cycle.echoes_sync else None
        self.listener = BusListener(self)
        self.receive_lag = 0.0            # s, how far the receive thread runs behind the bus
        self._bus_time: Optional[float] = None    # time.monotonic() of the newest frame's stamp
        self._reconnect_allowed = reconnect
        self._next_heartbeat = 0.0
        self._foreign_reported = False

    def attach(self, drive: AxisDrive) -> None:
        """Subscribe the callbacks of one drive's canopen node."""
        node = drive.node
        node.nmt.add_heartbeat_callback(functools.partial(self.on_heartbeat, drive))
        node.emcy.add_callback(functools.partial(self.on_emcy, drive))
        node.tpdo[1].add_callback(functools.partial(self.on_tpdo1, drive))
        node.tpdo[2].add_callback(functools.partial(self.on_tpdo2, drive))

    # CAN thread callbacks --------------------------------------------------------------

    @guarded('TPDO1 handler')
    def on_tpdo1(self, drive: AxisDrive, pdo_map: canopen.pdo.PdoMap) -> None:
        """Statusword and position actual value: record, then check."""
        core = self.core
        statusword = pdo_map[cia402.OD_STATUSWORD].raw
        position = pdo_map[cia402.OD_POSITION_ACTUAL_VALUE].raw
        received = pdo_map.timestamp     # reception time of the frame (time.time() clock)
        now = time.monotonic()
        with core.lock:
            previous_state = drive.state
            if not core.config.velocity_pdo and drive.position_counts is not None \
                    and drive.last_tpdo is not None and now > drive.last_tpdo:
                drive.velocity_counts = (position - drive.position_counts) \
                    / core.config.cycle_time
            drive.statusword = statusword
            drive.state = cia402.state_from_statusword(statusword)
            drive.position_counts = position
            drive.last_tpdo = now - self.receive_lag
            drive.record_position(received)
            if drive.phase in EXCHANGING:
                self._check(drive, previous_state, received)
            core.changed.notify_all()

    def _check(self, drive: AxisDrive, previous_state: cia402.State,
               received: Optional[float]) -> None:
        emcy = drive.last_emcy
        sample = FeedbackSample(
            state=drive.state, previous_state=previous_state, statusword=drive.statusword or 0,
            mode=drive.mode, expect_enabled=drive.expect_enabled,
            position=drive.position_counts or 0,
            targets=drive.targets_at(received, FEEDBACK_LAG_CYCLES),
            last_emcy=(emcy.code, emcy.register) if emcy else None)
        finding, drive.following_error_count = check_feedback(
            sample, drive.axis, drive.scaling, self.core.config.cycle_time,
            drive.following_error_count)
        if finding is not None:
            self.core.drive_fault(drive, finding.message, finding.kind, finding.cause,
                                  finding.emcy_code)

    @guarded('TPDO2 handler')
    def on_tpdo2(self, drive: AxisDrive, pdo_map: canopen.pdo.PdoMap) -> None:
        """Velocity actual value, in the drive's unit."""
        value = pdo_map[cia402.OD_VELOCITY_ACTUAL_VALUE].raw
        with self.core.lock:
            drive.velocity_counts = drive.scaling.drive_velocity_to_counts(value)

    @guarded('heartbeat handler')
    def on_heartbeat(self, drive: AxisDrive, nmt_state: int) -> None:
        """Record a heartbeat (or the boot-up message, state 0) of a drive."""
        core = self.core
        with core.lock:
            drive.last_heartbeat = time.monotonic() - self.receive_lag
            drive.heartbeat_ok = True
            drive.heartbeats += 1
            if nmt_state == 0:
                drive.nmt_state = NMT_PRE_OPERATIONAL   # boot-up: now pre-operational
                self._on_boot_up(drive)
            else:
                drive.nmt_state = NMT_STATES.get(nmt_state, f'UNKNOWN {nmt_state}')
                if drive.phase in EXCHANGING and drive.nmt_state != NMT_OPERATIONAL:
                    core.drive_fault(drive, f'left NMT OPERATIONAL (now {drive.nmt_state})',
                                     'nmt', FaultCause.NMT_STATE)
            core.changed.notify_all()

    def _on_boot_up(self, drive: AxisDrive) -> None:
        core = self.core
        if drive.phase is Phase.BOOTING:
            drive.booted = True
        elif drive.phase in (Phase.READY, Phase.STARTING, Phase.CONFIGURING):
            core.drive_fault(drive, 'rebooted unexpectedly (boot-up message); it is '
                             'reconfigured to SWITCHED ON', 'reboot', FaultCause.REBOOT)
            drive.phase = Phase.ABSENT
            drive.homed = False
            core.jobs.put(drive)
        elif core.pickup_enabled:
            core.notice(logging.INFO, f'{drive.label()} booted late: configuring it')
            drive.phase = Phase.CONFIGURING
            core.jobs.put(drive)

    @guarded('EMCY handler')
    def on_emcy(self, drive: AxisDrive, entry: EmcyError) -> None:
        """Sort an emergency message: reset, warning, or a fault (listed, or the drive faulted)."""
        core = self.core
        kind = classify_emcy(entry.code, core.config.latched_emcy_codes)
        with core.lock:
            if kind is EmcyClass.RESET:
                drive.last_emcy = None   # error reset / no error: no active emergency
                drive.warning = None
                return
            drive.last_emcy = EmcyRecord(entry.code, entry.register, bytes(entry.data),
                                         time.monotonic())
            text = format_emcy(entry.code, entry.register)
            if drive.phase not in EXCHANGING:
                core.notice(logging.WARNING, f'{drive.label()}: {text} during bring-up')
                return
            if kind is EmcyClass.FAULT or drive.state in FAULT_STATES:
                core.drive_fault(drive, text, f'emcy-{entry.code:04X}',
                                 FaultCause.EMCY if kind is EmcyClass.FAULT
                                 else FaultCause.DRIVE_FAULT, entry.code)
                return
            drive.warning = text
        core.notice(logging.WARNING, f'{drive.label()}: {text} (a fault only if the drive goes '
                    f'to FAULT)')

    @guarded('error frame handler')
    def on_error_frame(self, msg: can.Message) -> None:
        """Count a SocketCAN error frame; bus-off latches a fault, the rest is logged."""
        core = self.core
        description = describe_error_frame(msg)
        with core.lock:
            core.error_frames += 1
            core.bus_error = description
        if is_severe_error_frame(msg):
            core.report_fault(BusError(f'CAN bus error: {description}'), ('bus-frame',),
                              FaultCause.BUS_OFF)
        else:
            core.notice(logging.WARNING, f'CAN error frame: {description}')

    def on_receive_failure(self, exc: Exception) -> None:
        """Latch a bus fault: the receive thread failed (the interface is gone)."""
        core = self.core
        with core.lock:
            core.bus_ok = False
            core.bus_error = f'receive failed: {exc}'
        core.report_fault(BusError(f'CAN receive failed: {exc}'), ('bus-receive',),
                          FaultCause.BUS_LOST)

    @guarded('SYNC handler')
    def on_sync(self, msg: can.Message) -> None:
        """Count a SYNC of our cycle process, or report another master's."""
        cycle = self._cycle
        own = self._own_syncs
        if own is None or not own.is_ours(msg.timestamp):
            self.on_foreign_master(COB_SYNC, own.verdict if own is not None else '')
            return
        core = self.core
        with core.lock:
            core.cycle_count = cycle.table.syncs_sent
            core.changed.notify_all()

    @guarded('second master check')
    def on_foreign_master(self, cob_id: int, detail: str = '') -> None:
        """Note another master: a SYNC, or a heartbeat of our node ID, that we did not send.

        ``detail``: how the frame was told from ours (for the log).
        """
        core = self.core
        if self._foreign_reported or (core.foreign_master is not None
                                      and not core.master_active):
            return                       # lock-free: a foreign SYNC may come 1000 times/s
        what = 'SYNC' if cob_id == COB_SYNC else 'master heartbeat'
        error = SecondMasterError(
            f'another CANopen master is on the bus: a {what} frame (COB-ID 0x{cob_id:03X}) '
            f'that this driver did not send' + (f' ({detail})' if detail else ''), cob_id)
        with core.lock:
            if core.foreign_master is None:
                core.foreign_master = error
            active = core.master_active
        if active:
            self._foreign_reported = True
            core.report_fault(error, ('second-master',), FaultCause.SECOND_MASTER)

    def refuse_second_master(self, listen_until: float) -> None:
        """Before our SYNC and heartbeat start: listen until then; SecondMasterError if heard.

        :param listen_until: time.monotonic() until which to listen (from the bus opening).
        """
        core = self.core
        if core.master_active:
            return                   # we run: another master would already be a fault
        remaining = listen_until - time.monotonic()
        if remaining > 0:
            core.closing.wait(remaining)
        with core.lock:
            foreign = core.foreign_master
            if foreign is None:
                core.master_active = True     # our heartbeat starts with the next supervision
        if foreign is not None:
            raise foreign

    def forget_foreign_master(self) -> None:
        """Start looking afresh (before a new configure)."""
        with self.core.lock:
            self.core.foreign_master = None
            self._foreign_reported = False
        if self._own_syncs is not None:
            self._own_syncs.restart()

    # Supervisor thread ----------------------------------------------------------------

    def supervise(self) -> None:
        """Run the supervisor loop until the core's ``closing`` event is set."""
        core = self.core
        config = core.config
        use_realtime_priority(config.master_thread_priority, 'ppm-servo-supervisor')
        period = min(SUPERVISION_PERIOD_MAX_S, config.heartbeat_period / 5,
                     config.master_heartbeat_period / 5)
        next_reconnect = 0.0
        while not core.closing.wait(period):
            try:
                now = time.monotonic()
                self._send_master_heartbeat(now)
                self._check_timeouts(now)
                next_reconnect = self._watch_receiver(now, next_reconnect)
                self._cycle.supervise()
            except Exception as exc:   # noqa: B902 - supervision must go on
                core.internal_error('supervisor', exc)

    def _send_master_heartbeat(self, now: float) -> None:
        core = self.core
        network = core.network
        if network is None or not core.master_active or now < self._next_heartbeat:
            return
        self._next_heartbeat = max(self._next_heartbeat + core.config.master_heartbeat_period,
                                   now)
        try:
            network.send_message(COB_HEARTBEAT + core.config.master_node_id,
                                 [MASTER_HEARTBEAT_STATE])
        except (can.CanError, OSError, RuntimeError) as exc:
            core.notice(logging.WARNING, f'master heartbeat not sent: {exc}')

    def note_frame(self, stamp: float) -> None:
        """Note a frame's time stamp [s, time.time()]: how late the receive thread runs.

        Stamps are the time a frame was on the bus (SocketCAN: the kernel's reception time;
        ``ppm_ipc``: its sender's, a TPDO's being the SYNC it answers).  Heard times and the
        silence checks use bus time, so a receive thread that runs late (a loaded process)
        does not make drives look silent; a drive silent while others talk is found as fast.
        """
        if stamp:
            self.receive_lag = min(max(time.time() - stamp, 0.0), MAX_RECEIVE_LAG_S)
            self._bus_time = time.monotonic() - self.receive_lag

    def _check_timeouts(self, now: float) -> None:
        core = self.core
        config = core.config
        if self._bus_time is not None:     # bus time (see note_frame), at most MAX lag behind
            now = max(self._bus_time, now - MAX_RECEIVE_LAG_S)
        timeout = config.heartbeat_timeout
        sync_running = self._cycle.running
        with core.lock:
            for drive in core.drives:
                if drive.phase not in EXCHANGING:
                    continue
                if drive.heartbeat_ok and silent_too_long(now, drive.last_heartbeat, timeout):
                    drive.heartbeat_ok = False
                    drive.state = cia402.State.UNKNOWN   # nothing heard: the state is unknown
                    core.drive_fault(drive, f'heartbeat lost (none for {timeout:g} s = '
                                     f'{config.heartbeat_loss_periods:g} periods)',
                                     'heartbeat', FaultCause.HEARTBEAT_LOST)
                if not sync_running or drive.last_tpdo is None:
                    continue
                silent = silent_too_long(now, drive.last_tpdo, config.pdo_timeout)
                if silent and drive.pdo_ok:
                    drive.pdo_ok = False
                    drive.state = cia402.State.UNKNOWN
                    core.drive_fault(drive, f'no TPDO for {config.pdo_timeout:g} s', 'pdo',
                                     FaultCause.PDO_TIMEOUT)
                elif not silent:
                    drive.pdo_ok = True

    def _watch_receiver(self, now: float, next_reconnect: float) -> float:
        core = self.core
        network = core.network
        if network is None or network.notifier is None or network.notifier.exception is None:
            return next_reconnect
        with core.lock:
            core.bus_ok = False
        core.report_fault(BusError(f'CAN receive thread stopped: '
                                   f'{network.notifier.exception}'), ('bus-receive',),
                          FaultCause.BUS_LOST)
        if self._reconnect_allowed and now >= next_reconnect:
            self._reconnect(network)
            return now + RECONNECT_INTERVAL_S
        return next_reconnect

    def _reconnect(self, network: canopen.Network) -> None:
        core = self.core
        config = core.config
        core.notice(logging.WARNING, f'reopening CAN bus {config.interface}/{config.channel}')
        try:
            if network.notifier is not None:
                network.notifier.stop(1.0)
            if network.bus is not None:
                network.bus.shutdown()
            network.bus = open_bus(config.interface, config.channel, config.bitrate)
            network.connect()
        except BusError as exc:
            core.notice(logging.ERROR, f'{exc}')
            network.notifier = None
            return
        with core.lock:
            core.bus_ok = True
            core.bus_error = None
        core.notice(logging.INFO, 'CAN bus reopened')
