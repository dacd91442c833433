"""The CAN callbacks of the drives: TPDOs, heartbeats, guarding answers, EMCY, error frames.

They (and the handler of receive-thread failures) run on python-can's receive thread
(canopen's network): they record and latch, never block and never log (log lines go through
the core's event dispatcher).  An exception inside one is latched as an internal fault instead
of ending the thread (:func:`guarded`).
"""

import functools
import logging
import time
from typing import Any, Callable, Optional

import can
import canopen
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES

from ppm_driver import cia402
from ppm_driver.canbus import describe_error_frame, is_severe_error_frame
from ppm_driver.cia402.emcy import format_emcy
from ppm_driver.cia402.profile import FAULT_STATES
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.drive.axis import (EXCHANGING, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL,
                                         AxisDrive, EmcyRecord, Phase)
from ppm_driver.servo.errors import BusError
from ppm_driver.servo.status import FaultCause
from ppm_driver.servo.supervision.checks import (FEEDBACK_LAG_CYCLES, EmcyClass,
                                                 FeedbackSample, check_feedback, classify_emcy)
from ppm_driver.servo.supervision.guarding import COB_NODE_GUARDING

#: Longest lag [s] of this process's receive thread behind the bus that the silence checks
#: allow for (see ReceiveCallbacks.note_frame); beyond it, silence counts from now minus this.
MAX_RECEIVE_LAG_S = 0.5


def guarded(where: str) -> Callable:
    """Turn an exception of a callback into a latched internal fault (the thread goes on)."""
    def decorate(method: Callable) -> Callable:
        @functools.wraps(method)
        def wrapper(self: Any, *args: object) -> None:
            try:
                method(self, *args)
            except Exception as exc:   # noqa: B902 - the receive thread must not die
                self.core.internal_error(where, exc)
        return wrapper
    return decorate


class ReceiveCallbacks:
    """The callbacks of one drive system's drives and bus, on the receive thread.

    :param core: the shared state.
    """

    def __init__(self, core: SystemCore) -> None:
        self.core = core
        self.receive_lag = 0.0            # s, how far the receive thread runs behind the bus
        self.bus_time: Optional[float] = None     # time.monotonic() of the newest frame's stamp

    def attach(self, drive: AxisDrive) -> None:
        """Subscribe the callbacks of one drive's canopen node."""
        node = drive.node
        node.nmt.add_heartbeat_callback(functools.partial(self.on_heartbeat, drive))
        node.emcy.add_callback(functools.partial(self.on_emcy, drive))
        node.tpdo[1].add_callback(functools.partial(self.on_tpdo1, drive))
        node.tpdo[2].add_callback(functools.partial(self.on_tpdo2, drive))
        # canopen's NMT handler masks the toggle bit of a guarding answer: see it raw too.
        node.network.subscribe(COB_NODE_GUARDING + drive.node_id,
                               functools.partial(self.on_guarding_answer, drive))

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

    @guarded('node guarding handler')
    def on_guarding_answer(self, drive: AxisDrive, can_id: int, data: bytearray,
                           timestamp: float) -> None:
        """Check the toggle bit of a guarded drive's answer (its state: :meth:`on_heartbeat`).

        A toggle that does not alternate means an answer was lost (or another node answers
        with this node ID): the same fault as a lost heartbeat, once the drive exchanges PDOs.
        """
        core = self.core
        with core.lock:
            guard = core.guards.get(drive.node_id)
            if guard is None or not guard.active or not data:
                return
            if data[0] == 0:
                guard.restart()          # boot-up message: the next answer has toggle 0
                return
            if guard.take_answer(data[0]) or drive.phase not in EXCHANGING:
                return
            core.drive_fault(drive, 'node guarding: the toggle bit of its answer did not '
                             'alternate (an answer was lost, or another node answers with '
                             'this node ID)', 'guarding', FaultCause.HEARTBEAT_LOST)

    def _on_boot_up(self, drive: AxisDrive) -> None:
        core = self.core
        if drive.phase is Phase.BOOTING:
            drive.booted = True
        elif drive.phase in (Phase.READY, Phase.STARTING, Phase.CONFIGURING):
            core.drive_fault(drive, 'rebooted unexpectedly (boot-up message); it is '
                             'reconfigured to SWITCHED ON', 'reboot', FaultCause.REBOOT)
            drive.phase = Phase.ABSENT
            drive.forget_home()
            core.jobs.put(drive)
        elif core.pickup_enabled:
            core.notice(logging.INFO, f'{drive.label()} booted late: configuring it')
            drive.phase = Phase.CONFIGURING
            drive.forget_home()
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

    def note_frame(self, stamp: float) -> None:
        """Note a frame's time stamp [s, time.time()]: how late the receive thread runs.

        Stamps are the time a frame was on the bus (SocketCAN: the kernel's reception time;
        ``ppm_ipc``: its sender's, a TPDO's being the SYNC it answers).  Heard times and the
        silence checks use bus time, so a receive thread that runs late (a loaded process)
        does not make drives look silent; a drive silent while others talk is found as fast.
        """
        if stamp:
            self.receive_lag = min(max(time.time() - stamp, 0.0), MAX_RECEIVE_LAG_S)
            self.bus_time = time.monotonic() - self.receive_lag
