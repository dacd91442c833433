"""The bring-up's writes checked against the drive's EDS/DCF: what exists, what it accepts.

The file decides, before anything is written (at config load, and again at
:meth:`~ppm_driver.servo.system.DriveSystem.configure` before the first NMT command):

* a drive that cannot do cyclic synchronous position (0x6502 without bit 7, mode 8 of
  0x6060) is refused;
* a mandatory or required object the file lacks, or a value outside the file's range
  (``LowLimit``..``HighLimit`` within the object's type) of one, is refused: one
  :class:`~ppm_driver.servo.errors.ServoConfigError` line naming the axis, the config key,
  the object, the range and the file;
* a velocity unit the file states (0x60A9 as a DCF's configured value, or fixed by its
  limits) that disagrees with an axis's ``velocity_unit`` is refused, saying what to write;
* an optional object the file lacks is skipped; one whose range does not hold the value is
  clamped into the range where that only limits the drive further (the motion limits:
  0x607F, 0x60C5, 0x6085, homing speeds and acceleration), else skipped.  Each with a
  warning at bring-up; the master's own supervision keeps the configured values (a skipped
  0x6066 leaves the master's following-error check at ``following_error_timeout``).

The heartbeat objects 0x1016/0x1017 are left to the supervision set-up, which chooses
between heartbeat and node guarding per drive.
"""

import enum
import functools
import pathlib
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Optional, Tuple

import canopen

from ppm_driver import cia402
from ppm_driver.device_file import (DeviceCapabilities, DeviceFileError, ObjectInfo,
                                    load_device_file)
from ppm_driver.cia402.profile import OperationMode
from ppm_driver.servo.drive.parameters import (CONSUMER_HEARTBEAT, DriveObject,
                                               HOMING_ACCELERATION, HOMING_SPEED_SWITCH,
                                               HOMING_SPEED_ZERO,
                                               MAX_ACCELERATION, MAX_PROFILE_VELOCITY, Need,
                                               PRODUCER_HEARTBEAT, ParameterWrite,
                                               QUICK_STOP_DECELERATION, parameter_writes)
from ppm_driver.servo.errors import ServoConfigError
from ppm_driver.servo.scaling import velocity_unit_refusal

if TYPE_CHECKING:   # config calls check_against_eds at load
    from ppm_driver.servo.config import ServoConfig

#: Optional objects clamped into the file's range (a tighter limit of the drive's motion);
#: any other optional object out of range is skipped.
CLAMPED = frozenset((o.index, o.subindex) for o in (
    MAX_PROFILE_VELOCITY, MAX_ACCELERATION, QUICK_STOP_DECELERATION, HOMING_SPEED_SWITCH,
    HOMING_SPEED_ZERO, HOMING_ACCELERATION))
#: Objects the supervision set-up writes and checks (heartbeat or node guarding).
SUPERVISION_OBJECTS = frozenset((o.index, o.subindex)
                                for o in (PRODUCER_HEARTBEAT, CONSUMER_HEARTBEAT))
#: The CiA 402 objects cyclic synchronous position cannot work without (PDO-mapped).
CSP_OBJECTS = (
    DriveObject(cia402.OD_CONTROLWORD, 0, 'controlword', 'UNSIGNED16', Need.MANDATORY),
    DriveObject(cia402.OD_STATUSWORD, 0, 'statusword', 'UNSIGNED16', Need.MANDATORY),
    DriveObject(cia402.OD_POSITION_ACTUAL_VALUE, 0, 'position actual value', 'INTEGER32',
                Need.MANDATORY),
    DriveObject(cia402.OD_TARGET_POSITION, 0, 'target position', 'INTEGER32', Need.MANDATORY),
)
CSP = int(OperationMode.CYCLIC_SYNCHRONOUS_POSITION)


class Fit(enum.Enum):
    """What the bring-up does with one write, by the file."""

    WRITE = 'write'        # read, and write when it differs
    READ_ONLY = 'read-only'   # read only: the file makes it read-only (or constant)
    CLAMP = 'clamp'        # written clamped into the file's range (a warning says so)
    SKIP = 'skip'          # not written (a warning says why)


@dataclass(frozen=True)
class FittedWrite:
    """One bring-up write as the file allows it: the write (value clamped), what to do, why."""

    write: ParameterWrite
    fit: Fit
    reason: str = ''


def eds_capabilities(path: pathlib.Path) -> DeviceCapabilities:
    """Return what the EDS/DCF at ``path`` says; ServoConfigError (one line) if unloadable."""
    try:
        stat = path.stat()
    except OSError as exc:
        raise ServoConfigError(f'eds: {path}: {exc.strerror or exc}') from None
    return _capabilities(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=16)
def _capabilities(path: str, mtime_ns: int, size: int) -> DeviceCapabilities:
    try:
        return DeviceCapabilities.from_device_file(load_device_file(path))
    except DeviceFileError as exc:
        raise ServoConfigError(f'eds: {exc}') from None


def load_drive_dictionary(path: pathlib.Path, node_id: int) -> canopen.ObjectDictionary:
    """Return the object dictionary of a drive (``$NODEID`` = ``node_id``); ServoConfigError."""
    try:
        return load_device_file(path, node_id).dictionary
    except DeviceFileError as exc:
        raise ServoConfigError(f'eds: {exc}') from None


def fit_write(write: ParameterWrite, drive: DeviceCapabilities, who: str) -> FittedWrite:
    """Return what to do with one write by the file; ServoConfigError for a refused one.

    :param who: the axis for messages, e.g. ``'servo.yaml: y1 (node 1)'``.
    """
    obj = write.obj
    info = drive.object(obj.index, obj.subindex)
    if not info.exists:
        if obj.need is Need.OPTIONAL:
            return FittedWrite(write, Fit.SKIP, f'not in the EDS {drive.path}')
        raise ServoConfigError(
            f'{who}: {write.key}: {obj.label()} is {obj.need.value} but not in the EDS '
            f'{drive.path}')
    limits = info.limits()
    if limits is not None and not info.accepts(write.value):
        if obj.need is not Need.OPTIONAL:
            raise ServoConfigError(
                f'{who}: {write.key} gives {write.value} in the drive\'s units, outside '
                f'{info.label()} range {info.range_text()} of the EDS {drive.path}')
        if (obj.index, obj.subindex) in CLAMPED:
            value = min(max(write.value, limits[0]), limits[1])
            return FittedWrite(replace(write, value=value), Fit.CLAMP, (
                f'optional {obj.label()} clamped: {write.key} gives {write.value} in the '
                f'drive\'s units, outside its range {info.range_text()} in the EDS '
                f'{drive.path}; {value} written'))
        return FittedWrite(write, Fit.SKIP, f'{write.value} is outside its range '
                           f'{info.range_text()} in the EDS {drive.path}')
    if not info.writable:
        return FittedWrite(write, Fit.READ_ONLY, f'{info.access} in the EDS {drive.path}')
    return FittedWrite(write, Fit.WRITE)


def csp_refusal(modes: Optional[int], where: str) -> Optional[str]:
    """Return why 0x6502 = ``modes`` refuses CSP (None when it lists mode 8 or is unknown)."""
    if modes is None or modes >> 7 & 1:
        return None
    return (f'{where}: the drive cannot do cyclic synchronous position: 0x6502 (supported '
            f'drive modes) = 0x{modes:08X} has no bit 7 for mode {CSP} of 0x6060 (modes of '
            f'operation)')


def fitted_writes(config: 'ServoConfig', index: int,
                  drive: DeviceCapabilities) -> Tuple[FittedWrite, ...]:
    """Return the bring-up writes of axis ``index`` fitted to the file (supervision excluded).

    Raises ServoConfigError for a write the file refuses.
    """
    axis = config.axes[index]
    who = f'{config.source}: {axis.name} (node {axis.node_id})'
    return tuple(fit_write(write, drive, who)
                 for write in parameter_writes(axis, config, f'axes[{index}].')
                 if (write.obj.index, write.obj.subindex) not in SUPERVISION_OBJECTS)


def check_against_eds(config: 'ServoConfig', path: pathlib.Path) -> None:
    """Refuse what the EDS/DCF at ``path`` says the drives cannot do (ServoConfigError)."""
    drive = eds_capabilities(path)
    first = config.axes[0]
    refusal = csp_refusal(drive.supported_modes(), f'{config.source}: eds {drive.path}')
    if refusal:
        raise ServoConfigError(refusal)
    for obj in CSP_OBJECTS:
        if not drive.has(obj.index, obj.subindex):
            raise ServoConfigError(
                f'{config.source}: {first.name} (node {first.node_id}): {obj.label()} is '
                f'mandatory for cyclic synchronous position but not in the EDS {drive.path}')
    code = stated_value(drive.object(cia402.OD_SI_UNIT_VELOCITY))
    for index, axis in enumerate(config.axes):
        if code is not None:
            refusal = velocity_unit_refusal(
                code, axis.velocity_unit, f'{config.source}: axes[{index}] ({axis.name}): '
                f'the EDS {drive.path}')
            if refusal:
                raise ServoConfigError(refusal)
        fitted_writes(config, index, drive)


def stated_value(info: ObjectInfo) -> Optional[int]:
    """Return the value a file states the drive holds; None when it may hold another.

    That is a DCF's ParameterValue, or a default its limits fix (LowLimit = HighLimit).
    """
    if isinstance(info.value, int):
        return info.value
    if isinstance(info.default, int) and info.low is not None and info.low == info.high:
        return info.default
    return None
