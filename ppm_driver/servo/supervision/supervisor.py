"""The supervisor thread of the drive system, and the listener that feeds the supervision.

The supervisor thread sends the master heartbeat and the node guarding requests of the drives
that have no consumer heartbeat (from here on purpose: a hung driver stops both, so the drives
stop themselves, by 0x1016 or by life guarding), checks heartbeat (or guarding answer) and PDO
timeouts, and reopens a bus whose receive thread died.  It never waits for a listener.

:class:`Monitor` puts the supervision of one drive system together: the receive-thread
callbacks (:mod:`.callbacks`), the watch for another master (:mod:`.foreign_master`) and the
supervisor thread; :class:`BusListener` hands them every frame of the bus.
"""

import logging
import threading
import time
from typing import Optional

import can
import canopen

from ppm_driver import cia402
from ppm_driver.canbus import CanBusError, open_bus
from ppm_driver.rt import use_realtime_priority
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle.backend import CycleBackend
from ppm_driver.servo.drive.axis import COB_HEARTBEAT, COB_SYNC, EXCHANGING, AxisDrive
from ppm_driver.servo.errors import BusError
from ppm_driver.servo.status import FaultCause
from ppm_driver.servo.supervision.callbacks import MAX_RECEIVE_LAG_S, ReceiveCallbacks
from ppm_driver.servo.supervision.checks import silent_too_long
from ppm_driver.servo.supervision.foreign_master import ForeignMasterWatch

#: Heartbeat state byte the master produces: operational.
MASTER_HEARTBEAT_STATE = 0x05
#: Longest sleep of the supervisor between checks [s].
SUPERVISION_PERIOD_MAX_S = 0.02
#: Pause between attempts to reopen a lost bus [s].
RECONNECT_INTERVAL_S = 1.0


class BusListener(can.Listener):
    """Feeds error frames, foreign masters and receive-thread failures to the supervision.

    :param callbacks: the receive-thread callbacks (frame times, error frames, failures).
    :param foreign: the watch for another master (SYNCs, master heartbeats).
    """

    def __init__(self, callbacks: ReceiveCallbacks, foreign: ForeignMasterWatch) -> None:
        self._callbacks = callbacks
        self._foreign = foreign
        self._config = callbacks.core.config
        self._master_heartbeat = COB_HEARTBEAT + self._config.master_node_id
        self._priority_thread: Optional[int] = None

    def on_message_received(self, msg: can.Message) -> None:
        """Look at every frame: error frames, and frames only a master sends."""
        if self._priority_thread != threading.get_ident():    # a new receive thread
            self._priority_thread = threading.get_ident()
            use_realtime_priority(self._config.master_thread_priority,
                                  'ppm-servo-receive')
        self._callbacks.note_frame(msg.timestamp)
        if msg.is_error_frame:
            self._callbacks.on_error_frame(msg)
        elif not msg.is_extended_id:
            # Not msg.is_rx: SocketCAN marks every frame of this host (MSG_DONTROUTE) as not
            # received, also another process's; our own never come back (no loopback to us).
            if msg.arbitration_id == COB_SYNC:
                self._foreign.on_sync(msg)
            elif msg.arbitration_id == self._master_heartbeat:
                self._foreign.on_foreign_master(msg.arbitration_id)

    def on_error(self, exc: Exception) -> None:
        """Receiving failed: report it; the receive thread then stops, the supervisor reopens."""
        self._callbacks.on_receive_failure(exc)
        raise NotImplementedError   # not handled: the receive thread stops

    def stop(self) -> None:
        """Nothing to release."""


class Monitor:
    """The supervision of one drive system: callbacks, foreign-master watch, supervisor thread.

    :param core: the shared state.
    :param cycle: the SYNC cycle: whether it runs (TPDOs are then due), how many SYNCs it
        sent, whether ours come back to us.
    :param reconnect: whether a lost bus is reopened (only a bus the system opened itself).
    """

    def __init__(self, core: SystemCore, cycle: CycleBackend, reconnect: bool) -> None:
        self.core = core
        self._cycle = cycle
        self.callbacks = ReceiveCallbacks(core)
        self.foreign_master = ForeignMasterWatch(core, cycle)
        self.listener = BusListener(self.callbacks, self.foreign_master)
        self._reconnect_allowed = reconnect
        self._next_heartbeat = 0.0

    def attach(self, drive: AxisDrive) -> None:
        """Subscribe the callbacks of one drive's canopen node."""
        self.callbacks.attach(drive)

    def refuse_second_master(self, listen_until: float) -> None:
        """Before our SYNC and heartbeat start: listen until then; SecondMasterError if heard.

        :param listen_until: time.monotonic() until which to listen (from the bus opening).
        """
        self.foreign_master.refuse_second_master(listen_until)

    def forget_foreign_master(self) -> None:
        """Start looking afresh (before a new configure)."""
        self.foreign_master.forget_foreign_master()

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
                self._send_guarding_requests(now)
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

    def _send_guarding_requests(self, now: float) -> None:
        """Send the node guarding requests (RTR on 0x700 + node ID) that are due."""
        core = self.core
        network = core.network
        if network is None or not core.master_active:
            return
        with core.lock:
            due = [guard.cob_id for guard in core.guards.values() if guard.request_due(now)]
        for cob_id in due:
            try:
                network.send_message(cob_id, b'', remote=True)
            except (can.CanError, OSError, RuntimeError) as exc:
                core.notice(logging.WARNING, f'node guarding request 0x{cob_id:03X} not sent: '
                            f'{exc}')

    def _check_timeouts(self, now: float) -> None:
        core = self.core
        config = core.config
        bus_time = self.callbacks.bus_time     # see note_frame: at most MAX lag behind
        if bus_time is not None:
            now = max(bus_time, now - MAX_RECEIVE_LAG_S)
        timeout = config.heartbeat_timeout
        sync_running = self._cycle.running
        with core.lock:
            for drive in core.drives:
                if drive.phase not in EXCHANGING:
                    continue
                if drive.heartbeat_ok and silent_too_long(now, drive.last_heartbeat, timeout):
                    drive.heartbeat_ok = False
                    drive.state = cia402.State.UNKNOWN   # nothing heard: the state is unknown
                    what = ('node guarding answers lost' if drive.node_id in core.guards
                            else 'heartbeat lost')
                    core.drive_fault(drive, f'{what} (none for {timeout:g} s = '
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
        except CanBusError as exc:
            core.notice(logging.ERROR, f'{exc}')
            network.notifier = None
            return
        with core.lock:
            core.bus_ok = True
            core.bus_error = None
        core.notice(logging.INFO, 'CAN bus reopened')
