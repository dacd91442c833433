"""Parameters of the ppm_driver nodes: declared with descriptors, validated, refused by name.

Every node declares each of its parameters through a :class:`ParamSpec` (description with the
unit, range, read-only flag), and :func:`declare_parameters` turns any bad value into a
:class:`ParameterError` that names the parameter, so a node with a bad configuration refuses to
start instead of running with a guess. Nodes are created with :data:`NODE_OPTIONS`: no
parameter exists that was not declared, and overrides never declare parameters by themselves.

Array parameters get the checks rclpy does not do for them (length, element range, finite).
"""

import math
import pathlib
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ppm_driver.config_paths import find_config
from ppm_driver.nodes.errors import ParameterError

#: Keyword arguments for every node of the package (no undeclared or auto-declared parameters).
NODE_OPTIONS: Dict[str, bool] = {
    'allow_undeclared_parameters': False,
    'automatically_declare_parameters_from_overrides': False,
}

#: The parameter file shipped with the package, relative to the config directory.
PARAMETER_FILE = 'ppm_driver.yaml'

_TYPES = {
    bool: Parameter.Type.BOOL,
    int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
}
_ARRAY_TYPES = {
    float: Parameter.Type.DOUBLE_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    str: Parameter.Type.STRING_ARRAY,
}


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    ``default`` fixes the type (``1.0`` is a double, ``1`` an integer; a tuple/list is an
    array of its elements' type). ``value_range`` is inclusive and applies to a scalar or to
    every element of an array; ``length`` is the required array length; ``choices`` restricts
    a string. ``description`` must state the unit.
    """

    name: str
    default: Any
    description: str
    value_range: Optional[Tuple[float, float]] = None
    length: Optional[int] = None
    choices: Optional[Tuple[str, ...]] = None
    read_only: bool = True

    @property
    def is_array(self) -> bool:
        """Whether the parameter is an array."""
        return isinstance(self.default, (list, tuple))

    @property
    def element_type(self) -> type:
        """Python type of the value (of each element for an array)."""
        if self.is_array:
            return type(self.default[0])
        return type(self.default)

    @property
    def parameter_type(self) -> Parameter.Type:
        """ROS parameter type."""
        table = _ARRAY_TYPES if self.is_array else _TYPES
        return table[self.element_type]

    def descriptor(self) -> ParameterDescriptor:
        """Return the descriptor: description, constraints, range and read-only flag."""
        constraints = []
        if self.length is not None:
            constraints.append(f'exactly {self.length} values')
        if self.choices is not None:
            constraints.append('one of ' + ', '.join(self.choices))
        if self.value_range is not None:
            low, high = self.value_range
            constraints.append(f'each in [{low}, {high}]' if self.is_array
                               else f'in [{low}, {high}]')
        descriptor = ParameterDescriptor(
            name=self.name, type=self.parameter_type.value, description=self.description,
            additional_constraints='; '.join(constraints), read_only=self.read_only)
        if self.value_range is not None and not self.is_array:
            low, high = self.value_range
            if self.element_type is int:
                descriptor.integer_range = [IntegerRange(
                    from_value=int(low), to_value=int(high), step=1)]
            elif self.element_type is float:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
        return descriptor

    def validate(self, value: Any) -> Any:
        """Return ``value`` (arrays as tuples) or raise ParameterError naming the parameter."""
        values = tuple(value) if self.is_array else (value,)
        if self.length is not None and len(values) != self.length:
            raise ParameterError(
                f'parameter {self.name!r}: needs {self.length} values, got {len(values)}')
        for element in values:
            if isinstance(element, float) and not math.isfinite(element):
                raise ParameterError(f'parameter {self.name!r}: {element} is not finite')
            if self.value_range is not None:
                low, high = self.value_range
                if not low <= element <= high:
                    raise ParameterError(
                        f'parameter {self.name!r}: {element} outside [{low}, {high}]')
            if self.choices is not None and element not in self.choices:
                raise ParameterError(
                    f'parameter {self.name!r}: {element!r} is not one of '
                    + ', '.join(self.choices))
        return values if self.is_array else value


def declare_parameters(node: Node, specs: Iterable[ParamSpec]) -> Dict[str, Any]:
    """Declare ``specs`` on ``node`` and return their validated values by name.

    Raises ParameterError naming the first parameter whose value (from an override, the
    parameter file or the default) has the wrong type or is out of range.
    """
    values = {}
    for spec in specs:
        try:
            parameter = node.declare_parameter(
                spec.name, Parameter(spec.name, spec.parameter_type, spec.default).value,
                spec.descriptor())
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterException, TypeError, ValueError) as error:
            raise ParameterError(f'parameter {spec.name!r}: {error}') from error
        if parameter.type_ != spec.parameter_type:
            raise ParameterError(
                f'parameter {spec.name!r}: expected {spec.parameter_type.name}, '
                f'got {parameter.type_.name}')
        values[spec.name] = spec.validate(parameter.value)
    return values


def shipped_parameter_file() -> Optional[pathlib.Path]:
    """Return the shipped ``config/ppm_driver.yaml`` (None when not installed)."""
    return find_config(PARAMETER_FILE)


def parameter_file_names(path: pathlib.Path) -> List[str]:
    """Return every parameter name set in a ROS 2 parameter file (nested keys joined by '.').

    Raises ParameterError when the file is not a ROS 2 parameter file.
    """
    try:
        document = yaml.safe_load(pathlib.Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise ParameterError(f'parameter file {path}: {" ".join(str(error).split())}') from None
    if not isinstance(document, Mapping):
        raise ParameterError(f'parameter file {path}: expected a mapping of node names')
    names = []
    for node_name, section in document.items():
        if not isinstance(section, Mapping) or not isinstance(
                section.get('ros__parameters'), Mapping):
            raise ParameterError(
                f'parameter file {path}: {node_name!r} has no ros__parameters mapping')
        names.extend(_flatten(section['ros__parameters']))
    return names


def check_parameter_file(path: pathlib.Path, known: Iterable[str],
                         known_prefixes: Sequence[str] = ()) -> None:
    """Refuse a parameter file that sets a parameter no node declares (e.g. a typo).

    ``known_prefixes`` admits dynamically declared families such as ``named_poses.``.
    """
    known = set(known)
    unknown = [name for name in parameter_file_names(path)
               if name not in known and not name.startswith(tuple(known_prefixes))]
    if unknown:
        raise ParameterError(
            f'parameter file {path}: unknown parameter(s) ' + ', '.join(map(repr, unknown)))


def _flatten(mapping: Mapping, prefix: str = '') -> List[str]:
    names = []
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            names.extend(_flatten(value, name + '.'))
        else:
            names.append(name)
    return names


# Parameters shared by several nodes --------------------------------------------------------

GEOMETRY = ParamSpec(
    'geometry', 'sorting_cell',
    'Mechanism geometry: a shipped name (config/geometry/<name>.yaml, e.g. sorting_cell, '
    'paper_example) or the path of a geometry YAML file (lengths in m unless length_unit: mm).')

STATE_RATE = ParamSpec(
    'rates.state_hz', 50.0,
    'Publishing rate [Hz] of the state topics (joint_states, platform_pose, platform_state, '
    'markers; servo/drive_states and sim/drive_positions of servo_interface).',
    value_range=(1.0, 1000.0))


def check_overrides(nodes: Sequence[Node], known: Iterable[str],
                    ignored_prefixes: Sequence[str] = ()) -> None:
    """Refuse overrides (parameter file, ``-p``) that no node of the package declares.

    rclpy silently ignores an override nobody declares, so a typo (``rates.state_hz`` as
    ``rate.state_hz``, ``named_poses.pik``) would run with the default. ``known`` are the
    names the package's nodes declare (those of other nodes of a shared parameter file
    included); names starting with ``ignored_prefixes`` are another node's business (e.g.
    ``named_poses.`` for a node without named poses). rclpy keeps a node's overrides only in
    ``Node._parameter_overrides``.
    """
    known = set(known)
    for node in nodes:
        known.update(node._parameters)
    given = {name for node in nodes for name in node._parameter_overrides}
    unknown = sorted(name for name in given
                     if name not in known and not name.startswith(tuple(ignored_prefixes)))
    if unknown:
        raise ParameterError(
            'unknown parameter(s) ' + ', '.join(map(repr, unknown)) + ': no node of ppm_driver '
            'declares them (named poses: the geometry\'s own; see docs/parameters.md)')


def command_line_parameters(args: Sequence[str]) -> List[Tuple[Optional[str], str, Any]]:
    """Return the ``-p [node:]name:=value`` items of the ROS arguments, values parsed as YAML.

    rclpy drops a ``-p`` whose type differs from the parameter file's value of the same name
    without a word; :func:`check_command_line_parameters` uses these to notice.
    """
    items, inside = [], False
    iterator = iter(args)
    for arg in iterator:
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param'):
            rule = next(iterator, '')
            name, separator, text = rule.partition(':=')
            if not separator:
                continue
            node, _, name = name.rpartition(':')
            try:
                value = yaml.safe_load(text)
            except yaml.YAMLError:
                value = text
            items.append((node or None, name, value))
    return items


def check_command_line_parameters(nodes: Sequence[Node], args: Sequence[str]) -> None:
    """Refuse a ``-p`` that did not reach the node declaring it (ParameterError)."""
    for node_name, name, value in command_line_parameters(args):
        for node in nodes:
            if node_name not in (None, node.get_name()) or not node.has_parameter(name):
                continue
            actual = node.get_parameter(name).value
            if not _same_value(actual, value):
                kind = node.get_parameter(name).type_.name.lower()
                raise ParameterError(
                    f'parameter {name!r}: -p {name}:={value!r} was not applied '
                    f'({node.get_fully_qualified_name()} has {actual!r}): the value must be of '
                    f'type {kind}, and a node prefix the node\'s full name')


def _same_value(actual: Any, given: Any) -> bool:
    if isinstance(actual, (list, tuple)) or hasattr(actual, 'tolist'):
        actual = list(actual.tolist() if hasattr(actual, 'tolist') else actual)
        return isinstance(given, list) and len(given) == len(actual) and all(
            _same_value(a, g) for a, g in zip(actual, given))
    if isinstance(actual, bool) or isinstance(given, bool):
        return actual == given and isinstance(actual, bool) == isinstance(given, bool)
    if isinstance(actual, (int, float)) and isinstance(given, (int, float)):
        return float(actual) == float(given)
    return actual == given
