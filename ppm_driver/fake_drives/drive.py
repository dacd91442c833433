"""One fake CiA 402 drive on canopen's LocalNode: NMT, SDO server, PDOs, EMCY, heartbeats.

It speaks what a real drive would: the boot-up message after an NMT reset, heartbeats at the
producer time 0x1017, an SDO server over its object dictionary (``config/ppm_fake_drive.eds``
or a vendor's file, :mod:`~ppm_driver.fake_drives.drive_file`), RPDOs applied and TPDOs sent
at each SYNC (transmission types 1..240), and EMCY messages.  It
consumes the master's heartbeat (0x1016), or answers node guarding (:mod:`.guarding`), and
faults itself when the master goes silent.  How strictly it does all that is its
:class:`~ppm_driver.fake_drives.profiles.DriveProfile`; faults are injected with
:meth:`FakeDrive.inject_fault`.

What the objects answer and refuse is :mod:`~ppm_driver.fake_drives.dictionary`, the PDO
exchange :mod:`~ppm_driver.fake_drives.process_data`, what a fault does
:mod:`~ppm_driver.fake_drives.faults`; this class wires them to the bus and keeps the time.
"""

import logging
import threading
import time
from typing import Optional, Tuple, Union

import canopen

from ppm_driver import cia402
from ppm_driver.canbus.frames import CAN_ERR_BUSOFF
from ppm_driver.cia402.profile import State
from ppm_driver.fake_drives.dictionary import model_defaults, ObjectRules
from ppm_driver.fake_drives.errors import FakeDriveConfigError
from ppm_driver.fake_drives.faults import (DEFAULT_BUS_OFF_S, FaultKind, LinkFaults,
                                           clear_fault, inject_fault)
from ppm_driver.fake_drives.guarding import COB_NODE_GUARDING, NodeGuarding
from ppm_driver.fake_drives.model import (DEFAULT_STROKE_COUNTS, ERROR_REGISTER_COMMUNICATION,
                                          DriveModel)
from ppm_driver.fake_drives.network import FakeNetwork
from ppm_driver.fake_drives.process_data import ProcessData, apply_rpdo_values
from ppm_driver.fake_drives.profiles import DriveProfile

LOGGER = logging.getLogger(__name__)

#: Without SYNC for this long, quick stop and fault reaction ramp on the drive's own clock [s].
UNSYNCHRONISED_STEP_S = 0.05

_NMT_START, _NMT_STOP, _NMT_PRE_OPERATIONAL = 0x01, 0x02, 0x80
_NMT_RESET_NODE, _NMT_RESET_COMMUNICATION = 0x81, 0x82
_OPERATIONAL, _STOPPED = 'OPERATIONAL', 'STOPPED'


class FakeDrive:
    """One fake CiA 402 drive: a canopen LocalNode with a :class:`DriveModel` behind it.

    :param node_id: CANopen node ID (1..127).
    :param eds: object dictionary: a file, or one loaded for this node (a vendor's file, see
        :mod:`~ppm_driver.fake_drives.drive_file`, whose profile has ``file_dictionary``).
    :param profile: how strictly it behaves.
    :param initial_position: physical slider position at power-on [counts].
    :param stroke: mechanical end stops (low, high) [counts].
    :param home_switch: physical position of the homing switch [counts]; default 1 % of the
        stroke above its low end.
    :param boot_delay: time from power-on / NMT reset to the boot-up message [s].
    """

    def __init__(self, node_id: int, eds: Union[str, canopen.ObjectDictionary],
                 profile: DriveProfile,
                 initial_position: int = 0, stroke: Tuple[int, int] = DEFAULT_STROKE_COUNTS,
                 home_switch: Optional[int] = None, boot_delay: float = 0.0) -> None:
        if not 1 <= node_id <= 127:
            raise FakeDriveConfigError(f'node ID must be 1..127, got {node_id}')
        self.node_id = node_id
        self.profile = profile
        self.node = canopen.LocalNode(node_id, eds)
        self.node.add_write_callback(self._on_sdo_write)
        self.node.add_read_callback(self._on_sdo_read)
        self.lock = threading.RLock()
        self.boot_delay = boot_delay
        self.model = DriveModel(
            profile, model_defaults(self.node.object_dictionary, profile),
            initial_position, stroke,
            home_switch if home_switch is not None else stroke[0] + (stroke[1] - stroke[0]) // 100,
            seed=node_id)
        self._network: Optional[FakeNetwork] = None
        self._boot_at: Optional[float] = time.monotonic() + boot_delay
        self._booted = False
        self.link = LinkFaults()
        self.guarding = NodeGuarding(self.node)
        self._master_heartbeat_seen: Optional[float] = None
        self._last_step = time.monotonic()
        self._last_sync: Optional[float] = None
        self.objects = ObjectRules(self.node, profile, self.model)
        self.objects.write_factory_pdos()
        self.process_data = ProcessData(self.node, self.objects)

    # ------------------------------------------------------------------------------------
    # Properties for tests

    @property
    def position(self) -> int:
        """Position actual value [counts] (physical position plus the homing offset)."""
        with self.lock:
            return self.model.position_actual()

    @property
    def physical_position(self) -> float:
        """Where the slider physically is [counts], independent of homing."""
        with self.lock:
            return self.model.physical

    @property
    def home_switch(self) -> int:
        """Physical position of the homing switch [counts]."""
        return self.model.home_switch

    @property
    def state(self) -> State:
        """Current CiA 402 state."""
        with self.lock:
            return self.model.state

    @property
    def nmt_state(self) -> str:
        """Current NMT state name."""
        return self.node.nmt.state

    @property
    def statusword(self) -> int:
        """Current statusword 0x6041."""
        with self.lock:
            return self.model.statusword()

    @property
    def controlword(self) -> int:
        """Last controlword 0x6040 applied."""
        with self.lock:
            return self.model.controlword

    @property
    def error_code(self) -> int:
        """Error code 0x603F of the latest fault (0 when none)."""
        with self.lock:
            return self.model.error_code

    @property
    def mode_display(self) -> int:
        """Modes of operation display 0x6061."""
        with self.lock:
            return int(self.model.mode)

    @property
    def booted(self) -> bool:
        """Whether the drive has sent its boot-up message since power-on or the last reset."""
        return self._booted

    @property
    def online(self) -> bool:
        """Whether the drive takes part in bus traffic (booted, not silent, not bus-off)."""
        with self.lock:
            return self._booted and self.link.on_bus(time.monotonic())

    def parameter(self, index: int, subindex: int = 0) -> int:
        """Return a parameter as the drive holds it (its own units), e.g. 0x607C home offset."""
        with self.lock:
            return self.model.param(index, subindex)

    # ------------------------------------------------------------------------------------
    # Fault injection

    def inject_fault(self, kind: FaultKind, *, code: Optional[int] = None,
                     amount: Optional[int] = None, delay: float = 2.0,
                     duration: float = DEFAULT_BUS_OFF_S) -> None:
        """Make the drive misbehave.

        :param kind: what happens (see :class:`FaultKind`).
        :param code: EMCY code for ``EMCY_FAULT`` (default 0x2310) and ``EMCY_WARNING``
            (default 0x8120).
        :param amount: displacement [counts] for ``FOLLOWING_ERROR``; default 20 windows.
        :param delay: boot delay [s] for ``SLOW_BOOT`` (applies from the next NMT reset).
        :param duration: time off the bus [s] for ``BUS_ERROR``.
        """
        kind = FaultKind(kind)
        with self.lock:
            if kind is FaultKind.SLOW_BOOT:
                self.boot_delay = delay
            else:
                inject_fault(self.model, self.link, kind, code=code, amount=amount,
                             duration=duration)
        network = self._network
        if kind is FaultKind.BUS_ERROR and network is not None:
            network.send_error_frame(CAN_ERR_BUSOFF)
        self._send_emcys()
        LOGGER.info('node %d: injected %s', self.node_id, kind.value)

    def clear_fault(self, kind: FaultKind) -> None:
        """Undo a lasting injection (HEARTBEAT_STOP, REFUSE_ENABLE, LOCAL_CONTROL, ...)."""
        kind = FaultKind(kind)
        with self.lock:
            if kind is FaultKind.SLOW_BOOT:
                self.boot_delay = 0.0
            else:
                clear_fault(self.model, self.link, kind)
        self._send_emcys()

    def power_cycle(self) -> None:
        """Switch the drive off and on: it forgets everything and boots again (boot delay)."""
        with self.lock:
            self._reset(application=True)

    # ------------------------------------------------------------------------------------
    # Network wiring (called by FakeDriveSet)

    def attach(self, network: FakeNetwork) -> None:
        """Join ``network``: SDO and NMT go through this drive's gate (silent drives)."""
        self._network = network
        network.add_node(self.node)
        # Replace canopen's direct subscriptions by gated ones.
        network.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)
        network.unsubscribe(0, self.node.nmt.on_command)
        network.subscribe(self.node.sdo.rx_cobid, self._on_sdo_request)
        network.subscribe(0, self._on_nmt)

    def may_send(self, can_id: int) -> bool:
        """Gate for frames this drive sends (used by the fake network)."""
        # Plain attribute reads (atomic under the GIL): this runs for every frame sent.
        return self.link.may_send(can_id, self._booted, time.monotonic())

    def _receiving(self) -> bool:
        return self.link.on_bus(time.monotonic())

    def _send_emcys(self) -> None:
        """Send the EMCYs the model queued (an error reset is code 0)."""
        with self.lock:
            emcys, self.model.emcys = self.model.emcys, []
            booted = self._booted and self._network is not None
        for code, register in emcys if booted else ():
            if code:
                self.node.emcy.send(code, register)
            else:
                self.node.emcy.reset()

    # ------------------------------------------------------------------------------------
    # NMT, boot, heartbeat consumer

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2:
            return
        command, target = data[0], data[1]
        if target not in (0, self.node_id):
            return
        with self.lock:
            if not self._receiving() or not self._booted:
                return
            if command in (_NMT_RESET_NODE, _NMT_RESET_COMMUNICATION):
                self._reset(application=command == _NMT_RESET_NODE)
            elif command == _NMT_START:
                self._start_operational()
            elif command in (_NMT_STOP, _NMT_PRE_OPERATIONAL):
                self.node.nmt.send_command(command)

    def _reset(self, application: bool) -> None:
        """NMT reset: forget the configuration, boot again after the boot delay."""
        self.node.nmt.stop_heartbeat()
        self._booted = False
        if application:
            self.node.data_store.clear()
            self.model.reset()
        else:
            for index in [i for i in self.node.data_store if 0x1000 <= i < 0x2000]:
                del self.node.data_store[index]
        self.objects.write_factory_pdos()
        self._master_heartbeat_seen = None
        self.guarding.reset()
        self._boot_at = time.monotonic() + self.boot_delay

    def housekeeping(self, now: float) -> None:
        """Boot when due; state delays; watch the master's heartbeat (the set's thread).

        The checks read plain attributes first and take the lock only to act, so that a busy
        SYNC handler cannot starve this thread (and with it the heartbeats).
        """
        model = self.model
        stopping = model.state in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)
        unsynchronised = stopping and now - self._last_step > UNSYNCHRONISED_STEP_S
        if model.changes_pending() or unsynchronised:
            with self.lock:
                model.tick(now)
                if unsynchronised:
                    # No SYNC (master gone): the drive still stops on its own clock.
                    model.step(min(now - self._last_step, UNSYNCHRONISED_STEP_S))
                    self._last_step = now
        lost = False
        if self._boot_due(now) or self._master_silent(now):
            with self.lock:
                if self._boot_due(now):
                    self._boot()
                if self._master_silent(now):
                    lost = True
                    self._master_heartbeat_seen = None
                    self.guarding.disarm()
                    model.enter_fault(cia402.EMCY_HEARTBEAT_ERROR, ERROR_REGISTER_COMMUNICATION)
        self._send_emcys()
        if lost:
            LOGGER.warning('node %d: master lost (heartbeat or life guarding), stopping',
                           self.node_id)

    def _boot_due(self, now: float) -> bool:
        return (not self._booted and self._boot_at is not None and now >= self._boot_at
                and not self.link.silent)

    def _master_silent(self, now: float) -> bool:
        time_ms = self.model.params[(cia402.OD_CONSUMER_HEARTBEAT_TIME, 1)] & 0xFFFF
        seen = self._master_heartbeat_seen
        heartbeat_lost = bool(time_ms) and seen is not None and now - seen > time_ms / 1000.0
        return (self._booted and (heartbeat_lost or self.guarding.life_time_over(now))
                and self.node.nmt.state == _OPERATIONAL
                and self.model.state not in (State.FAULT, State.FAULT_REACTION_ACTIVE))

    def _boot(self) -> None:
        """Finish initialisation: boot-up message, pre-operational, CiA 402 transitions 0, 1."""
        self._boot_at = None
        self.node.nmt.send_command(_NMT_RESET_NODE)        # state 0: sends the boot-up message
        self._booted = True
        self.node.nmt.send_command(_NMT_PRE_OPERATIONAL)    # 127, heartbeat per 0x1017
        self.model.boot()
        if self.profile.self_starting:
            self._start_operational()

    def _start_operational(self) -> None:
        self.node.nmt.send_command(_NMT_START)
        self.process_data.take_configuration(self._on_rpdo)   # what the master wrote

    def on_guarding_request(self) -> None:
        """Answer a node guarding request (RTR on 0x700 + node ID), see :mod:`.guarding`."""
        with self.lock:
            if not self._receiving() or not self._booted:
                return
            answer = self.guarding.answer(time.monotonic())
        if answer is not None and self._network is not None:
            self._network.send_message(COB_NODE_GUARDING + self.node_id, answer)

    def on_master_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """Heartbeat of a producer this drive consumes (0x1016)."""
        if not self._receiving():
            return
        consumer = self.model.params[(cia402.OD_CONSUMER_HEARTBEAT_TIME, 1)]
        if can_id == 0x700 + ((consumer >> 16) & 0x7F):
            self._master_heartbeat_seen = time.monotonic()

    # ------------------------------------------------------------------------------------
    # SDO server hooks

    def _on_sdo_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            if not self._receiving() or not self._booted:
                return
            if self.node.nmt.state == _STOPPED and not self.profile.sdo_in_stopped:
                return                                  # CiA 301: no SDO in STOPPED
        network = self._network
        low, high = self.profile.sdo_delay_s
        if high > 0 and network is not None:
            with self.lock:
                delay = self.model.random_delay(low, high)
            network.later(delay, self.node.sdo.on_request, can_id, bytes(data), timestamp)
        else:
            self.node.sdo.on_request(can_id, data, timestamp)

    def _on_sdo_write(self, index: int, subindex: int, od: canopen.objectdictionary.ODVariable,
                      data: bytes) -> None:
        """Check and take a write before the SDO server stores it (raise: abort)."""
        value = od.decode_raw(data)
        now = time.monotonic()
        with self.lock:
            self.objects.take_write(index, subindex, value, now, od)
        self._send_emcys()

    def _on_sdo_read(self, index: int, subindex: int,
                     od: canopen.objectdictionary.ODVariable) -> Optional[int]:
        with self.lock:
            return self.objects.read(index, subindex)

    # ------------------------------------------------------------------------------------
    # PDOs and SYNC

    def _on_rpdo(self, pdo_map: canopen.pdo.PdoMap) -> None:
        with self.lock:
            if not self._receiving():
                return
            values = self.process_data.receive(pdo_map)
            if values is not None:                    # not held for the next SYNC
                apply_rpdo_values(self.model, values, time.monotonic())
        self._send_emcys()

    def on_sync(self, sync_time: float = 0.0) -> None:
        """SYNC: apply the RPDOs, step the model one period, send the TPDOs.

        With the profile's transport lag the TPDOs carry the values sampled at the SYNC,
        before the latest RPDO takes effect; otherwise those after this cycle's step.  They
        carry ``sync_time`` (the SYNC's own timestamp; 0: the time they are sent) where the
        bus keeps a sender's timestamp (``ppm_ipc``): a drive answers within its synchronous
        window, however late this process got to run.
        """
        model = self.model
        with self.lock:
            if not self._receiving() or not self._booted \
                    or self.node.nmt.state != _OPERATIONAL:
                return
            now = time.monotonic()
            if self._last_sync is not None:
                model.measure_sync(now - self._last_sync)
            self._last_sync = now
            model.tick(now)
            values = self.process_data.on_sync()
            frames = self.process_data.sample_tpdos() if self.profile.transport_lag else []
            apply_rpdo_values(model, values, now)
            model.step(model.interpolation_period())
            self._last_step = now
            if not self.profile.transport_lag:
                frames = self.process_data.sample_tpdos()
        network = self._network
        for cob_id, data in frames:
            network.send_stamped(cob_id, data, sync_time)
        self._send_emcys()
