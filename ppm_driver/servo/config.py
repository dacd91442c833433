"""Servo configuration: bus, cycle, supervision, timeouts and the three axes.

Loaded from YAML (``config/servo.yaml`` for the cell, ``config/servo_sim.yaml`` for
simulation).  Lengths are metres unless the file has a top-level ``length_unit: mm``; times
are seconds.  Each axis says how its drive encodes velocities and accelerations
(``velocity_unit``, ``acceleration_unit``, default counts/s and counts/s^2; see
:mod:`ppm_driver.servo.scaling`); ``drive_preset`` selects a vendor's documented units for
every axis (:mod:`ppm_driver.servo.presets`).  Every key is checked, and every value the master
writes to a drive must fit its object's type and, where the drives' EDS/DCF file (``eds``) is
found, what that file says the drive has and accepts (:mod:`ppm_driver.servo.drive.eds_check`);
an unknown or bad key raises :class:`~ppm_driver.servo.errors.ServoConfigError` naming it.
"""

import dataclasses
import math
import pathlib
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Tuple

import yaml

from ppm_driver.config_paths import config_dirs, ConfigNotFoundError, find_config
from ppm_driver.servo.errors import ServoConfigError
from ppm_driver.servo.drive.eds_check import check_against_eds
from ppm_driver.servo.drive.parameters import (INTERPOLATION_INDEX_MS, INTERPOLATION_INDICES,
                                               check_parameter_ranges, interpolation_period_value)
from ppm_driver.servo.presets import load_axis_defaults, merge_axis
from ppm_driver.servo.scaling import (COUNTS_PER_SECOND, COUNTS_PER_SECOND_SQUARED, INT32_MAX,
                                      AxisScaling, DriveUnit, parse_drive_unit)

# Defaults, with their units in the name.
DEFAULT_BITRATE_BPS = 1_000_000
DEFAULT_CYCLE_TIME_S = 0.002
DEFAULT_MASTER_NODE_ID = 127
DEFAULT_HEARTBEAT_PERIOD_S = 0.1
DEFAULT_HEARTBEAT_LOSS_PERIODS = 2.5
DEFAULT_MASTER_HEARTBEAT_PERIOD_S = 0.1
DEFAULT_DRIVE_CONSUMER_TIMEOUT_S = 0.35
DEFAULT_PDO_TIMEOUT_S = 0.1
DEFAULT_BOOT_TIMEOUT_S = 5.0
DEFAULT_SDO_TIMEOUT_S = 0.5
DEFAULT_STATE_TIMEOUT_S = 1.0
DEFAULT_ENABLE_TIMEOUT_S = 2.0
DEFAULT_HOMING_TIMEOUT_S = 60.0
DEFAULT_MASTER_LISTEN_S = 0.25
DEFAULT_EDS = 'ppm_fake_drive.eds'

#: Detection bound: a silent drive is found within 3 heartbeat periods.
MAX_HEARTBEAT_LOSS_PERIODS = 3.0

AXIS_COUNT = 3
_LENGTH_UNITS = {'m': 1.0, 'mm': 1e-3}


@dataclass(frozen=True)
class ServoTimeouts:
    """Timeouts of the bring-up and the waits [s]; each a configuration parameter."""

    boot: float = DEFAULT_BOOT_TIMEOUT_S          # NMT reset until the boot-up message
    sdo: float = DEFAULT_SDO_TIMEOUT_S            # one SDO request until its response
    state: float = DEFAULT_STATE_TIMEOUT_S        # one CiA 402 transition (statusword)
    enable: float = DEFAULT_ENABLE_TIMEOUT_S      # switched on -> operation enabled, all axes
    homing: float = DEFAULT_HOMING_TIMEOUT_S      # homing start until homing attained
    master_listen: float = DEFAULT_MASTER_LISTEN_S  # listen for another master before start


@dataclass(frozen=True)
class AxisConfig:
    """One slider axis.  Lengths [m], velocities [m/s], accelerations [m/s^2], times [s]."""

    name: str
    node_id: int
    counts_per_metre: float
    direction: int
    lower_limit: float
    upper_limit: float
    homing_offset: float = 0.0          # position [m] the axis has once homed (0x607C)
    homing_method: int = 35             # CiA 402 0x6098; 35/37 = current position
    homing_speed: float = 0.01          # 0x6099
    homing_acceleration: float = 0.1    # 0x609A
    max_velocity: float = 0.5           # 0x607F, also the setpoint step check
    max_acceleration: float = 5.0       # 0x60C5
    quick_stop_deceleration: float = 10.0   # 0x6085
    following_error_limit: float = 0.005    # 0x6065 and the master's own check
    following_error_timeout: float = 0.01   # 0x6066
    velocity_unit: DriveUnit = COUNTS_PER_SECOND                  # 0x606C, 0x607F, 0x6099
    acceleration_unit: DriveUnit = COUNTS_PER_SECOND_SQUARED      # 0x609A, 0x60C5, 0x6085
    counts_per_revolution: Optional[float] = None    # encoder counts per motor revolution
    interpolation_time_index: int = INTERPOLATION_INDEX_MS        # 0x60C2:02 (-3: ms)

    @property
    def scaling(self) -> AxisScaling:
        """The unit conversions of this axis (metres <-> counts, drive velocity units)."""
        return AxisScaling(self.counts_per_metre, self.direction, self.velocity_unit,
                           self.acceleration_unit, self.counts_per_revolution)


@dataclass(frozen=True)
class ServoConfig:
    """The bus, its cycle, supervision settings, timeouts and the three axes."""

    interface: str
    channel: str
    axes: Tuple[AxisConfig, ...]
    bitrate: int = DEFAULT_BITRATE_BPS
    cycle_time: float = DEFAULT_CYCLE_TIME_S          # SYNC period [s]
    master_node_id: int = DEFAULT_MASTER_NODE_ID      # node ID of the driver's heartbeat
    heartbeat_period: float = DEFAULT_HEARTBEAT_PERIOD_S      # drives' producer time 0x1017
    heartbeat_loss_periods: float = DEFAULT_HEARTBEAT_LOSS_PERIODS   # silence => lost
    master_heartbeat_period: float = DEFAULT_MASTER_HEARTBEAT_PERIOD_S
    drive_consumer_timeout: float = DEFAULT_DRIVE_CONSUMER_TIMEOUT_S  # drives' 0x1016 time
    pdo_timeout: float = DEFAULT_PDO_TIMEOUT_S        # no TPDO for this long => fault; 0 = off
    velocity_pdo: bool = True                         # TPDO2 with velocity actual value
    homing_required: bool = False                     # enable() refuses unhomed axes
    cycle_thread_priority: int = 0                    # >0: SCHED_FIFO priority of the cycle
    master_thread_priority: int = 0                   # >0: SCHED_FIFO of the receive and
    #                                                   supervisor threads (bringup: streamer)
    cycle_process: bool = True                        # SYNC cycle in a process of its own
    python_switch_interval: float = 0.0               # >0: sys.setswitchinterval [s] that
    #                                                   the entry points set (not the library)
    latched_emcy_codes: Tuple[int, ...] = ()          # EMCY codes that latch a fault anyway
    timeouts: ServoTimeouts = ServoTimeouts()
    eds: str = DEFAULT_EDS                            # object dictionary of the drives
    drive_preset: str = ''                            # vendor units merged under the axes
    source: str = '<mapping>'

    @property
    def heartbeat_timeout(self) -> float:
        """Silence [s] after which the master declares a drive's heartbeat lost."""
        return self.heartbeat_period * self.heartbeat_loss_periods

    @property
    def axis_names(self) -> Tuple[str, ...]:
        """Names of the axes in order."""
        return tuple(axis.name for axis in self.axes)

    def axis(self, name_or_index: Any) -> AxisConfig:
        """Return an axis by name (``'y2'``) or index (0..2); ServoConfigError otherwise."""
        if isinstance(name_or_index, int) and 0 <= name_or_index < len(self.axes):
            return self.axes[name_or_index]
        for axis in self.axes:
            if axis.name == name_or_index:
                return axis
        raise ServoConfigError(
            f'no axis {name_or_index!r}; axes are {", ".join(self.axis_names)}')

    def eds_path(self) -> pathlib.Path:
        """Resolve ``eds``: a path (absolute or relative to the YAML) or a shipped name."""
        path = pathlib.Path(self.eds)
        if path.is_absolute() and path.is_file():
            return path
        source_dir = pathlib.Path(self.source).parent
        if (source_dir / path).is_file():
            return source_dir / path
        found = find_config(self.eds)
        if found is None:
            searched = ', '.join(str(d) for d in config_dirs())
            raise ServoConfigError(f'eds: {self.eds!r} not found (searched {searched})')
        return found

    def with_bus(self, interface: Optional[str] = None,
                 channel: Optional[str] = None) -> 'ServoConfig':
        """Return a copy with the bus interface and/or channel overridden."""
        return dataclasses.replace(
            self, interface=interface if interface is not None else self.interface,
            channel=channel if channel is not None else self.channel)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = '<mapping>') -> 'ServoConfig':
        """Build and validate a configuration from a parsed YAML mapping."""
        return _parse_servo(data, source)


def load_servo_config(name_or_path: str) -> ServoConfig:
    """Load a servo configuration: a YAML path or a shipped name (``'servo'``, ``'servo_sim'``)."""
    path = pathlib.Path(name_or_path)
    if not path.is_file():
        try:
            found = find_config(f'{name_or_path}.yaml')
        except ConfigNotFoundError as exc:      # PPM_DRIVER_CONFIG_DIR names no directory
            raise ServoConfigError(f'{name_or_path!r}: {exc}') from None
        if found is None:
            searched = ', '.join(str(d) for d in config_dirs()) or '(no config directory)'
            raise ServoConfigError(
                f'{name_or_path!r} is neither a file nor a shipped servo config '
                f'(searched {searched})')
        path = found
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ServoConfigError(f'{path}: cannot read: {" ".join(str(exc).split())}') from None
    return _parse_servo(data, str(path))


# ----------------------------------------------------------------------------------------
# Validation


_TIMEOUT_KEYS = tuple(field.name for field in dataclasses.fields(ServoTimeouts))
_AXIS_FIELDS = {field.name: field for field in dataclasses.fields(AxisConfig)}
_AXIS_LENGTH_KEYS = ('lower_limit', 'upper_limit', 'homing_offset', 'homing_speed',
                     'homing_acceleration', 'max_velocity', 'max_acceleration',
                     'quick_stop_deceleration', 'following_error_limit')
_TOP_KEYS = {field.name for field in dataclasses.fields(ServoConfig)} - {'source'}
_TOP_KEYS |= {'length_unit'}


def _parse_servo(data: Any, source: str) -> ServoConfig:
    if not isinstance(data, Mapping):
        raise ServoConfigError(f'{source}: expected a mapping at the top level')
    _reject_unknown(data, _TOP_KEYS, source, '')
    unit_name = data.get('length_unit', 'm')
    if unit_name not in _LENGTH_UNITS:
        raise ServoConfigError(f'{source}: length_unit must be "m" or "mm", got {unit_name!r}')
    unit = _LENGTH_UNITS[unit_name]

    for key in ('interface', 'channel', 'axes'):
        if key not in data:
            raise ServoConfigError(f'{source}: missing key {key!r}')
    kwargs: Dict[str, Any] = {
        'interface': _string(data, 'interface', source),
        'channel': _string(data, 'channel', source),
        'source': source,
    }
    for key in ('cycle_time', 'heartbeat_period', 'heartbeat_loss_periods',
                'master_heartbeat_period', 'drive_consumer_timeout'):
        if key in data:
            kwargs[key] = _number(data, key, source, positive=True)
    if 'pdo_timeout' in data:
        kwargs['pdo_timeout'] = _number(data, 'pdo_timeout', source, minimum=0.0)
    if 'python_switch_interval' in data:
        kwargs['python_switch_interval'] = _number(data, 'python_switch_interval', source,
                                                   minimum=0.0)
        if kwargs['python_switch_interval'] > 0.1:
            raise ServoConfigError(f'{source}: python_switch_interval must be <= 0.1 s')
    for key, low, high in (('bitrate', 10_000, 1_000_000), ('master_node_id', 1, 127),
                           ('cycle_thread_priority', 0, 99), ('master_thread_priority', 0, 99)):
        if key in data:
            kwargs[key] = _integer(data, key, source, low, high)
    for key in ('velocity_pdo', 'homing_required', 'cycle_process'):
        if key in data:
            if not isinstance(data[key], bool):
                raise ServoConfigError(f'{source}: {key} must be true or false')
            kwargs[key] = data[key]
    if 'eds' in data:
        kwargs['eds'] = _string(data, 'eds', source)
    if 'latched_emcy_codes' in data:
        codes = data['latched_emcy_codes']
        if not isinstance(codes, list) or not all(
                isinstance(c, int) and not isinstance(c, bool) and 0 < c <= 0xFFFF
                for c in codes):
            raise ServoConfigError(f'{source}: latched_emcy_codes must be a list of EMCY '
                                   f'codes 0x0001..0xFFFF, got {codes!r}')
        kwargs['latched_emcy_codes'] = tuple(codes)
    if 'timeouts' in data:
        timeouts = data['timeouts']
        if not isinstance(timeouts, Mapping):
            raise ServoConfigError(f'{source}: timeouts must be a mapping')
        _reject_unknown(timeouts, set(_TIMEOUT_KEYS), source, 'timeouts.')
        kwargs['timeouts'] = ServoTimeouts(**{
            key: _number(timeouts, key, source, positive=True, prefix='timeouts.')
            for key in timeouts})

    axes = data['axes']
    if not isinstance(axes, list) or len(axes) != AXIS_COUNT:
        raise ServoConfigError(f'{source}: axes must be a list of {AXIS_COUNT} axes')
    if 'drive_preset' in data:
        kwargs['drive_preset'] = _string(data, 'drive_preset', source)
        defaults = load_axis_defaults(kwargs['drive_preset'], source, frozenset(_AXIS_FIELDS))
        axes = [merge_axis(defaults, axis) for axis in axes]
    kwargs['axes'] = tuple(_parse_axis(axis, index, unit, source)
                           for index, axis in enumerate(axes))
    config = ServoConfig(**kwargs)
    _check_consistency(config)
    return config


def _parse_axis(data: Any, index: int, unit: float, source: str) -> AxisConfig:
    prefix = f'axes[{index}].'
    if not isinstance(data, Mapping):
        raise ServoConfigError(f'{source}: {prefix[:-1]} must be a mapping')
    _reject_unknown(data, set(_AXIS_FIELDS), source, prefix)
    for key in ('name', 'node_id', 'counts_per_metre', 'direction', 'lower_limit',
                'upper_limit'):
        if key not in data:
            raise ServoConfigError(f'{source}: missing key {prefix}{key}')
    kwargs: Dict[str, Any] = {
        'name': _string(data, 'name', source, prefix),
        'node_id': _integer(data, 'node_id', source, 1, 127, prefix),
        'counts_per_metre': _number(data, 'counts_per_metre', source, positive=True,
                                    prefix=prefix),
        'direction': _integer(data, 'direction', source, -1, 1, prefix),
        'homing_method': _integer(data, 'homing_method', source, -128, 127, prefix)
        if 'homing_method' in data else 35,
    }
    if kwargs['direction'] == 0:
        raise ServoConfigError(f'{source}: {prefix}direction must be +1 or -1')
    for key in _AXIS_LENGTH_KEYS:
        if key in data:
            signed = key in ('lower_limit', 'upper_limit', 'homing_offset')
            kwargs[key] = unit * _number(data, key, source, positive=not signed, prefix=prefix)
    if 'following_error_timeout' in data:
        kwargs['following_error_timeout'] = _number(
            data, 'following_error_timeout', source, minimum=0.0, prefix=prefix)
    for key, acceleration in (('velocity_unit', False), ('acceleration_unit', True)):
        if key in data:
            try:
                kwargs[key] = parse_drive_unit(data[key], acceleration)
            except ServoConfigError as exc:
                raise ServoConfigError(f'{source}: {prefix}{key}: {exc}') from None
    if 'counts_per_revolution' in data:
        kwargs['counts_per_revolution'] = _number(data, 'counts_per_revolution', source,
                                                  positive=True, prefix=prefix)
    if 'interpolation_time_index' in data:
        index = data['interpolation_time_index']
        if index not in INTERPOLATION_INDICES or isinstance(index, bool):
            raise ServoConfigError(f'{source}: {prefix}interpolation_time_index must be one '
                                   f'of {INTERPOLATION_INDICES}, got {index!r}')
        kwargs['interpolation_time_index'] = index
    units = [kwargs.get(key) for key in ('velocity_unit', 'acceleration_unit')]
    if any(unit is not None and unit.base == 'rev' for unit in units) \
            and 'counts_per_revolution' not in kwargs:
        raise ServoConfigError(f'{source}: {prefix}counts_per_revolution is needed with '
                               f'revolution-based units')
    axis = AxisConfig(**kwargs)
    if not axis.lower_limit < axis.upper_limit:
        raise ServoConfigError(f'{source}: {prefix}lower_limit must be below upper_limit')
    largest = max(abs(axis.lower_limit), abs(axis.upper_limit), abs(axis.homing_offset))
    if largest * axis.counts_per_metre > INT32_MAX:
        raise ServoConfigError(
            f'{source}: {prefix}counts_per_metre: positions up to {largest} m overflow the '
            f'drive\'s 32-bit counts')
    return axis


def _check_consistency(config: ServoConfig) -> None:
    source = config.source
    names = config.axis_names
    if len(set(names)) != len(names):
        raise ServoConfigError(f'{source}: axes: names must be unique, got {names}')
    node_ids = [axis.node_id for axis in config.axes]
    if len(set(node_ids)) != len(node_ids):
        raise ServoConfigError(f'{source}: axes: node_id values must be unique, got {node_ids}')
    if config.master_node_id in node_ids:
        raise ServoConfigError(
            f'{source}: master_node_id {config.master_node_id} is also an axis node_id')
    if not 1.0 < config.heartbeat_loss_periods <= MAX_HEARTBEAT_LOSS_PERIODS:
        raise ServoConfigError(
            f'{source}: heartbeat_loss_periods must be in (1, {MAX_HEARTBEAT_LOSS_PERIODS}]')
    if config.drive_consumer_timeout <= config.master_heartbeat_period:
        raise ServoConfigError(
            f'{source}: drive_consumer_timeout must exceed master_heartbeat_period')
    for key in ('heartbeat_period', 'master_heartbeat_period', 'drive_consumer_timeout'):
        if getattr(config, key) > 65.535:
            raise ServoConfigError(f'{source}: {key} must fit 16 bits of milliseconds')
    if config.cycle_time < 0.0005:
        raise ServoConfigError(f'{source}: cycle_time must be at least 0.0005 s')
    check_servo_values(config)


def check_servo_values(config: ServoConfig) -> None:
    """Check what the master will write: the cycle time in 0x60C2 and every value's type.

    Where the drives' EDS/DCF is found, also what it says (objects, limits, CSP support).
    Also called for a configuration built with ``dataclasses.replace`` (which skips the
    checks of the loader) before it is used.
    """
    for index, axis in enumerate(config.axes):
        prefix = f'axes[{index}].'
        try:
            interpolation_period_value(config.cycle_time, axis.interpolation_time_index)
        except ServoConfigError as exc:
            raise ServoConfigError(f'{config.source}: {prefix[:-1]}: {exc}') from None
        check_parameter_ranges(axis, config, prefix)
    try:
        eds = config.eds_path()
    except (ServoConfigError, ConfigNotFoundError):
        if config.eds != DEFAULT_EDS:
            raise
        return          # the shipped EDS is not installed: DriveSystem.open says so
    check_against_eds(config, eds)


def _reject_unknown(data: Mapping[str, Any], known: set, source: str, prefix: str) -> None:
    unknown = sorted(str(key) for key in data if key not in known)
    if unknown:
        raise ServoConfigError(
            f'{source}: unknown key {prefix}{unknown[0]} (known: {", ".join(sorted(known))})')


def _string(data: Mapping[str, Any], key: str, source: str, prefix: str = '') -> str:
    value = data[key]
    if not isinstance(value, str) or not value:
        raise ServoConfigError(f'{source}: {prefix}{key} must be a non-empty string')
    return value


def _number(data: Mapping[str, Any], key: str, source: str, positive: bool = False,
            minimum: Optional[float] = None, prefix: str = '') -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise ServoConfigError(f'{source}: {prefix}{key} must be a finite number, got {value!r}')
    if positive and value <= 0:
        raise ServoConfigError(f'{source}: {prefix}{key} must be positive, got {value!r}')
    if minimum is not None and value < minimum:
        raise ServoConfigError(f'{source}: {prefix}{key} must be >= {minimum}, got {value!r}')
    return float(value)


def _integer(data: Mapping[str, Any], key: str, source: str, low: int, high: int,
             prefix: str = '') -> int:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ServoConfigError(
            f'{source}: {prefix}{key} must be an integer in [{low}, {high}], got {value!r}')
    return value
