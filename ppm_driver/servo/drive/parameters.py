"""The drive objects the master writes at bring-up, and which of them a drive must have.

CiA 402 makes only a few objects mandatory for cyclic synchronous position mode (CSP):
controlword 0x6040, statusword 0x6041, modes of operation 0x6060 and its display 0x6061,
position actual value 0x6064 and target position 0x607A.  The master also needs the CiA 301
communication objects it supervises with (producer heartbeat 0x1017, consumer heartbeat
0x1016, or node guarding) and the PDO parameters.  Everything else it writes is optional
(the interpolation period 0x60C2 too): a drive may lack it, have it read-only at a fixed
value, or accept a narrower range than the configured value.  Such an object is skipped (or
clamped into its range, :mod:`.eds_check`) with a warning instead of failing the bring-up;
its value is then the drive's own, and the master's own checks keep the configured values.

The writes are built here from the configuration, in drive units (see
:mod:`ppm_driver.servo.scaling`); :func:`check_parameter_ranges` refuses at config load a value
that does not fit its object's type, :mod:`.eds_check` what the drive's EDS does not allow.
"""

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Dict, Tuple

from ppm_driver import cia402
from ppm_driver.cia402.profile import OperationMode
from ppm_driver.servo.errors import ServoConfigError

if TYPE_CHECKING:   # config imports this module to check the ranges
    from ppm_driver.servo.config import AxisConfig, ServoConfig

#: Interpolation time index (0x60C2:02) of milliseconds, the default.  0x60C2 is optional:
#: a drive without it takes its interpolation period from the SYNC period.
INTERPOLATION_INDEX_MS = -3
#: Interpolation time indices a configuration may choose per axis.
INTERPOLATION_INDICES = (-3, -4)

# SDO abort codes (CiA 301) the master treats specially.
ABORT_OBJECT_DOES_NOT_EXIST = 0x06020000
ABORT_SUBINDEX_DOES_NOT_EXIST = 0x06090011
ABORT_READ_ONLY = 0x06010002
ABORT_WRITE_ONLY = 0x06010001
#: Aborts after which an optional object is skipped: the drive lacks it or fixes its value.
SKIPPABLE_ABORTS = (ABORT_OBJECT_DOES_NOT_EXIST, ABORT_SUBINDEX_DOES_NOT_EXIST, ABORT_READ_ONLY)


class Need(enum.Enum):
    """Whether a drive must have an object the master writes."""

    MANDATORY = 'mandatory'   # CiA 402 CSP cannot work without it
    REQUIRED = 'required'     # communication the master supervises with
    OPTIONAL = 'optional'     # skipped with a warning when absent or read-only


#: (smallest, largest) value of each CiA 301 data type used here.
TYPE_RANGES: Dict[str, Tuple[int, int]] = {
    'UNSIGNED8': (0, 0xFF), 'UNSIGNED16': (0, 0xFFFF), 'UNSIGNED32': (0, 0xFFFFFFFF),
    'INTEGER8': (-0x80, 0x7F), 'INTEGER16': (-0x8000, 0x7FFF),
    'INTEGER32': (-0x80000000, 0x7FFFFFFF),
}


@dataclass(frozen=True)
class DriveObject:
    """One object of the drive's object dictionary as the master uses it."""

    index: int
    subindex: int
    name: str
    data_type: str
    need: Need

    def label(self) -> str:
        """``'0x60C5:00 (max acceleration)'`` for messages."""
        return f'0x{self.index:04X}:{self.subindex:02X} ({self.name})'


def _object(index: int, subindex: int, name: str, data_type: str,
            need: Need = Need.OPTIONAL) -> DriveObject:
    return DriveObject(index, subindex, name, data_type, need)


PRODUCER_HEARTBEAT = _object(cia402.OD_PRODUCER_HEARTBEAT_TIME, 0, 'producer heartbeat time',
                             'UNSIGNED16', Need.REQUIRED)
CONSUMER_HEARTBEAT = _object(cia402.OD_CONSUMER_HEARTBEAT_TIME, 1, 'consumer heartbeat time',
                             'UNSIGNED32', Need.REQUIRED)
MODES_OF_OPERATION = _object(cia402.OD_MODES_OF_OPERATION, 0, 'modes of operation',
                             'INTEGER8', Need.MANDATORY)
MODES_DISPLAY = _object(cia402.OD_MODES_OF_OPERATION_DISPLAY, 0,
                        'modes of operation display', 'INTEGER8', Need.MANDATORY)
SI_UNIT_VELOCITY = _object(cia402.OD_SI_UNIT_VELOCITY, 0, 'SI unit velocity', 'UNSIGNED32')
INTERPOLATION_PERIOD = _object(cia402.OD_INTERPOLATION_TIME_PERIOD, 1,
                               'interpolation time period value', 'UNSIGNED8')
INTERPOLATION_INDEX = _object(cia402.OD_INTERPOLATION_TIME_PERIOD, 2,
                              'interpolation time index', 'INTEGER8')
LIMIT_LOW = _object(cia402.OD_SOFTWARE_POSITION_LIMIT, 1, 'min position limit', 'INTEGER32')
LIMIT_HIGH = _object(cia402.OD_SOFTWARE_POSITION_LIMIT, 2, 'max position limit', 'INTEGER32')
HOME_OFFSET = _object(cia402.OD_HOME_OFFSET, 0, 'home offset', 'INTEGER32')
HOMING_METHOD = _object(cia402.OD_HOMING_METHOD, 0, 'homing method', 'INTEGER8')
HOMING_SPEED_SWITCH = _object(cia402.OD_HOMING_SPEEDS, 1, 'speed during search for switch',
                              'UNSIGNED32')
HOMING_SPEED_ZERO = _object(cia402.OD_HOMING_SPEEDS, 2, 'speed during search for zero',
                            'UNSIGNED32')
HOMING_ACCELERATION = _object(cia402.OD_HOMING_ACCELERATION, 0, 'homing acceleration',
                              'UNSIGNED32')
MAX_PROFILE_VELOCITY = _object(cia402.OD_MAX_PROFILE_VELOCITY, 0, 'max profile velocity',
                               'UNSIGNED32')
MAX_ACCELERATION = _object(cia402.OD_MAX_ACCELERATION, 0, 'max acceleration', 'UNSIGNED32')
QUICK_STOP_OPTION = _object(cia402.OD_QUICK_STOP_OPTION_CODE, 0, 'quick stop option code',
                            'INTEGER16')
QUICK_STOP_DECELERATION = _object(cia402.OD_QUICK_STOP_DECELERATION, 0,
                                  'quick stop deceleration', 'UNSIGNED32')
FOLLOWING_ERROR_WINDOW = _object(cia402.OD_FOLLOWING_ERROR_WINDOW, 0,
                                 'following error window', 'UNSIGNED32')
FOLLOWING_ERROR_TIMEOUT = _object(cia402.OD_FOLLOWING_ERROR_TIMEOUT, 0,
                                  'following error time out', 'UNSIGNED16')
ERROR_CODE = _object(cia402.OD_ERROR_CODE, 0, 'error code', 'UNSIGNED16')


@dataclass(frozen=True)
class ParameterWrite:
    """One SDO write of the bring-up: the object, the value (drive units), its config key."""

    obj: DriveObject
    value: int
    key: str


def interpolation_period_value(cycle_time: float, index: int) -> int:
    """Return 0x60C2:01 for ``cycle_time`` [s] in units of 10**index s; ServoConfigError.

    The value is an UNSIGNED8 (1..255) and must give the cycle time exactly.
    """
    exact = cycle_time * 10.0 ** (-index)
    value = round(exact)
    if not math.isclose(value, exact, rel_tol=0.0, abs_tol=1e-6) or not 1 <= value <= 255:
        unit = f'{10.0 ** index * 1e3:g} ms'
        hint = ('; a sub-millisecond cycle needs interpolation_time_index: -4 on every axis, '
                'if the drives support it' if index == INTERPOLATION_INDEX_MS else '')
        raise ServoConfigError(
            f'cycle_time {cycle_time:g} s is not 1..255 whole units of {unit} (interpolation '
            f'time period 0x60C2, index {index}){hint}')
    return value


def parameter_writes(axis: 'AxisConfig', config: 'ServoConfig',
                     prefix: str = '') -> Tuple[ParameterWrite, ...]:
    """Return the bring-up writes of one axis, in order (communication first, mode next).

    :param prefix: the axis's key prefix for messages, e.g. ``'axes[0].'``.
    """
    scale = axis.scaling
    low = scale.position_to_counts(axis.lower_limit)
    high = scale.position_to_counts(axis.upper_limit)
    consumer_ms = round(config.drive_consumer_timeout * 1000)
    index = axis.interpolation_time_index
    writes = (
        (PRODUCER_HEARTBEAT, round(config.heartbeat_period * 1000), 'heartbeat_period'),
        (CONSUMER_HEARTBEAT, (config.master_node_id << 16) | consumer_ms,
         'drive_consumer_timeout'),
        (MODES_OF_OPERATION, int(OperationMode.CYCLIC_SYNCHRONOUS_POSITION), 'mode 8'),
        (INTERPOLATION_PERIOD, interpolation_period_value(config.cycle_time, index),
         'cycle_time'),
        (INTERPOLATION_INDEX, index, prefix + 'interpolation_time_index'),
        (LIMIT_LOW, min(low, high), prefix + 'lower_limit'),
        (LIMIT_HIGH, max(low, high), prefix + 'upper_limit'),
        (HOME_OFFSET, scale.position_to_counts(axis.homing_offset), prefix + 'homing_offset'),
        (HOMING_METHOD, axis.homing_method, prefix + 'homing_method'),
        (HOMING_SPEED_SWITCH, scale.speed_to_drive(axis.homing_speed),
         prefix + 'homing_speed'),
        (HOMING_SPEED_ZERO, max(1, scale.speed_to_drive(axis.homing_speed / 10)),
         prefix + 'homing_speed'),
        (HOMING_ACCELERATION, scale.acceleration_to_drive(axis.homing_acceleration),
         prefix + 'homing_acceleration'),
        (MAX_PROFILE_VELOCITY, scale.speed_to_drive(axis.max_velocity),
         prefix + 'max_velocity'),
        (MAX_ACCELERATION, scale.acceleration_to_drive(axis.max_acceleration),
         prefix + 'max_acceleration'),
        (QUICK_STOP_OPTION, cia402.QUICK_STOP_OPTION_RAMP_THEN_DISABLE, 'quick stop option'),
        (QUICK_STOP_DECELERATION, scale.acceleration_to_drive(axis.quick_stop_deceleration),
         prefix + 'quick_stop_deceleration'),
        (FOLLOWING_ERROR_WINDOW, scale.magnitude_to_counts(axis.following_error_limit),
         prefix + 'following_error_limit'),
        (FOLLOWING_ERROR_TIMEOUT, round(axis.following_error_timeout * 1000),
         prefix + 'following_error_timeout'),
    )
    return tuple(ParameterWrite(obj, value, key) for obj, value, key in writes)


def check_parameter_ranges(axis: 'AxisConfig', config: 'ServoConfig', prefix: str) -> None:
    """Refuse (ServoConfigError naming the key) a value that does not fit its object's type."""
    for write in parameter_writes(axis, config, prefix):
        low, high = TYPE_RANGES[write.obj.data_type]
        if not low <= write.value <= high:
            raise ServoConfigError(
                f'{config.source}: {write.key}: gives {write.value} in the drive\'s units, '
                f'outside {write.obj.label()} ({write.obj.data_type}, {low}..{high})')
