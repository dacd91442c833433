"""Master side of one CiA 402 drive: its canopen RemoteNode, SDO access, what is known of it.

:class:`AxisDrive` holds what the master knows about one drive (latest statusword, position,
heartbeat, EMCY) and what it commands (controlword, target).  The fields are guarded by the
lock of the owning :class:`~ppm_driver.servo.system.DriveSystem`; the SDO methods here use the
drive's own ``sdo_lock`` because canopen's SDO client is not safe for concurrent requests.
Every SDO failure becomes a :class:`~ppm_driver.servo.errors.DriveError` that names the drive
and the object (and the EDS file, when the object is missing there or a value does not fit).
"""

import collections
import enum
import struct
import threading
from dataclasses import dataclass
from typing import Deque, Dict, Optional, Tuple

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from ppm_driver import cia402
from ppm_driver.cia402.profile import OperationMode, State
from ppm_driver.servo.config import AxisConfig, ServoConfig
from ppm_driver.servo.cycle.table import CycleTable
from ppm_driver.servo.drive.probe import probe_drive
from ppm_driver.servo.errors import BusError, DriveError, DriveObjectError, DriveTimeoutError
from ppm_driver.cia402.emcy import format_emcy
from ppm_driver.cia402.pdo import PdoPacker
from ppm_driver.servo.scaling import AxisScaling
from ppm_driver.servo.status import AxisStatus, DriveProbe, FaultCause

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

#: TPDO1 positions kept per drive with the SYNC they answer (for cycle-aligned feedback).
FEEDBACK_HISTORY = 64

#: NMT states as canopen reports them.
NMT_OPERATIONAL = 'OPERATIONAL'
NMT_PRE_OPERATIONAL = 'PRE-OPERATIONAL'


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

    def __init__(self, axis: AxisConfig, config: ServoConfig, node: canopen.RemoteNode,
                 eds: str) -> None:
        self.axis = axis
        self.scaling: AxisScaling = axis.scaling
        self.node = node
        self.eds = eds
        self.sdo_lock = threading.Lock()
        node.sdo.RESPONSE_TIMEOUT = config.timeouts.sdo
        self._sdo_timeout = config.timeouts.sdo
        # The cycle's table: this drive's RPDO1 frame is written into its slot on every
        # change of controlword, target or phase (see attach_cycle).
        self._table: Optional[CycleTable] = None
        self._slot = 0
        self._controlword = cia402.Command.DISABLE_VOLTAGE.controlword
        self._target_counts = 0
        self._generation = 0              # of the immediate target (see cycle.table)
        self.rpdo1_packer: Optional[PdoPacker] = None   # set when the PDOs are mapped
        # Bring-up.
        self._phase = Phase.ABSENT
        self.booted = False               # boot-up message seen since the last NMT reset
        self.nmt_state: Optional[str] = None
        self.last_heartbeat: Optional[float] = None    # time.monotonic() [s]
        self.heartbeats = 0               # heartbeats (and boot-ups) received so far
        self.heartbeat_ok = False
        self.skipped_objects: Dict[Tuple[int, int], str] = {}   # optional, not written: why
        # Feedback (latest TPDOs).
        self.statusword: Optional[int] = None
        self.state = State.UNKNOWN
        self.position_counts: Optional[int] = None
        # (number of the SYNC a TPDO1 answered, its position [counts]) of the last cycles.
        self.positions_by_sync: Deque[Tuple[int, int]] = collections.deque(
            maxlen=FEEDBACK_HISTORY)
        self.velocity_counts: Optional[float] = None   # counts/s
        self.last_tpdo: Optional[float] = None         # time.monotonic() [s]
        self.pdo_ok = True
        self.last_emcy: Optional[EmcyRecord] = None
        self.warning: Optional[str] = None   # active EMCY that is not a fault
        # A TPDO is compared with the targets of the SYNCs after this one only (enable).
        self.targets_after_sync = 0
        self.following_error_count = 0    # consecutive TPDOs beyond the master's limit
        self.mode = OperationMode.CYCLIC_SYNCHRONOUS_POSITION
        self.expect_enabled = False       # a drop out of OPERATION ENABLED is then a fault
        self.homed = False
        self.fault: Optional[str] = None
        self.fault_cause: Optional[FaultCause] = None
        # Setpoint bookkeeping for the step check [m], [s].
        self.last_setpoint: Optional[float] = None
        self.last_setpoint_time: Optional[float] = None
        self.last_setpoint_sync: Optional[int] = None   # SYNC it was queued for (or None)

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
    # Command: sent in RPDO1 after every SYNC while the phase is in EXCHANGING

    def attach_cycle(self, table: CycleTable, slot: int) -> None:
        """Write this drive's RPDO1 into ``slot`` of the cycle's table from now on."""
        self._table, self._slot = table, slot
        self._publish()

    @property
    def controlword(self) -> int:
        """Controlword 0x6040 sent in RPDO1."""
        return self._controlword

    @controlword.setter
    def controlword(self, value: int) -> None:
        self._controlword = value
        self._publish()

    @property
    def target_counts(self) -> int:
        """Target position 0x607A [counts] sent in RPDO1."""
        return self._target_counts

    @target_counts.setter
    def target_counts(self, value: int) -> None:
        """Set an immediate target: sent from the next cycle on; queued targets are dropped."""
        self._target_counts = value
        self._generation += 1
        self._publish()

    def queue_target(self, sync_number: int, value: int) -> bool:
        """Queue target ``value`` [counts] for SYNC ``sync_number``; False if it cannot be.

        Queued targets need the position of the target in RPDO1 (a byte-aligned mapping).
        """
        table = self._table
        if table is None or self._target_offset() < 0:
            return False
        table.queue_target(self._slot, sync_number, value, self._generation)
        return True

    @property
    def phase(self) -> Phase:
        """Where the master is with this drive's bring-up (RPDO1 only in EXCHANGING)."""
        return self._phase

    @phase.setter
    def phase(self, value: Phase) -> None:
        self._phase = value
        self._publish()

    def _publish(self) -> None:
        """Write the RPDO1 frame into the cycle's table (called with the system lock held)."""
        table = self._table
        if table is None:
            return
        send = self._phase in EXCHANGING
        cob_id, data = (self._rpdo1_frame() if send else (0, b''))
        table.write_slot(self._slot, cob_id, data, self._target_counts, self._generation,
                         self._target_offset(), send)

    def _target_offset(self) -> int:
        """Return the byte offset of the target position in RPDO1's data (-1: unknown)."""
        if self.rpdo1_packer is None:
            return -1
        layout, indices = self.rpdo1_packer
        if cia402.OD_TARGET_POSITION not in indices:
            return -1
        fields = layout.format.lstrip('<')
        position = indices.index(cia402.OD_TARGET_POSITION)
        if fields[position] not in 'iIlL' or struct.calcsize('<' + fields[position]) != 4:
            return -1
        return struct.calcsize('<' + fields[:position])

    def _rpdo1_frame(self) -> Tuple[int, bytes]:
        """Return COB-ID and data of RPDO1: controlword + target position."""
        rpdo = self.node.rpdo[1]
        values = {cia402.OD_CONTROLWORD: self._controlword,
                  cia402.OD_TARGET_POSITION: self._target_counts}
        if self.rpdo1_packer is not None:
            layout, indices = self.rpdo1_packer
            return rpdo.cob_id, layout.pack(*(values[i] for i in indices))
        for index, value in values.items():   # bit-packed mapping: canopen encodes it
            rpdo[index].raw = value
        return rpdo.cob_id, bytes(rpdo.data)

    # ------------------------------------------------------------------------------------
    # SDO access with clear errors

    def sdo_read(self, index: int, subindex: int = 0) -> int:
        """Read an object by SDO; DriveTimeoutError, DriveObjectError or BusError on failure."""
        with self.sdo_lock:
            entry = self._entry(index, subindex)
            try:
                return entry.raw
            except SdoCommunicationError as exc:
                raise self._timeout('reading', index, subindex, exc) from exc
            except SdoAbortedError as exc:
                raise self._aborted('read', index, subindex, exc) from exc
            except (can.CanError, OSError) as exc:
                raise BusError(f'{self.label()}: SDO read of 0x{index:04X}:{subindex:02X} '
                               f'not sent: {exc}') from exc

    def sdo_write(self, index: int, subindex: int, value: int) -> None:
        """Write an object by SDO; DriveTimeoutError, DriveObjectError or BusError on failure."""
        with self.sdo_lock:
            entry = self._entry(index, subindex)
            try:
                entry.raw = value
            except SdoCommunicationError as exc:
                raise self._timeout('writing', index, subindex, exc) from exc
            except SdoAbortedError as exc:
                raise self._aborted(f'write of {value} to', index, subindex, exc) from exc
            except (can.CanError, OSError) as exc:
                raise BusError(f'{self.label()}: SDO write of 0x{index:04X}:{subindex:02X} '
                               f'not sent: {exc}') from exc
            except (ValueError, TypeError, OverflowError, struct.error) as exc:
                raise DriveObjectError(
                    f'{self.label()}: value {value} does not fit 0x{index:04X}:{subindex:02X} '
                    f'({entry.od.name}) as the EDS {self.eds} types it ({exc})',
                    node_id=self.node_id, axis=self.name, index=index,
                    subindex=subindex) from exc

    def in_eds(self, index: int, subindex: int = 0) -> bool:
        """Return whether the master's EDS describes the object."""
        try:
            self._entry(index, subindex)
        except DriveObjectError:
            return False
        return True

    def _entry(self, index: int, subindex: int) -> canopen.sdo.SdoVariable:
        try:
            entry = self.node.sdo[index]
            if subindex or not isinstance(entry, canopen.sdo.SdoVariable):
                entry = entry[subindex]
        except KeyError:
            raise DriveObjectError(
                f'{self.label()}: object 0x{index:04X}:{subindex:02X} is not in the EDS '
                f'{self.eds}', node_id=self.node_id, axis=self.name, index=index,
                subindex=subindex) from None
        return entry

    def _timeout(self, doing: str, index: int, subindex: int,
                 exc: Exception) -> DriveTimeoutError:
        return DriveTimeoutError(
            f'{self.label()}: no SDO response {doing} 0x{index:04X}:{subindex:02X} within '
            f'{self._sdo_timeout:g} s ({exc})', node_id=self.node_id, axis=self.name)

    def _aborted(self, doing: str, index: int, subindex: int,
                 exc: SdoAbortedError) -> DriveObjectError:
        return DriveObjectError(
            f'{self.label()}: the drive refused the SDO {doing} 0x{index:04X}:{subindex:02X}: '
            f'abort 0x{exc.code:08X} ({describe_abort(exc)})', node_id=self.node_id,
            axis=self.name, index=index, subindex=subindex, abort_code=exc.code)

    def probe(self) -> DriveProbe:
        """Read state, mode, position, error code and units by SDO (see :mod:`.probe`)."""
        return probe_drive(self)

    def check_device_type(self) -> None:
        """Read 0x1000 and refuse a device that is not a CiA 402 drive."""
        device_type = self.sdo_read(cia402.OD_DEVICE_TYPE)
        if device_type & 0xFFFF != cia402.DEVICE_PROFILE_402:
            raise DriveError(f'{self.label()}: device type 0x{device_type:08X} is not a '
                             f'CiA 402 drive', node_id=self.node_id, axis=self.name)

    # ------------------------------------------------------------------------------------
    # Feedback decoding (called with the system lock held)

    def status(self, fault_cause: Optional[FaultCause]) -> AxisStatus:
        """Return a snapshot of what is known (called with the system lock held)."""
        emcy = self.last_emcy
        return AxisStatus(
            name=self.name, node_id=self.node_id, phase=self.phase.value,
            nmt_state=self.nmt_state, state=self.state.value, statusword=self.statusword,
            mode=int(self.mode), enabled=self.expect_enabled, homed=self.homed,
            heartbeat_ok=self.heartbeat_ok, fault=self.fault,
            last_emcy=format_emcy(emcy.code, emcy.register) if emcy else None,
            last_emcy_code=emcy.code if emcy else None,
            position=self.position(), velocity=self.velocity(), fault_cause=fault_cause,
            warning=self.warning)

    def position(self) -> Optional[float]:
        """Latest position actual value [m], None before the first TPDO."""
        if self.position_counts is None:
            return None
        return self.scaling.counts_to_position(self.position_counts)

    def forget_home(self) -> None:
        """Not homed (reset, reboot, a new homing): positions in the drive's counts again.

        Drops the home offset the master applies for a drive without 0x607C (see
        :meth:`~ppm_driver.servo.drive.state_walk.StateWalker.apply_home_offset`).  Call with
        the system lock held.
        """
        self.homed = False
        self.scaling = self.axis.scaling

    def hold_position(self) -> None:
        """Make the commanded target the actual position (called with the lock held).

        The following error check then forgets the targets of the SYNCs sent so far.
        """
        if self.position_counts is not None:
            self.target_counts = self.position_counts
        if self._table is not None:
            self.targets_after_sync = self._table.syncs_sent
        self.following_error_count = 0
        self.last_setpoint = self.position()
        self.last_setpoint_time = None
        self.last_setpoint_sync = None

    def record_position(self, timestamp: Optional[float]) -> None:
        """Keep the position of a TPDO1 received at ``timestamp`` with the SYNC it answers."""
        table = self._table
        number = None if table is None else table.sync_at(timestamp)
        if number is not None and self.position_counts is not None:
            self.positions_by_sync.append((number, self.position_counts))

    def position_at(self, sync_number: int) -> Optional[float]:
        """Position [m] of the TPDO1 answering SYNC ``sync_number``.

        When that TPDO has not come yet, the last one before it, moved on by the targets
        applied since (as if the drive kept its following error); the latest position when
        none is that old (or none is matched to its SYNC).
        """
        for number, counts in reversed(self.positions_by_sync):
            if number <= sync_number:
                if number < sync_number and self._table is not None:
                    counts += self._table.target_change(self._slot, number, sync_number)
                return self.scaling.counts_to_position(counts)
        return self.position()

    def targets_at(self, timestamp: Optional[float], lag_cycles: int) -> Tuple[int, ...]:
        """Return the targets [counts] a TPDO received at ``timestamp`` (time.time()) answers.

        The target applied at the last SYNC sent at or before ``timestamp`` (matched by its
        SYNC, whenever the TPDO is processed) and those of the ``lag_cycles`` SYNCs before
        it; every recent target when no SYNC fits (e.g. a timestamp on another clock).
        """
        if self._table is None:
            return ()
        return self._table.targets_at(self._slot, timestamp, lag_cycles,
                                      self.targets_after_sync)

    def velocity(self) -> Optional[float]:
        """Latest velocity actual value [m/s], None before the first TPDO2."""
        if self.velocity_counts is None:
            return None
        return self.scaling.counts_to_velocity(self.velocity_counts)


def describe_abort(exc: SdoAbortedError) -> str:
    """Return canopen's description of an SDO abort code, e.g. 'Object does not exist...'."""
    return SdoAbortedError.CODES.get(exc.code, 'unknown abort code')
