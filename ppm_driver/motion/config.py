"""Motion configuration: drive and task limits, control rate, tolerances (``config/motion.yaml``).

Everything is SI inside: metres, radians, seconds. A top-level ``length_unit: mm`` in the YAML
scales every length-valued entry (slider limits, the y and z task limits, tolerances) by 1e-3;
angles (the beta task limits) are always radians.

Speed scaling ``s`` in (0, 1] is time scaling, as in joint_trajectory_controller: the trajectory
runs ``1/s`` times slower, so velocity limits scale by ``s``, accelerations by ``s**2`` and jerk
by ``s**3`` (:meth:`Limits.time_scaled`).

What a goal may ask is bounded: a speed scaling of at least ``min_speed_scaling`` and a plan of
at most ``max_plan_duration`` seconds (the planner refuses longer ones before sampling them).
"""

import dataclasses
import math
import pathlib
from typing import Any, Mapping, Optional, Tuple

import yaml

from ppm_driver.config_paths import resolve_named_or_path
from ppm_driver.motion.errors import InvalidTargetError, MotionConfigError

Vector3 = Tuple[float, float, float]

DEFAULT_CONTROL_RATE_HZ = 250.0
MAX_CONTROL_RATE_HZ = 4000.0
DEFAULT_MIN_SPEED_SCALING = 0.05
DEFAULT_MAX_PLAN_DURATION = 60.0      # s
MAX_PLAN_DURATION_LIMIT = 3600.0      # s, largest max_plan_duration a config may set
LENGTH_UNITS = {'m': 1.0, 'mm': 1e-3}


@dataclasses.dataclass(frozen=True)
class Limits:
    """Symmetric kinematic limits of three degrees of freedom.

    Joint space: sliders y1, y2, y3 in m/s, m/s^2, m/s^3. Task space: y, z in the same units and
    beta in rad/s, rad/s^2, rad/s^3.
    """

    max_velocity: Vector3
    max_acceleration: Vector3
    max_jerk: Vector3

    def time_scaled(self, scale: float) -> 'Limits':
        """Return the limits of the same motion run ``1/scale`` times slower (0 < scale <= 1)."""
        return Limits(tuple(v * scale for v in self.max_velocity),
                      tuple(a * scale ** 2 for a in self.max_acceleration),
                      tuple(j * scale ** 3 for j in self.max_jerk))


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """Trajectory tolerances with joint_trajectory_controller's meaning (per slider, metres).

    ``path``: largest |actual - commanded| during motion, 0 = not checked.
    ``goal``: largest |actual - goal| to count the goal as reached, 0 = not checked.
    ``goal_time``: time [s] after the trajectory's end to reach the goal tolerance, 0 = no limit.
    ``feedback_delay_cycles``: the measured positions read in a cycle belong to the setpoint
    sent this many cycles before (1 = the last one; more for bus and drive delays); the path
    tolerance compares with that setpoint.
    """

    path: Vector3
    goal: Vector3
    goal_time: float
    feedback_delay_cycles: int = 1


@dataclasses.dataclass(frozen=True)
class SingularityPolicy:
    """How the geometry's singularity thresholds (warn, reject) are used by the planner.

    Below the reject margin a plan is always rejected. Between warn and reject it is slowed
    down (``slow_down_in_warn_band``) or rejected. ``slowdown_safety`` (0, 1] multiplies the
    computed scale so that sampled limits are met with some room.
    """

    slow_down_in_warn_band: bool
    slowdown_safety: float


@dataclasses.dataclass(frozen=True)
class MotionConfig:
    """All settings of the planner and the streamer (SI units).

    ``speed_scaling`` is the default of goals that give none; ``min_speed_scaling`` the
    smallest a goal may ask; ``max_plan_duration`` [s] the longest plan the planner accepts.
    """

    control_rate: float
    joint_limits: Limits
    task_limits: Limits
    speed_scaling: float
    tolerances: Tolerances
    singularity: SingularityPolicy
    max_platform_speed_factor: float
    source: str = '<defaults>'
    min_speed_scaling: float = DEFAULT_MIN_SPEED_SCALING
    max_plan_duration: float = DEFAULT_MAX_PLAN_DURATION

    @property
    def cycle_time(self) -> float:
        """Return the control period [s]."""
        return 1.0 / self.control_rate

    def with_control_rate(self, rate: float) -> 'MotionConfig':
        """Return a copy with another control rate [Hz] (validated)."""
        _check_rate(rate, 'control_rate')
        return dataclasses.replace(self, control_rate=float(rate))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = '<mapping>') -> 'MotionConfig':
        """Build and validate a config from a mapping (the parsed YAML).

        Raises :class:`MotionConfigError` naming the offending key.
        """
        if not isinstance(data, Mapping):
            raise MotionConfigError(f'{source}: top level must be a mapping')
        known = {'length_unit', 'control_rate', 'joint_limits', 'task_limits', 'speed_scaling',
                 'min_speed_scaling', 'max_plan_duration', 'tolerances', 'singularity',
                 'guards'}
        unknown = sorted(set(data) - known)
        if unknown:
            raise MotionConfigError(f'{source}: unknown key(s) {unknown}')
        unit_name = data.get('length_unit', 'm')
        if unit_name not in LENGTH_UNITS:
            raise MotionConfigError(
                f'{source}: length_unit must be one of {sorted(LENGTH_UNITS)}, got {unit_name!r}')
        unit = LENGTH_UNITS[unit_name]
        rate = _number(data.get('control_rate', DEFAULT_CONTROL_RATE_HZ), 'control_rate', source)
        _check_rate(rate, f'{source}: control_rate')
        joint = _limits(_section(data, 'joint_limits', source), (unit, unit, unit),
                        'joint_limits', source)
        task = _limits(_section(data, 'task_limits', source), (unit, unit, 1.0),
                       'task_limits', source)
        minimum = _number(data.get('min_speed_scaling', DEFAULT_MIN_SPEED_SCALING),
                          'min_speed_scaling', source)
        check_speed_scaling(minimum, f'{source}: min_speed_scaling', MotionConfigError)
        scaling = _number(data.get('speed_scaling', 1.0), 'speed_scaling', source)
        check_speed_scaling(scaling, f'{source}: speed_scaling', MotionConfigError, minimum)
        longest = _number(data.get('max_plan_duration', DEFAULT_MAX_PLAN_DURATION),
                          'max_plan_duration', source)
        if not 0.0 < longest <= MAX_PLAN_DURATION_LIMIT:
            raise MotionConfigError(f'{source}: max_plan_duration must be in (0, '
                                    f'{MAX_PLAN_DURATION_LIMIT:g}] s, got {longest}')
        tol = _section(data, 'tolerances', source, required=False)
        tolerances = Tolerances(
            path=_vector(tol.get('path', (0.0, 0.0, 0.0)), 'tolerances.path', source, unit,
                         allow_zero=True),
            goal=_vector(tol.get('goal', (0.0, 0.0, 0.0)), 'tolerances.goal', source, unit,
                         allow_zero=True),
            goal_time=_non_negative(tol.get('goal_time', 0.0), 'tolerances.goal_time', source),
            feedback_delay_cycles=_delay(tol.get('feedback_delay_cycles', 1), source))
        sing = _section(data, 'singularity', source, required=False)
        slow = sing.get('slow_down_in_warn_band', True)
        if not isinstance(slow, bool):
            raise MotionConfigError(f'{source}: singularity.slow_down_in_warn_band must be a bool')
        safety = _number(sing.get('slowdown_safety', 0.98), 'singularity.slowdown_safety', source)
        if not 0.0 < safety <= 1.0:
            raise MotionConfigError(f'{source}: singularity.slowdown_safety must be in (0, 1]')
        guards = _section(data, 'guards', source, required=False)
        factor = _number(guards.get('max_platform_speed_factor', 10.0),
                         'guards.max_platform_speed_factor', source)
        if factor <= 1.0:
            raise MotionConfigError(f'{source}: guards.max_platform_speed_factor must be > 1')
        return cls(control_rate=rate, joint_limits=joint, task_limits=task,
                   speed_scaling=scaling, tolerances=tolerances,
                   singularity=SingularityPolicy(slow, safety),
                   max_platform_speed_factor=factor, source=source,
                   min_speed_scaling=minimum, max_plan_duration=longest)


def load_motion_config(name_or_path: str = 'motion') -> MotionConfig:
    """Load a motion config: a path to a YAML file or a shipped name (``'motion'``)."""
    try:
        path = resolve_named_or_path(name_or_path, '.')
    except FileNotFoundError as error:
        raise MotionConfigError(str(error)) from None
    try:
        data = yaml.safe_load(pathlib.Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise MotionConfigError(f'{path}: cannot read motion config: '
                                f'{" ".join(str(error).split())}') from None
    return MotionConfig.from_mapping(data, source=str(path))


def check_speed_scaling(value: float, what: str = 'speed_scaling',
                        error: type = InvalidTargetError, minimum: float = 0.0) -> float:
    """Return ``value`` if it is a finite number in (0, 1] and >= ``minimum``, else raise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not 0.0 < value <= 1.0:
        raise error(f'{what} must be in (0, 1], got {value!r}')
    if value < minimum:
        raise error(f'{what} {value!r} is below min_speed_scaling {minimum:g} of the motion '
                    'config (a goal that slow would plan and run for too long)')
    return float(value)


def _check_rate(rate: float, what: str) -> None:
    if not math.isfinite(rate) or not 0.0 < rate <= MAX_CONTROL_RATE_HZ:
        raise MotionConfigError(f'{what} must be in (0, {MAX_CONTROL_RATE_HZ:g}] Hz, got {rate}')


def _delay(value: Any, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 100:
        raise MotionConfigError(
            f'{source}: tolerances.feedback_delay_cycles must be an integer in [1, 100], '
            f'got {value!r}')
    return value


def _section(data: Mapping[str, Any], key: str, source: str,
             required: bool = True) -> Mapping[str, Any]:
    if key not in data:
        if required:
            raise MotionConfigError(f'{source}: missing key {key!r}')
        return {}
    value = data[key]
    if not isinstance(value, Mapping):
        raise MotionConfigError(f'{source}: {key} must be a mapping')
    return value


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MotionConfigError(f'{source}: {key} must be a finite number, got {value!r}')
    return float(value)


def _non_negative(value: Any, key: str, source: str) -> float:
    number = _number(value, key, source)
    if number < 0.0:
        raise MotionConfigError(f'{source}: {key} must be >= 0, got {number}')
    return number


def _vector(value: Any, key: str, source: str, unit: float, allow_zero: bool = False,
            units: Optional[Vector3] = None) -> Vector3:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * 3
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise MotionConfigError(f'{source}: {key} must be a number or a list of 3 numbers')
    scales = units or (unit, unit, unit)
    result = []
    for index, item in enumerate(value):
        number = _number(item, f'{key}[{index}]', source)
        if number < 0.0 or (number == 0.0 and not allow_zero):
            bound = '>= 0' if allow_zero else '> 0'
            raise MotionConfigError(f'{source}: {key}[{index}] must be {bound}, got {number}')
        result.append(number * scales[index])
    return tuple(result)


def _limits(section: Mapping[str, Any], units: Vector3, key: str, source: str) -> Limits:
    values = {}
    for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
        if name not in section:
            raise MotionConfigError(f'{source}: missing key {key}.{name}')
        values[name] = _vector(section[name], f'{key}.{name}', source, 1.0, units=units)
    unknown = sorted(set(section) - set(values))
    if unknown:
        raise MotionConfigError(f'{source}: unknown key(s) {key}.{unknown}')
    return Limits(**values)
