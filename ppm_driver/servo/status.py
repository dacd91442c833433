"""Snapshots of the drive system for its users: per axis, for the whole bus, and SDO probes.

:class:`FaultCause` says, per axis, why it is stopped, so that a user interface can tell a
drive that is itself faulty (or a bus that is gone, which concerns every drive) from a drive
that is healthy but stopped because another one faulted.
"""

import enum
from dataclasses import dataclass
from typing import Optional, Tuple


class FaultCause(enum.Enum):
    """Why an axis is stopped by a latched fault (``AxisStatus.fault_cause``)."""

    DRIVE_FAULT = 'drive_fault'            # the drive is in FAULT (its EMCY in the message)
    EMCY = 'emcy'                          # an EMCY code listed in latched_emcy_codes
    FOLLOWING_ERROR = 'following_error'    # drive-reported or the master's own check
    HEARTBEAT_LOST = 'heartbeat_lost'      # no heartbeat for heartbeat_loss_periods
    PDO_TIMEOUT = 'pdo_timeout'            # no TPDO while SYNC runs
    STATE_LOST = 'state_lost'              # left OPERATION ENABLED or stopped following
    NMT_STATE = 'nmt_state'                # left NMT OPERATIONAL
    REBOOT = 'reboot'                      # boot-up message while configured
    ENABLE_FAILED = 'enable_failed'        # did not enable (safe torque off, local, mode)
    HOMING_FAILED = 'homing_failed'
    BUS_OFF = 'bus_off'                    # bus-off or error-passive controller: all axes
    BUS_LOST = 'bus_lost'                  # sending or receiving failed: all axes
    SECOND_MASTER = 'second_master'        # another CANopen master on the bus: all axes
    INTERNAL = 'internal'                  # an unexpected error inside the servo layer
    STOPPED = 'stopped'                    # this axis is healthy; another fault stopped it

    @property
    def concerns_every_axis(self) -> bool:
        """Whether this cause is a problem of every axis (the bus, the master itself)."""
        return self in (FaultCause.BUS_OFF, FaultCause.BUS_LOST, FaultCause.SECOND_MASTER,
                        FaultCause.INTERNAL)


@dataclass(frozen=True)
class AxisStatus:
    """Snapshot of one axis.  Position [m], velocity [m/s]; None before the first TPDO."""

    name: str
    node_id: int
    phase: str                  # bring-up: absent, booting, configuring, starting, ready
    nmt_state: Optional[str]
    state: str                  # CiA 402 state name, e.g. 'OPERATION ENABLED'
    statusword: Optional[int]
    mode: int                   # commanded mode of operation (6 homing, 8 CSP)
    enabled: bool
    homed: bool
    heartbeat_ok: bool
    fault: Optional[str]        # this axis's own latched fault, or its bring-up failure
    last_emcy: Optional[str]    # latest emergency since the last error reset, decoded
    last_emcy_code: Optional[int]
    position: Optional[float]
    velocity: Optional[float]
    fault_cause: Optional[FaultCause] = None   # None while nothing is latched
    warning: Optional[str] = None   # an active EMCY that is not a fault (e.g. error passive)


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
    cycle_overruns: int         # SYNC cycles skipped (late thread, or too close to the last)
    fault_causes: Tuple[FaultCause, ...] = ()   # of the latched faults, oldest first
    cycle_process: bool = False   # the SYNC cycle runs in a process of its own
    cycle_realtime: bool = False  # ... at SCHED_FIFO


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
    error_code: Optional[int] = None     # 0x603F, None where the drive has none
    units: str = ''                      # what it reports: 0x60A9, 0x60AA, factor group
    unit_notes: Tuple[str, ...] = ()     # factors that make the configured units others
