"""A fake CiA 402 linear servo drive on canopen's LocalNode, with injectable faults.

It speaks what a real drive would: the boot-up message after an NMT reset, heartbeats at the
producer time 0x1017, an SDO server over its object dictionary (``config/ppm_fake_drive.eds``),
RPDOs applied and TPDOs sent at each SYNC (transmission types 1..240), and EMCY messages.  It
consumes the master's heartbeat (0x1016) and faults itself when the master goes silent.

Motion model (units: counts, counts/s, counts/s^2): in cyclic synchronous position mode the
slider follows the target within the velocity (0x607F) and acceleration (0x60C5) limits,
clamped to the software position limits (0x607D) and to its mechanical stroke; quick stop and
fault reaction ramp down with 0x6085; homing (mode 6) supports methods 35/37 (current
position) and 17/18 (negative/positive limit switch, here a switch at a fixed physical
position).  The following error (0x60F4) trips a fault (EMCY 0x8611) when it stays above the
window 0x6065 for the time 0x6066.

:class:`FakeDriveSet` hosts several drives on one bus, in-process (unit tests, the ROS
``bringup --sim``) or in their own process (:mod:`ppm_driver.servo.fake_cli`).
"""

import enum
import logging
import math
import threading
import time
from typing import Dict, Iterable, Iterator, List, Mapping, Optional, Tuple, Union

import can
import canopen

from ppm_driver.servo import cia402
from ppm_driver.servo.bus import bus_off_error_frame, open_bus
from ppm_driver.servo.cia402 import ControlBit, OperationMode, State, StatusBit
from ppm_driver.servo.config import DEFAULT_EDS
from ppm_driver.servo.drive import pdo_packer, PdoPacker
from ppm_driver.servo.emcy import (EMCY_CONTINUOUS_OVER_CURRENT, EMCY_FOLLOWING_ERROR,
                                   EMCY_HEARTBEAT_ERROR)
from ppm_driver.servo.errors import ServoConfigError

from ppm_driver.config_paths import find_config

LOGGER = logging.getLogger(__name__)

#: Tick of the housekeeping thread: boot delays, heartbeats, consumer checks [s].
HOUSEKEEPING_PERIOD_S = 0.005
#: Without SYNC for this long, quick stop and fault reaction ramp on the drive's own clock [s].
UNSYNCHRONISED_STEP_S = 0.05
#: Cycles a "current position" homing (methods 35, 37) takes.
HOMING_SETTLE_CYCLES = 5
#: Default displacement of a FOLLOWING_ERROR injection, in following error windows.
FOLLOWING_ERROR_INJECTION_WINDOWS = 20
#: Default duration a BUS_ERROR injection keeps the drive off the bus [s].
DEFAULT_BUS_OFF_S = 0.5
#: Default stroke of the fake slider [counts] (+-1 m at 1 count/um).
DEFAULT_STROKE_COUNTS = (-1_000_000, 1_000_000)

# Error register 0x1001 bits (CiA 301).
ERROR_REGISTER_GENERIC = 0x01
ERROR_REGISTER_CURRENT = 0x02
ERROR_REGISTER_COMMUNICATION = 0x10
ERROR_REGISTER_PROFILE = 0x20

_NMT_START, _NMT_STOP, _NMT_PRE_OPERATIONAL = 0x01, 0x02, 0x80
_NMT_RESET_NODE, _NMT_RESET_COMMUNICATION = 0x81, 0x82
_NMT_OPERATIONAL_STATE = 5
_NMT_PRE_OPERATIONAL_STATE = 127


class FaultKind(enum.Enum):
    """Faults a fake drive can be told to have."""

    FOLLOWING_ERROR = 'following_error'   # load pushed off target: following error trips
    EMCY_FAULT = 'emcy_fault'             # EMCY (default 0x2310 over-current) + fault state
    HEARTBEAT_STOP = 'heartbeat_stop'     # stops producing heartbeats, works otherwise
    REFUSE_ENABLE = 'refuse_enable'       # transition 4 refused (like safe torque off low)
    SLOW_BOOT = 'slow_boot'               # next boot-ups come `delay` seconds late
    SILENT = 'silent'                     # no frames in or out (cable cut), also mid-motion
    BUS_ERROR = 'bus_error'               # error frame (bus-off), off the bus for `duration`


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


class FakeDrive:
    """One fake CiA 402 drive: a canopen LocalNode plus state machine and motion model.

    :param node_id: CANopen node ID (1..127).
    :param eds: object dictionary file.
    :param initial_position: physical slider position at power-on [counts].
    :param stroke: mechanical end stops (low, high) [counts].
    :param home_switch: physical position of the homing switch [counts]; default 1 % of the
        stroke above its low end.
    :param boot_delay: time from power-on / NMT reset to the boot-up message [s].
    """

    def __init__(self, node_id: int, eds: str, initial_position: int = 0,
                 stroke: Tuple[int, int] = DEFAULT_STROKE_COUNTS,
                 home_switch: Optional[int] = None, boot_delay: float = 0.0) -> None:
        if not 1 <= node_id <= 127:
            raise ServoConfigError(f'node ID must be 1..127, got {node_id}')
        self.node_id = node_id
        self.node = canopen.LocalNode(node_id, eds)
        self.node.add_write_callback(self._on_sdo_write)
        self.node.add_read_callback(self._on_sdo_read)
        self.lock = threading.RLock()
        self.stroke = stroke
        self.home_switch = home_switch if home_switch is not None else \
            stroke[0] + (stroke[1] - stroke[0]) // 100
        self.boot_delay = boot_delay
        self._network: Optional['_FakeNetwork'] = None
        # Physical model.
        self._physical = float(initial_position)
        self._velocity = 0.0
        self._encoder_offset = 0
        # Communication.
        self._boot_at: Optional[float] = time.monotonic() + boot_delay
        self._booted = False
        self._heartbeat_stopped = False
        self._silent = False
        self._off_bus_until = 0.0
        self._master_heartbeat_seen: Optional[float] = None
        self._rpdo_values: Dict[int, int] = {}
        self._tpdo_plan: List[Tuple[canopen.pdo.PdoMap, Optional[PdoPacker]]] = []
        self._sync_count = 0
        self._last_step = time.monotonic()
        self._reset_application()

    # ------------------------------------------------------------------------------------
    # Properties for tests

    @property
    def position(self) -> int:
        """Position actual value [counts] (physical position plus the homing offset)."""
        with self.lock:
            return self._position_actual()

    @property
    def physical_position(self) -> float:
        """Where the slider physically is [counts], independent of homing."""
        with self.lock:
            return self._physical

    @property
    def state(self) -> State:
        """Current CiA 402 state."""
        with self.lock:
            return self._state

    @property
    def nmt_state(self) -> str:
        """Current NMT state name."""
        return self.node.nmt.state

    @property
    def statusword(self) -> int:
        """Current statusword 0x6041."""
        with self.lock:
            return self._statusword()

    @property
    def controlword(self) -> int:
        """Last controlword 0x6040 applied."""
        with self.lock:
            return self._controlword

    @property
    def error_code(self) -> int:
        """Error code 0x603F of the latest fault (0 when none)."""
        with self.lock:
            return self._error_code

    @property
    def online(self) -> bool:
        """Whether the drive takes part in bus traffic (booted, not silent, not bus-off)."""
        with self.lock:
            return self._booted and not self._silent and time.monotonic() >= self._off_bus_until

    # ------------------------------------------------------------------------------------
    # Fault injection

    def inject_fault(self, kind: FaultKind, *, code: int = EMCY_CONTINUOUS_OVER_CURRENT,
                     amount: Optional[int] = None, delay: float = 2.0,
                     duration: float = DEFAULT_BUS_OFF_S) -> None:
        """Make the drive misbehave.

        :param kind: what happens (see :class:`FaultKind`).
        :param code: EMCY code for ``EMCY_FAULT``.
        :param amount: displacement [counts] for ``FOLLOWING_ERROR``; default 20 windows.
        :param delay: boot delay [s] for ``SLOW_BOOT`` (applies from the next NMT reset).
        :param duration: time off the bus [s] for ``BUS_ERROR``.
        """
        kind = FaultKind(kind)
        with self.lock:
            if kind is FaultKind.FOLLOWING_ERROR:
                window = self._param(cia402.OD_FOLLOWING_ERROR_WINDOW)
                push = amount if amount is not None else FOLLOWING_ERROR_INJECTION_WINDOWS * max(
                    window, 1)
                self._physical = min(max(self._physical + push, self.stroke[0]), self.stroke[1])
            elif kind is FaultKind.EMCY_FAULT:
                self._enter_fault(code, ERROR_REGISTER_CURRENT)
            elif kind is FaultKind.HEARTBEAT_STOP:
                self._heartbeat_stopped = True
            elif kind is FaultKind.REFUSE_ENABLE:
                self._refuse_enable = True
            elif kind is FaultKind.SLOW_BOOT:
                self.boot_delay = delay
            elif kind is FaultKind.SILENT:
                self._silent = True
            elif kind is FaultKind.BUS_ERROR:
                network = self._network
                self._off_bus_until = time.monotonic() + duration
        if kind is FaultKind.BUS_ERROR and network is not None:
            network.send_raw(bus_off_error_frame())
        LOGGER.info('node %d: injected %s', self.node_id, kind.value)

    def clear_fault(self, kind: FaultKind) -> None:
        """Undo a lasting injection (HEARTBEAT_STOP, REFUSE_ENABLE, SLOW_BOOT, SILENT)."""
        kind = FaultKind(kind)
        with self.lock:
            if kind is FaultKind.HEARTBEAT_STOP:
                self._heartbeat_stopped = False
            elif kind is FaultKind.REFUSE_ENABLE:
                self._refuse_enable = False
            elif kind is FaultKind.SLOW_BOOT:
                self.boot_delay = 0.0
            elif kind is FaultKind.SILENT:
                self._silent = False
            elif kind is FaultKind.BUS_ERROR:
                self._off_bus_until = 0.0

    def power_cycle(self) -> None:
        """Switch the drive off and on: it forgets everything and boots again (boot delay)."""
        with self.lock:
            self._reset(application=True)

    # ------------------------------------------------------------------------------------
    # Network wiring (called by FakeDriveSet)

    def attach(self, network: '_FakeNetwork') -> None:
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
        if self._silent or time.monotonic() < self._off_bus_until:
            return False
        return not (can_id & 0x780 == 0x700 and self._heartbeat_stopped and self._booted)

    def _receiving(self) -> bool:
        return not self._silent and time.monotonic() >= self._off_bus_until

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
            self._reset_application()
        else:
            for index in [i for i in self.node.data_store if 0x1000 <= i < 0x2000]:
                del self.node.data_store[index]
        self._master_heartbeat_seen = None
        self._boot_at = time.monotonic() + self.boot_delay

    def _reset_application(self) -> None:
        self._state = State.NOT_READY_TO_SWITCH_ON
        self._controlword = 0
        self._mode = OperationMode.NO_MODE
        self._target = round(self._physical)
        self._previous_target = self._target
        self._velocity = 0.0
        self._encoder_offset = 0
        self._error_code = 0
        self._error_register = 0
        self._following_error_time = 0.0
        self._following_error = False
        self._limit_active = False
        self._homing_active = False
        self._homing_attained = False
        self._homing_error = False
        self._homing_cycles = 0
        self._refuse_enable = getattr(self, '_refuse_enable', False)
        params: Dict[Tuple[int, int], int] = {}
        for index in (cia402.OD_FOLLOWING_ERROR_WINDOW, cia402.OD_FOLLOWING_ERROR_TIMEOUT,
                      cia402.OD_MAX_PROFILE_VELOCITY, cia402.OD_MAX_ACCELERATION,
                      cia402.OD_QUICK_STOP_DECELERATION, cia402.OD_HOME_OFFSET,
                      cia402.OD_HOMING_METHOD, cia402.OD_HOMING_ACCELERATION,
                      cia402.OD_QUICK_STOP_OPTION_CODE, cia402.OD_PRODUCER_HEARTBEAT_TIME):
            params[(index, 0)] = self.node.object_dictionary[index].default
        for index, sub in ((cia402.OD_SOFTWARE_POSITION_LIMIT, 1),
                           (cia402.OD_SOFTWARE_POSITION_LIMIT, 2),
                           (cia402.OD_HOMING_SPEEDS, 1), (cia402.OD_HOMING_SPEEDS, 2),
                           (cia402.OD_INTERPOLATION_TIME_PERIOD, 1),
                           (cia402.OD_INTERPOLATION_TIME_PERIOD, 2),
                           (cia402.OD_CONSUMER_HEARTBEAT_TIME, 1)):
            params[(index, sub)] = self.node.object_dictionary[index][sub].default
        self._params = params    # one assignment: lock-free readers never see it half built

    def housekeeping(self, now: float) -> None:
        """Boot when due; watch the master's heartbeat (called by the set's thread).

        The checks read plain attributes first and take the lock only to act, so that a busy
        SYNC handler cannot starve this thread (and with it the heartbeats).
        """
        stopping = self._state in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)
        if stopping and now - self._last_step > UNSYNCHRONISED_STEP_S:
            with self.lock:   # no SYNC (master gone): the drive still stops on its own clock
                self._step(min(now - self._last_step, UNSYNCHRONISED_STEP_S))
                self._last_step = now
        lost = False
        if self._boot_due(now) or self._master_silent(now):
            with self.lock:
                if self._boot_due(now):
                    self._boot()
                if self._master_silent(now):
                    lost = True
                    self._master_heartbeat_seen = None
                    self._enter_fault(EMCY_HEARTBEAT_ERROR, ERROR_REGISTER_COMMUNICATION)
        if lost:
            LOGGER.warning('node %d: master heartbeat lost, stopping', self.node_id)

    def _boot_due(self, now: float) -> bool:
        return (not self._booted and self._boot_at is not None and now >= self._boot_at
                and not self._silent)

    def _master_silent(self, now: float) -> bool:
        time_ms = self._params[(cia402.OD_CONSUMER_HEARTBEAT_TIME, 1)] & 0xFFFF
        seen = self._master_heartbeat_seen
        return (self._booted and bool(time_ms) and seen is not None
                and now - seen > time_ms / 1000.0 and self.node.nmt.state == 'OPERATIONAL'
                and self._state not in (State.FAULT, State.FAULT_REACTION_ACTIVE))

    def _boot(self) -> None:
        """Finish initialisation: boot-up message, pre-operational, CiA 402 transitions 0, 1."""
        self._boot_at = None
        self.node.nmt.send_command(_NMT_RESET_NODE)        # state 0: sends the boot-up message
        self._booted = True
        self.node.nmt.send_command(_NMT_PRE_OPERATIONAL)    # 127, heartbeat per 0x1017
        self._state = State.SWITCH_ON_DISABLED              # transitions 0 and 1

    def _start_operational(self) -> None:
        self.node.nmt.send_command(_NMT_START)
        # Take the PDO configuration the master wrote (canopen reads it from our own OD).
        self.node.rpdo.read()
        self.node.tpdo.read()
        self._tpdo_plan = [(pdo_map, pdo_packer(pdo_map))
                           for pdo_map in self.node.tpdo.map.values()
                           if pdo_map.enabled and pdo_map.trans_type is not None
                           and 1 <= pdo_map.trans_type <= 240]
        for pdo_map in self.node.rpdo.map.values():
            if self._on_rpdo not in pdo_map.callbacks:
                pdo_map.add_callback(self._on_rpdo)

    def on_master_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """Heartbeat of a producer this drive consumes (0x1016)."""
        if not self._receiving():
            return
        consumer = self._params[(cia402.OD_CONSUMER_HEARTBEAT_TIME, 1)]
        if can_id == 0x700 + ((consumer >> 16) & 0x7F):
            self._master_heartbeat_seen = time.monotonic()

    # ------------------------------------------------------------------------------------
    # SDO server hooks

    def _on_sdo_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            if not self._receiving() or not self._booted:
                return
        self.node.sdo.on_request(can_id, data, timestamp)

    def _on_sdo_write(self, index: int, subindex: int, od: canopen.objectdictionary.ODVariable,
                      data: bytes) -> None:
        value = od.decode_raw(data)
        with self.lock:
            if (index, subindex) in self._params:
                self._params[(index, subindex)] = value
            if index == cia402.OD_CONTROLWORD:
                self._apply_controlword(value)
            elif index == cia402.OD_MODES_OF_OPERATION:
                self._set_mode(value)
            elif index == cia402.OD_TARGET_POSITION:
                self._target = value

    def _on_sdo_read(self, index: int, subindex: int,
                     od: canopen.objectdictionary.ODVariable) -> Optional[int]:
        with self.lock:
            return self._live_value(index)

    def _live_value(self, index: int) -> Optional[int]:
        if index == cia402.OD_STATUSWORD:
            return self._statusword()
        if index == cia402.OD_POSITION_ACTUAL_VALUE:
            return self._position_actual()
        if index == cia402.OD_VELOCITY_ACTUAL_VALUE:
            return round(self._velocity)
        if index == cia402.OD_FOLLOWING_ERROR_ACTUAL_VALUE:
            return self._target - self._position_actual()
        if index == cia402.OD_MODES_OF_OPERATION_DISPLAY:
            return int(self._mode)
        if index == 0x6062:   # position demand value
            return self._target
        if index == cia402.OD_ERROR_CODE:
            return self._error_code
        if index == cia402.OD_ERROR_REGISTER:
            return self._error_register
        if index == cia402.OD_CONTROLWORD:
            return self._controlword
        return None

    def _set_mode(self, value: int) -> None:
        try:
            self._mode = OperationMode(value)
        except ValueError:
            self._mode = OperationMode.NO_MODE      # unsupported modes: no motion

    def _param(self, index: int, subindex: int = 0) -> int:
        return self._params[(index, subindex)]

    # ------------------------------------------------------------------------------------
    # PDOs and SYNC

    def _on_rpdo(self, pdo_map: canopen.pdo.PdoMap) -> None:
        with self.lock:
            if not self._receiving():
                return
            values = {var.index: var.raw for var in pdo_map.map}
            if pdo_map.trans_type is not None and pdo_map.trans_type <= 240:
                self._rpdo_values.update(values)      # applied at the next SYNC
            else:
                self._apply_rpdo(values)

    def _apply_rpdo(self, values: Mapping[int, int]) -> None:
        if cia402.OD_MODES_OF_OPERATION in values:
            self._set_mode(values[cia402.OD_MODES_OF_OPERATION])
        if cia402.OD_TARGET_POSITION in values:
            self._target = values[cia402.OD_TARGET_POSITION]
        if cia402.OD_CONTROLWORD in values:
            self._apply_controlword(values[cia402.OD_CONTROLWORD])

    def on_sync(self) -> None:
        """SYNC received: apply the RPDOs, step the model one period, send the TPDOs."""
        with self.lock:
            if not self._receiving() or not self._booted \
                    or self.node.nmt.state != 'OPERATIONAL':
                return
            values, self._rpdo_values = self._rpdo_values, {}
            self._apply_rpdo(values)
            self._step(self._interpolation_period())
            self._last_step = time.monotonic()
            self._sync_count += 1
            frames = []
            for pdo_map, packer in self._tpdo_plan:
                if self._sync_count % pdo_map.trans_type:
                    continue
                if packer is not None:
                    layout, indices = packer
                    frames.append((pdo_map.cob_id,
                                   layout.pack(*(self._live_value(i) or 0 for i in indices))))
                else:   # bit-packed mapping: let canopen encode it
                    for var in pdo_map.map:
                        var.raw = self._live_value(var.index) or 0
                    frames.append((pdo_map.cob_id, bytes(pdo_map.data)))
        network = self._network
        for cob_id, data in frames:
            network.send_message(cob_id, data)

    def _interpolation_period(self) -> float:
        value = self._param(cia402.OD_INTERPOLATION_TIME_PERIOD, 1)
        exponent = self._param(cia402.OD_INTERPOLATION_TIME_PERIOD, 2)
        period = value * 10.0 ** exponent
        return period if period > 0 else 0.001

    # ------------------------------------------------------------------------------------
    # CiA 402 state machine

    def _apply_controlword(self, controlword: int) -> None:
        previous, self._controlword = self._controlword, controlword
        transition = cia402.transition_for(self._state, controlword, previous)
        if transition is not None:
            if transition.number in (4, 16) and self._refuse_enable:
                return
            self._take(transition.number, transition.target)
        if self._state is State.OPERATION_ENABLED and self._mode is OperationMode.HOMING:
            starting = controlword & ControlBit.HOMING_START
            if starting and not previous & ControlBit.HOMING_START:
                self._start_homing()
            elif not starting and self._homing_active:
                self._homing_active = False   # homing interrupted

    def _take(self, number: int, target: State) -> None:
        LOGGER.debug('node %d: transition %d %s -> %s', self.node_id, number,
                     self._state.value, target.value)
        if number == 15:
            self._clear_fault()
        if target is State.OPERATION_ENABLED:
            self._target = self._position_actual()      # hold where it stands
            self._previous_target = self._target
            self._following_error_time = 0.0
        elif self._state is State.OPERATION_ENABLED and target is not State.QUICK_STOP_ACTIVE:
            self._velocity = 0.0                         # disabled: the brake holds
        self._state = target

    def _enter_fault(self, code: int, register: int) -> None:
        """Transition 13: fault reaction, EMCY, then FAULT once stopped."""
        self._error_code = code
        self._error_register |= register | ERROR_REGISTER_GENERIC
        self._state = State.FAULT_REACTION_ACTIVE
        self._homing_active = False
        if self._network is not None and self._booted:
            self.node.emcy.send(code, self._error_register)

    def _clear_fault(self) -> None:
        self._error_code = 0
        self._error_register = 0
        self._following_error = False
        self._following_error_time = 0.0
        self._homing_error = False
        if self._network is not None:
            self.node.emcy.reset()

    def _statusword(self) -> int:
        state = self._state
        word = cia402.STATE_STATUSWORD.get(state, 0)
        if state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED,
                     State.QUICK_STOP_ACTIVE):
            word |= StatusBit.VOLTAGE_ENABLED
        word |= StatusBit.REMOTE
        if self._limit_active:
            word |= StatusBit.INTERNAL_LIMIT_ACTIVE
        if self._mode is OperationMode.HOMING:
            if self._homing_attained:
                word |= StatusBit.HOMING_ATTAINED | StatusBit.TARGET_REACHED
            if self._homing_error:
                word |= StatusBit.HOMING_ERROR
        elif self._mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
            if state is State.OPERATION_ENABLED:
                word |= StatusBit.CSP_DRIVE_FOLLOWS_TARGET
            if self._following_error:
                word |= StatusBit.CSP_FOLLOWING_ERROR
        return word

    def _position_actual(self) -> int:
        return round(self._physical) + self._encoder_offset

    # ------------------------------------------------------------------------------------
    # Motion model

    def _step(self, dt: float) -> None:
        state = self._state
        if state is State.OPERATION_ENABLED:
            if self._mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
                self._follow_target(dt)
            elif self._mode is OperationMode.HOMING:
                self._step_homing(dt)
        elif state in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE):
            if self._ramp_down(dt):
                if state is State.QUICK_STOP_ACTIVE:
                    self._take(12, State.SWITCH_ON_DISABLED)
                else:
                    self._take(14, State.FAULT)
        else:
            self._velocity = 0.0

    def _move(self, velocity: float, dt: float) -> None:
        self._velocity = velocity
        self._physical += velocity * dt
        low, high = self.stroke
        if not low <= self._physical <= high:
            self._physical = min(max(self._physical, low), high)
            self._velocity = 0.0

    def _ramp_down(self, dt: float) -> bool:
        """Decelerate on the quick stop ramp; return True once stopped."""
        step = self._param(cia402.OD_QUICK_STOP_DECELERATION) * dt
        velocity = self._velocity
        velocity = math.copysign(max(abs(velocity) - step, 0.0), velocity)
        self._move(velocity, dt)
        return self._velocity == 0.0

    def _follow_target(self, dt: float) -> None:
        low = _signed(self._param(cia402.OD_SOFTWARE_POSITION_LIMIT, 1), 32)
        high = _signed(self._param(cia402.OD_SOFTWARE_POSITION_LIMIT, 2), 32)
        target = min(max(self._target, low), high)
        self._limit_active = target != self._target
        vmax = float(self._param(cia402.OD_MAX_PROFILE_VELOCITY))
        amax = float(self._param(cia402.OD_MAX_ACCELERATION))
        # Feed-forward of the target's own motion plus a braking-limited correction of the
        # error left from the previous cycle (reaches a steadily moving target exactly).
        feed_forward = min(max((target - self._previous_target) / dt, -vmax), vmax)
        error = self._previous_target - (self._physical + self._encoder_offset)
        correction = math.copysign(min(abs(error) / dt, math.sqrt(2.0 * amax * abs(error))),
                                   error)
        wanted = min(max(feed_forward + correction, -vmax), vmax)
        change = min(max(wanted - self._velocity, -amax * dt), amax * dt)
        self._move(self._velocity + change, dt)
        self._previous_target = target
        self._check_following_error(target, dt)

    def _check_following_error(self, target: int, dt: float) -> None:
        window = self._param(cia402.OD_FOLLOWING_ERROR_WINDOW)
        limit_s = self._param(cia402.OD_FOLLOWING_ERROR_TIMEOUT) / 1000.0
        if abs(target - self._position_actual()) > window:
            self._following_error_time += dt
            if self._following_error_time >= limit_s and not self._following_error:
                self._following_error = True
                self._enter_fault(EMCY_FOLLOWING_ERROR, ERROR_REGISTER_PROFILE)
        else:
            self._following_error_time = 0.0

    def _start_homing(self) -> None:
        method = _signed(self._param(cia402.OD_HOMING_METHOD) & 0xFF, 8)
        self._homing_active = True
        self._homing_attained = False
        self._homing_error = method not in (17, 18, 35, 37)
        self._homing_cycles = 0
        if self._homing_error:
            self._homing_active = False

    def _step_homing(self, dt: float) -> None:
        if not self._homing_active:
            self._velocity = 0.0
            return
        method = _signed(self._param(cia402.OD_HOMING_METHOD) & 0xFF, 8)
        self._homing_cycles += 1
        if method in (35, 37):
            if self._homing_cycles >= HOMING_SETTLE_CYCLES:
                self._finish_homing()
            return
        speed = float(self._param(cia402.OD_HOMING_SPEEDS, 1))
        direction = -1.0 if method == 17 else 1.0
        self._move(direction * speed, dt)
        reached = (self._physical <= self.home_switch if direction < 0
                   else self._physical >= self.home_switch)
        if reached:
            self._physical = float(self.home_switch)
            self._finish_homing()
        elif self._velocity == 0.0:
            self._homing_error = True          # hit an end stop without seeing the switch
            self._homing_active = False

    def _finish_homing(self) -> None:
        self._velocity = 0.0
        home_offset = _signed(self._param(cia402.OD_HOME_OFFSET) & 0xFFFFFFFF, 32)
        self._encoder_offset = home_offset - round(self._physical)
        self._target = self._position_actual()
        self._previous_target = self._target
        self._homing_active = False
        self._homing_attained = True


class _PeriodicFrame:
    """A periodic frame (heartbeat) sent by the fake set's housekeeping thread."""

    def __init__(self, network: '_FakeNetwork', can_id: int, data: bytes,
                 period: float) -> None:
        self._network = network
        self.can_id = can_id
        self.data = bytes(data)
        self.period = period
        self.due = time.monotonic()
        self.active = True

    def stop(self) -> None:
        """Stop sending."""
        self.active = False
        self._network.remove_periodic(self)

    def update(self, data: bytes) -> None:
        """Change the payload."""
        self.data = bytes(data)


class _FakeNetwork(canopen.Network):
    """canopen Network whose outgoing frames pass the sending drive's gate."""

    def __init__(self, bus: can.BusABC, gates: Mapping[int, FakeDrive]) -> None:
        super().__init__(bus)
        self._gates = gates
        self._periodic: List[_PeriodicFrame] = []
        self._periodic_lock = threading.Lock()

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        drive = self._gates.get(can_id & 0x7F)
        if drive is not None and not drive.may_send(can_id):
            return
        try:
            super().send_message(can_id, data, remote)
        except can.CanError as exc:
            LOGGER.debug('fake drive send 0x%03X failed: %s', can_id, exc)

    def send_raw(self, msg: can.Message) -> None:
        """Send a frame as is (error frames)."""
        with self.send_lock:
            self.bus.send(msg)

    def send_periodic(self, can_id: int, data: bytes, period: float,
                      remote: bool = False) -> _PeriodicFrame:
        task = _PeriodicFrame(self, can_id, bytes(data or b''), period)
        with self._periodic_lock:
            self._periodic.append(task)
        return task

    def remove_periodic(self, task: _PeriodicFrame) -> None:
        """Forget a stopped periodic frame."""
        with self._periodic_lock:
            if task in self._periodic:
                self._periodic.remove(task)

    def send_due(self, now: float) -> None:
        """Send the periodic frames that are due."""
        with self._periodic_lock:
            due = [task for task in self._periodic if task.active and now >= task.due]
            for task in due:
                task.due = max(task.due + task.period, now)
        for task in due:
            self.send_message(task.can_id, task.data)


class FakeDriveSet:
    """Several fake drives on one bus, with a housekeeping thread.

    :param bus_or_channel: an open python-can bus, or a channel name opened with
        ``interface`` (e.g. ``'vcan0'`` with ``'socketcan'``, any name with ``'virtual'``).
    :param node_ids: node IDs of the drives.
    :param interface: python-can interface used when a channel name is given.
    :param eds: object dictionary file (default: the shipped ``ppm_fake_drive.eds``).
    :param boot_delays: per node ID, time from power-on / reset to boot-up [s].
    :param initial_positions: per node ID, physical position at power-on [counts].
    :param stroke: mechanical stroke of every fake slider [counts].
    """

    def __init__(self, bus_or_channel: Union[can.BusABC, str], node_ids: Iterable[int],
                 interface: str = 'virtual', eds: Optional[str] = None,
                 boot_delays: Optional[Mapping[int, float]] = None,
                 initial_positions: Optional[Mapping[int, int]] = None,
                 stroke: Tuple[int, int] = DEFAULT_STROKE_COUNTS) -> None:
        ids = list(node_ids)
        if not ids or len(set(ids)) != len(ids):
            raise ServoConfigError(f'node IDs must be unique and not empty, got {ids}')
        eds_path = eds or str(find_config(DEFAULT_EDS) or DEFAULT_EDS)
        boot_delays = boot_delays or {}
        initial_positions = initial_positions or {}
        self.drives: Dict[int, FakeDrive] = {
            node_id: FakeDrive(node_id, eds_path, initial_positions.get(node_id, 0), stroke,
                               boot_delay=boot_delays.get(node_id, 0.0))
            for node_id in ids}
        if isinstance(bus_or_channel, can.BusABC):
            bus, self._own_bus = bus_or_channel, False
        else:
            bus, self._own_bus = open_bus(interface, bus_or_channel, 1_000_000), True
        self.network = _FakeNetwork(bus, self.drives)
        self.network.NOTIFIER_CYCLE = HOUSEKEEPING_PERIOD_S * 20
        for drive in self.drives.values():
            drive.attach(self.network)
        self.network.subscribe(0x080, self._on_sync)
        for can_id in range(0x701, 0x780):
            if can_id - 0x700 not in self.drives:
                self.network.subscribe(can_id, self._on_heartbeat)
        self.network.connect()
        self._stop = threading.Event()
        self._schedule: List[Tuple[float, int, FaultKind, dict]] = []
        self._schedule_lock = threading.Lock()
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._housekeeping, name='ppm-fake-drives',
                                        daemon=True)
        self._thread.start()

    def __getitem__(self, node_id: int) -> FakeDrive:
        return self.drives[node_id]

    def __iter__(self) -> Iterator[FakeDrive]:
        return iter(self.drives.values())

    def __enter__(self) -> 'FakeDriveSet':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def inject_fault(self, node_id: int, kind: FaultKind, **kwargs: object) -> None:
        """Inject a fault into one drive now (see :meth:`FakeDrive.inject_fault`)."""
        self.drives[node_id].inject_fault(kind, **kwargs)

    def schedule_fault(self, at: float, node_id: int, kind: FaultKind,
                       **kwargs: object) -> None:
        """Inject a fault ``at`` seconds after this set started."""
        if node_id not in self.drives:
            raise ServoConfigError(f'no fake drive with node ID {node_id}')
        with self._schedule_lock:
            self._schedule.append((self._started + at, node_id, FaultKind(kind), kwargs))

    def wait_booted(self, timeout: float) -> bool:
        """Wait until every drive has sent its boot-up message; return whether they did."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(drive._booted for drive in self.drives.values()):
                return True
            time.sleep(HOUSEKEEPING_PERIOD_S)
        return False

    def close(self) -> None:
        """Stop the drives and release the bus (if the set opened it)."""
        self._stop.set()
        self._thread.join(2.0)
        if self.network.notifier is not None:
            self.network.notifier.stop(1.0)
        if self._own_bus:
            self.network.bus.shutdown()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        for drive in self.drives.values():
            drive.on_sync()

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        for drive in self.drives.values():
            drive.on_master_heartbeat(can_id, data, timestamp)

    def _housekeeping(self) -> None:
        while not self._stop.wait(HOUSEKEEPING_PERIOD_S):
            try:
                self._tick()
            except Exception:   # noqa: B902 - the fakes must outlive a bad tick
                LOGGER.exception('fake drive housekeeping failed')

    def _tick(self) -> None:
        now = time.monotonic()
        self.network.send_due(now)
        for drive in self.drives.values():
            drive.housekeeping(now)
        with self._schedule_lock:
            due = [entry for entry in self._schedule if entry[0] <= now]
            self._schedule = [entry for entry in self._schedule if entry[0] > now]
        for _, node_id, kind, kwargs in due:
            self.drives[node_id].inject_fault(kind, **kwargs)
