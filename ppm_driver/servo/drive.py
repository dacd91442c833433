"""Master side of one CiA 402 drive: its canopen RemoteNode, SDO configuration, PDO layout.

:class:`AxisDrive` holds what the master knows about one drive (latest statusword, position,
heartbeat, EMCY) and what it commands (controlword, target).  The fields are guarded by the
lock of the owning :class:`~ppm_driver.servo.system.DriveSystem`; the SDO methods here use the
drive's own ``sdo_lock`` because canopen's SDO client is not safe for concurrent requests.
"""

import collections
import enum
import struct
import threading
from dataclasses import dataclass
from typing import Optional, Tuple

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from ppm_driver.servo import cia402
from ppm_driver.servo.cia402 import OperationMode, State
from ppm_driver.servo.config import AxisConfig, ServoConfig
from ppm_driver.servo.errors import DriveError, DriveTimeoutError
from ppm_driver.servo.scaling import AxisScaling

# Predefined connection set (CiA 301): COB-ID = function code + node ID.
COB_NMT = 0x000
COB_SYNC = 0x080
COB_EMCY = 0x080
COB_TPDO1 = 0x180
COB_RPDO1 = 0x200
COB_TPDO2 = 0x280
COB_SDO_TX = 0x580      # server -> client (drive answers)
COB_SDO_RX = 0x600      # client -> server (master asks)
COB_HEARTBEAT = 0x700

#: PDO transmission type 1: synchronous, every SYNC (CiA 301).
TRANSMISSION_SYNCHRONOUS = 1

#: Cycles of RPDO targets kept for the following error check.
SENT_TARGET_HISTORY = 32

#: NMT states as canopen reports them.
NMT_OPERATIONAL = 'OPERATIONAL'


#: A struct packing a PDO's variables and the object indices they come from, in order.
PdoPacker = Tuple[struct.Struct, Tuple[int, ...]]


def pdo_packer(pdo_map: canopen.pdo.PdoMap) -> Optional[PdoPacker]:
    """Return a struct for the map's byte-aligned variables (from canopen's mapping), or None.

    The cyclic paths pack PDOs with it instead of setting each variable through canopen,
    which costs several times more per frame; the mapping itself stays canopen's.
    """
    formats, indices = [], []
    for var in pdo_map.map:
        layout = var.od.STRUCT_TYPES.get(var.od.data_type)
        if not isinstance(layout, struct.Struct) or var.length != layout.size * 8:
            return None
        formats.append(layout.format.lstrip('<'))
        indices.append(var.index)
    return struct.Struct('<' + ''.join(formats)), tuple(indices)


class Phase(enum.Enum):
    """Where the master is with a drive's bring-up."""

    ABSENT = 'absent'              # no boot-up seen (yet): picked up when it boots
    BOOTING = 'booting'            # NMT reset sent, waiting for the boot-up message
    CONFIGURING = 'configuring'    # SDO configuration and NMT start in progress
    STARTING = 'starting'          # NMT operational, PDOs exchanged, going to SWITCHED ON
    READY = 'ready'                # configured: NMT operational, PDOs every cycle


#: Phases in which the drive exchanges PDOs and is supervised.
EXCHANGING = (Phase.STARTING, Phase.READY)


@dataclass(frozen=True)
class EmcyRecord:
    """An emergency message as received: code, error register, vendor bytes, time [s]."""

    code: int
    register: int
    data: bytes
    monotonic_time: float


class AxisDrive:
    """What the master knows about, and commands to, one drive on the bus."""

    def __init__(self, axis: AxisConfig, config: ServoConfig, node: canopen.RemoteNode) -> None:
        self.axis = axis
        self.scaling: AxisScaling = axis.scaling
        self.node = node
        self.sdo_lock = threading.Lock()
        node.sdo.RESPONSE_TIMEOUT = config.timeouts.sdo
        self._config = config
        # Bring-up.
        self.phase = Phase.ABSENT
        self.booted = False               # boot-up message seen since the last NMT reset
        self.nmt_state: Optional[str] = None
        self.last_heartbeat: Optional[float] = None    # time.monotonic() [s]
        self.heartbeat_ok = False
        # Feedback (latest TPDOs).
        self.statusword: Optional[int] = None
        self.state = State.UNKNOWN
        self.position_counts: Optional[int] = None
        self.velocity_counts: Optional[int] = None
        self.last_tpdo: Optional[float] = None         # time.monotonic() [s]
        self.pdo_ok = True
        self.last_emcy: Optional[EmcyRecord] = None
        # Command (sent in RPDO1 every cycle while phase is READY).
        self.controlword = cia402.Command.DISABLE_VOLTAGE.controlword
        self.target_counts = 0
        # (time.time() of the SYNC, target [counts] sent just before it) of the last cycles:
        # a TPDO is compared with the target of the SYNC it answers, found by its timestamp.
        self.sent_targets: 'collections.deque[Tuple[float, int]]' = collections.deque(
            maxlen=SENT_TARGET_HISTORY)
        self.rpdo1_packer: Optional[PdoPacker] = None   # set when the PDOs are mapped
        self.following_error_count = 0    # consecutive TPDOs beyond the master's limit
        self.mode = OperationMode.CYCLIC_SYNCHRONOUS_POSITION
        self.expect_enabled = False       # a drop out of OPERATION ENABLED is then a fault
        self.homed = False
        self.fault: Optional[str] = None
        # Setpoint bookkeeping for the step check [m], [s].
        self.last_setpoint: Optional[float] = None
        self.last_setpoint_time: Optional[float] = None

    @property
    def name(self) -> str:
        """Axis name."""
        return self.axis.name

    @property
    def node_id(self) -> int:
        """Return the CANopen node ID."""
        return self.axis.node_id

    def label(self) -> str:
        """``'y1 (node 1)'`` for messages."""
        return f'{self.axis.name} (node {self.axis.node_id})'

    # ------------------------------------------------------------------------------------
    # SDO access with clear errors

    def sdo_read(self, index: int, subindex: int = 0) -> int:
        """Read an object by SDO; DriveTimeoutError / DriveError on failure."""
        with self.sdo_lock:
            try:
                entry = self.node.sdo[index]
                if subindex or not isinstance(entry, canopen.sdo.SdoVariable):
                    entry = entry[subindex]
                return entry.raw
            except SdoCommunicationError as exc:
                raise DriveTimeoutError(
                    f'{self.label()}: no SDO response reading 0x{index:04X}:{subindex:02X} '
                    f'within {self._config.timeouts.sdo} s ({exc})',
                    node_id=self.node_id, axis=self.name) from exc
            except SdoAbortedError as exc:
                raise DriveError(f'{self.label()}: SDO read 0x{index:04X}:{subindex:02X} '
                                 f'aborted: {exc}', node_id=self.node_id, axis=self.name) from exc

    def sdo_write(self, index: int, subindex: int, value: int) -> None:
        """Write an object by SDO; DriveTimeoutError / DriveError on failure."""
        with self.sdo_lock:
            try:
                entry = self.node.sdo[index]
                if subindex or not isinstance(entry, canopen.sdo.SdoVariable):
                    entry = entry[subindex]
                entry.raw = value
            except SdoCommunicationError as exc:
                raise DriveTimeoutError(
                    f'{self.label()}: no SDO response writing 0x{index:04X}:{subindex:02X} '
                    f'within {self._config.timeouts.sdo} s ({exc})',
                    node_id=self.node_id, axis=self.name) from exc
            except SdoAbortedError as exc:
                raise DriveError(f'{self.label()}: SDO write 0x{index:04X}:{subindex:02X} = '
                                 f'{value} aborted: {exc}',
                                 node_id=self.node_id, axis=self.name) from exc

    # ------------------------------------------------------------------------------------
    # Configuration (drive in NMT pre-operational)

    def parameter_writes(self) -> Tuple[Tuple[int, int, int], ...]:
        """Return the (index, subindex, value) SDO writes of the configuration, in order.

        Positions, speeds and accelerations are converted from the axis config here, through
        :class:`~ppm_driver.servo.scaling.AxisScaling` only.
        """
        axis, config, scale = self.axis, self._config, self.scaling
        low = scale.position_to_counts(axis.lower_limit)
        high = scale.position_to_counts(axis.upper_limit)
        consumer_ms = round(config.drive_consumer_timeout * 1000)
        cycle_ms = round(config.cycle_time * 1000)
        if abs(cycle_ms - config.cycle_time * 1000) > 1e-9 or cycle_ms > 255:
            period_value, period_index = round(config.cycle_time * 1e4), -4   # 100 us units
        else:
            period_value, period_index = cycle_ms, -3
        return (
            (cia402.OD_PRODUCER_HEARTBEAT_TIME, 0, round(config.heartbeat_period * 1000)),
            (cia402.OD_CONSUMER_HEARTBEAT_TIME, 1, (config.master_node_id << 16) | consumer_ms),
            (cia402.OD_MODES_OF_OPERATION, 0, int(OperationMode.CYCLIC_SYNCHRONOUS_POSITION)),
            (cia402.OD_INTERPOLATION_TIME_PERIOD, 1, period_value),
            (cia402.OD_INTERPOLATION_TIME_PERIOD, 2, period_index),
            (cia402.OD_SOFTWARE_POSITION_LIMIT, 1, min(low, high)),
            (cia402.OD_SOFTWARE_POSITION_LIMIT, 2, max(low, high)),
            (cia402.OD_HOME_OFFSET, 0, scale.position_to_counts(axis.homing_offset)),
            (cia402.OD_HOMING_METHOD, 0, axis.homing_method),
            (cia402.OD_HOMING_SPEEDS, 1, scale.magnitude_to_counts(axis.homing_speed)),
            (cia402.OD_HOMING_SPEEDS, 2, max(1, scale.magnitude_to_counts(
                axis.homing_speed / 10))),
            (cia402.OD_HOMING_ACCELERATION, 0,
             scale.magnitude_to_counts(axis.homing_acceleration)),
            (cia402.OD_MAX_PROFILE_VELOCITY, 0, scale.magnitude_to_counts(axis.max_velocity)),
            (cia402.OD_MAX_ACCELERATION, 0, scale.magnitude_to_counts(axis.max_acceleration)),
            (cia402.OD_QUICK_STOP_OPTION_CODE, 0, cia402.QUICK_STOP_OPTION_RAMP_THEN_DISABLE),
            (cia402.OD_QUICK_STOP_DECELERATION, 0,
             scale.magnitude_to_counts(axis.quick_stop_deceleration)),
            (cia402.OD_FOLLOWING_ERROR_WINDOW, 0,
             scale.magnitude_to_counts(axis.following_error_limit)),
            (cia402.OD_FOLLOWING_ERROR_TIMEOUT, 0, round(axis.following_error_timeout * 1000)),
        )

    def check_device_type(self) -> None:
        """Read 0x1000 and refuse a device that is not a CiA 402 drive."""
        device_type = self.sdo_read(cia402.OD_DEVICE_TYPE)
        if device_type & 0xFFFF != cia402.DEVICE_PROFILE_402:
            raise DriveError(f'{self.label()}: device type 0x{device_type:08X} is not a '
                             f'CiA 402 drive', node_id=self.node_id, axis=self.name)

    def write_parameters(self) -> None:
        """Download the drive parameters (heartbeat, mode, limits, homing, windows) by SDO."""
        for index, subindex, value in self.parameter_writes():
            self.sdo_write(index, subindex, value)

    def configure_pdos(self, velocity_pdo: bool) -> None:
        """Map the PDOs (all synchronous, transmission type 1) and disable the others.

        RPDO1 = controlword + target position; TPDO1 = statusword + position actual value;
        TPDO2 = velocity actual value (if ``velocity_pdo``).
        """
        with self.sdo_lock:
            try:
                self._configure_pdos(velocity_pdo)
            except SdoCommunicationError as exc:
                raise DriveTimeoutError(f'{self.label()}: no SDO response while mapping PDOs '
                                        f'({exc})', node_id=self.node_id, axis=self.name) from exc
            except SdoAbortedError as exc:
                raise DriveError(f'{self.label()}: PDO mapping refused: {exc}',
                                 node_id=self.node_id, axis=self.name) from exc

    def _configure_pdos(self, velocity_pdo: bool) -> None:
        layout = {
            ('rpdo', 1): (COB_RPDO1, (cia402.OD_CONTROLWORD, cia402.OD_TARGET_POSITION)),
            ('tpdo', 1): (COB_TPDO1, (cia402.OD_STATUSWORD, cia402.OD_POSITION_ACTUAL_VALUE)),
        }
        if velocity_pdo:
            layout[('tpdo', 2)] = (COB_TPDO2, (cia402.OD_VELOCITY_ACTUAL_VALUE,))
        for kind in ('rpdo', 'tpdo'):
            maps = getattr(self.node, kind)
            for number, pdo_map in maps.map.items():
                pdo_map.clear()
                if (kind, number) in layout:
                    base, indices = layout[(kind, number)]
                    for index in indices:
                        pdo_map.add_variable(index)
                    pdo_map.cob_id = base + self.node_id
                    pdo_map.trans_type = TRANSMISSION_SYNCHRONOUS
                    pdo_map.enabled = True
                else:
                    pdo_map.cob_id = pdo_map.predefined_cob_id
                    pdo_map.enabled = False
                pdo_map.save()
        self.rpdo1_packer = pdo_packer(self.node.rpdo[1])

    # ------------------------------------------------------------------------------------
    # Feedback decoding (called with the system lock held)

    def position(self) -> Optional[float]:
        """Latest position actual value [m], None before the first TPDO."""
        if self.position_counts is None:
            return None
        return self.scaling.counts_to_position(self.position_counts)

    def target_at(self, timestamp: Optional[float]) -> Optional[int]:
        """Return the target [counts] of the last SYNC sent before ``timestamp`` (time.time()).

        None when no cycle fits (e.g. a timestamp on another clock): the caller then compares
        with every recent target.
        """
        if timestamp is None:
            return None
        for sync_time, target in reversed(list(self.sent_targets)):   # list(): a snapshot
            if sync_time <= timestamp:
                return target
        return None

    def velocity(self) -> Optional[float]:
        """Latest velocity actual value [m/s], None before the first TPDO2."""
        if self.velocity_counts is None:
            return None
        return self.scaling.counts_to_velocity(self.velocity_counts)
