"""Geometry files: the YAML layout, its parsing into a Geometry, and the loader.

File layout (lengths in metres, or millimetres with top-level ``length_unit: mm``; the unit
applies to every length in the file: links, strokes, pose coordinates and length thresholds;
angles are always radians)::

    name: sorting_cell            # optional, default: the file name without .yaml
    description: free text        # optional
    length_unit: mm               # optional, 'm' (default) or 'mm'
    links: {a: .., l0: .., l1: .., ..., l7: .., l8: .., b3_height: ..}  # l0, l8, b3_height
    derived: {l7: 2 * a * sqrt(2)}  # optional: relations computed if absent, checked if given
    joint_limits: {y1: [lower, upper], y2: [..], y3: [..]}
    assembly_mode: {m: 1, n: 1, q: -1}
    working_mode: {u: 1, w: -1, v: -1}
    named_poses: {home: {y: .., z: .., beta: ..}, pick: .., chute_left: .., chute_right: ..}
    destinations: [{name: .., y: .., z: .., beta: ..}, ...]   # optional, the cell's chutes
    singularity_thresholds: {warn: {field: value, ...}, reject: {...}}  # missing: defaults

``l0`` (Table 3) implies ``l1 = l0 + l6``; ``l8`` only changes the stiffness and is ignored by
the kinematics. ``b3_height`` is the height A3B3 of B3 above the rail of loop II (default
``l1``, the paper's model A_i B_i = l1 for i = 1, 2, 3); the sorting cell's reading of Table 3
puts B3 at ``l0``, l6 below B1 and B2. Every rule below raises GeometryError naming the key
and the file (the rules on values are Geometry's, :mod:`ppm_driver.kinematics.geometry`, the
kinematic checks of the poses :mod:`ppm_driver.kinematics.named_poses`).

* links: positive finite numbers; ``l6 < 2a + l7`` (Eq. (12) then has ``B + C < 0``, which
  keeps beta finite and the meaning of ``q`` fixed); derived relations hold to 1 um.
* joint_limits: finite, lower < upper.  Modes: each sign +1 or -1.
* named_poses and destinations: home, pick, chute_left and chute_right present in one of the
  two; each pose reachable in the working mode, mapped back onto itself by the assembly mode
  (solve_inverse_checked: the two modes describe the same configuration) and not below any
  reject threshold (strokes included). Destination names are unique and differ from the names
  under ``named_poses``; every destination is also a named pose (``Geometry.named_poses``),
  and ``Geometry.destinations`` lists their names in file order.
* singularity_thresholds: known fields, 0 < reject <= warn < inf.
"""

import ast
import math
import operator
import pathlib
from typing import Any, Callable, Dict, Mapping, Tuple

from ppm_driver.kinematics.errors import GeometryError, InvalidInputError
from ppm_driver.kinematics.geometry import Geometry, JOINT_NAMES, LINK_NAMES
from ppm_driver.kinematics.named_poses import check_named_poses
from ppm_driver.kinematics.types import (ANGLE_FIELDS, AssemblyMode, DEFAULT_THRESHOLDS,
                                         MARGIN_FIELDS, Pose, SingularityMargins,
                                         SingularityThresholds, WorkingMode)


OPTIONAL_LINK_NAMES = ('l0', 'l8', 'b3_height')
LENGTH_UNITS = {'m': 1.0, 'mm': 1e-3}
TOP_LEVEL_KEYS = frozenset({'name', 'description', 'length_unit', 'links', 'derived',
                            'joint_limits', 'assembly_mode', 'working_mode', 'named_poses',
                            'destinations', 'singularity_thresholds'})
POSE_KEYS = ('y', 'z', 'beta')

#: [m] largest disagreement accepted between a given length and its derived relation.
DERIVED_TOLERANCE = 1e-6


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# ---------------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------------

def _mapping(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise GeometryError(f'must be a mapping, got {value!r}', key=key)
    return value


def _number(value: Any, key: str) -> float:
    if not (_is_number(value) and math.isfinite(value)):
        raise GeometryError(f'must be a finite number, got {value!r}', key=key)
    return float(value)


def _unknown_keys(mapping: Mapping[str, Any], allowed, key: str) -> None:
    unknown = sorted(str(name) for name in set(mapping) - set(allowed))
    if unknown:
        raise GeometryError(f'unknown key(s) {", ".join(unknown)} (allowed: '
                            f'{", ".join(sorted(allowed))})', key=key)


_OPERATORS: Dict[type, Callable] = {ast.Add: operator.add, ast.Sub: operator.sub,
                                    ast.Mult: operator.mul, ast.Div: operator.truediv,
                                    ast.Pow: operator.pow, ast.USub: operator.neg,
                                    ast.UAdd: operator.pos}
_FUNCTIONS = {'sqrt': math.sqrt, 'sin': math.sin, 'cos': math.cos, 'tan': math.tan}


def evaluate_relation(expression: str, values: Mapping[str, float]) -> float:
    """Evaluate an arithmetic relation such as ``'2 * a * sqrt(2)'`` over link values.

    Allowed: numbers, link names, ``pi``, + - * / **, parentheses and sqrt/sin/cos/tan.
    Raises ValueError for anything else (the caller turns it into a GeometryError).
    """
    names = dict(values, pi=math.pi)

    def walk(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant) and _is_number(node.value):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id not in names:
                raise ValueError(f'unknown name {node.id!r}')
            return names[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](walk(node.left), walk(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](walk(node.operand))
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _FUNCTIONS and len(node.args) == 1 and not node.keywords):
            return _FUNCTIONS[node.func.id](walk(node.args[0]))
        raise ValueError(f'unsupported expression element {ast.dump(node)}')

    try:
        tree = ast.parse(str(expression), mode='eval')
        result = walk(tree)
    except (SyntaxError, ZeroDivisionError, OverflowError, TypeError) as error:
        raise ValueError(str(error)) from None
    if not math.isfinite(result):
        raise ValueError(f'{expression!r} is not finite')
    return result


def _parse_links(data: Mapping[str, Any]) -> Dict[str, float]:
    """Return the link lengths in file units, derived relations applied and checked."""
    links = _mapping(data.get('links'), 'links')
    allowed = LINK_NAMES + OPTIONAL_LINK_NAMES
    _unknown_keys(links, allowed, 'links')
    values = {}
    for name, value in links.items():
        if not (_is_number(value) and math.isfinite(value) and value > 0.0):
            raise GeometryError(f'must be a positive finite length, got {value!r}',
                                key=f'links.{name}')
        values[name] = float(value)
    given_relations = _mapping(data.get('derived', {}), 'derived')
    _unknown_keys(given_relations, allowed, 'derived')
    relations = {name: (str(expression), f'derived.{name}')
                 for name, expression in given_relations.items()}
    if 'l0' in values and 'l1' not in relations:
        relations['l1'] = ('l0 + l6', 'links.l0')   # Table 3's definition of l0
    pending = dict(relations)
    while pending:
        ready = [name for name, (expression, _) in pending.items()
                 if not (_names_in(expression) & set(pending))]
        if not ready:
            raise GeometryError(f'circular relations: {", ".join(sorted(pending))}',
                                key='derived')
        for name in ready:
            expression, key = pending.pop(name)
            try:
                result = evaluate_relation(expression, values)
            except ValueError as error:
                raise GeometryError(f'cannot evaluate {expression!r}: {error}',
                                    key=key) from None
            if name in values and abs(values[name] - result) > _derived_tolerance(data):
                raise GeometryError(
                    f'{name} = {values[name]!r} contradicts {name} = {expression} = '
                    f'{result!r}', key=key)
            if not result > 0.0:
                raise GeometryError(f'{name} = {expression} = {result!r} is not a positive '
                                    'length', key=key)
            values[name] = result
    for name in LINK_NAMES:
        if name not in values:
            raise GeometryError(f'required link length {name} is missing', key=f'links.{name}')
    return values


def _names_in(expression: str) -> set:
    """Return the names an expression refers to (empty if it does not parse)."""
    try:
        tree = ast.parse(expression, mode='eval')
    except SyntaxError:
        return set()
    return {node.id for node in ast.walk(tree)
            if isinstance(node, ast.Name) and node.id not in _FUNCTIONS}


def _derived_tolerance(data: Mapping[str, Any]) -> float:
    return DERIVED_TOLERANCE / LENGTH_UNITS.get(data.get('length_unit', 'm'), 1.0)


def _parse_mode(data: Mapping[str, Any], key: str, names: Tuple[str, ...], cls):
    mapping = _mapping(data.get(key), key)
    _unknown_keys(mapping, names, key)
    signs = []
    for name in names:
        value = mapping.get(name)
        if isinstance(value, bool) or value not in (1, -1):
            raise GeometryError(f'must be +1 or -1, got {value!r}', key=f'{key}.{name}')
        signs.append(int(value))
    return cls(*signs)


def _parse_thresholds(data: Mapping[str, Any], scale: float) -> SingularityThresholds:
    key = 'singularity_thresholds'
    section = _mapping(data.get(key, {}), key)
    _unknown_keys(section, ('warn', 'reject'), key)
    levels = {}
    for level in ('warn', 'reject'):
        given = _mapping(section.get(level, {}), f'{key}.{level}')
        _unknown_keys(given, MARGIN_FIELDS, f'{key}.{level}')
        values = getattr(DEFAULT_THRESHOLDS, level).as_dict()
        for name, value in given.items():
            number = _number(value, f'{key}.{level}.{name}')
            if not number > 0.0:
                raise GeometryError(f'must be > 0, got {value!r}', key=f'{key}.{level}.{name}')
            values[name] = number if name in ANGLE_FIELDS else number * scale
        levels[level] = SingularityMargins(**values)
    try:
        return SingularityThresholds(**levels)
    except InvalidInputError as error:
        field = str(error).split(':')[0].split('.')[-1]
        raise GeometryError(str(error).split(': ', 1)[-1],
                            key=f'{key}.{field}') from None


def _parse_pose(entry: Any, key: str, scale: float, extra: Tuple[str, ...] = ()) -> Pose:
    entry = _mapping(entry, key)
    _unknown_keys(entry, POSE_KEYS + extra, key)
    y, z, beta = (_number(entry.get(axis), f'{key}.{axis}') for axis in POSE_KEYS)
    return Pose(y * scale, z * scale, beta)


def _parse_destinations(section: Any, named: Mapping[str, Pose],
                        scale: float) -> Dict[str, Pose]:
    """Return the destinations {name: pose} in file order (names checked, poses parsed)."""
    if not isinstance(section, list):
        raise GeometryError(f'must be a list of {{name, y, z, beta}}, got {section!r}',
                            key='destinations')
    destinations: Dict[str, Pose] = {}
    for index, entry in enumerate(section):
        key = f'destinations[{index}]'
        name = _mapping(entry, key).get('name')
        if not isinstance(name, str) or not name:
            raise GeometryError(f'needs a non-empty string name, got {name!r}',
                                key=f'{key}.name')
        if name in named:
            raise GeometryError(f'{name!r} is also under named_poses (one name, one pose)',
                                key=f'{key}.name')
        if name in destinations:
            raise GeometryError(f'destination {name!r} is listed twice', key=f'{key}.name')
        destinations[name] = _parse_pose(entry, key, scale, extra=('name',))
    return destinations


def geometry_from_mapping(data: Any, source: str = '<mapping>') -> Geometry:
    """Build and validate a Geometry from a parsed YAML mapping; raise GeometryError.

    ``source`` (the file name) appears in the error message and gives the default name.
    """
    try:
        return check_named_poses(_from_mapping(data, source))
    except GeometryError as error:
        if error.source:
            raise
        raise GeometryError(error.reason, key=error.key, source=source) from None


def _from_mapping(data: Mapping[str, Any], source: str) -> Geometry:
    data = _mapping(data, '(top level)')
    _unknown_keys(data, TOP_LEVEL_KEYS, '(top level)')
    unit = data.get('length_unit', 'm')
    if unit not in LENGTH_UNITS:
        raise GeometryError(f"must be 'm' or 'mm', got {unit!r}", key='length_unit')
    scale = LENGTH_UNITS[unit]
    links = _parse_links(data)
    limits_section = _mapping(data.get('joint_limits'), 'joint_limits')
    _unknown_keys(limits_section, JOINT_NAMES, 'joint_limits')
    limits = []
    for joint in JOINT_NAMES:
        pair = limits_section.get(joint)
        key = f'joint_limits.{joint}'
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise GeometryError(f'must be [lower, upper], got {pair!r}', key=key)
        lower, upper = (_number(x, key) for x in pair)
        if not lower < upper:
            raise GeometryError(f'lower {lower!r} must be below upper {upper!r} {unit}', key=key)
        limits.append((lower * scale, upper * scale))
    poses = {str(name): _parse_pose(entry, f'named_poses.{name}', scale)
             for name, entry in _mapping(data.get('named_poses'), 'named_poses').items()}
    destinations = _parse_destinations(data.get('destinations', []), poses, scale)
    poses.update(destinations)
    name = data.get('name', pathlib.Path(source).stem if source != '<mapping>' else 'custom')
    if not isinstance(name, str) or not name:
        raise GeometryError(f'must be a non-empty string, got {name!r}', key='name')
    assembly_mode = _parse_mode(data, 'assembly_mode', ('m', 'n', 'q'), AssemblyMode)
    working_mode = _parse_mode(data, 'working_mode', ('u', 'w', 'v'), WorkingMode)
    return Geometry(**{link: links[link] * scale for link in LINK_NAMES},
                    joint_limits=tuple(limits),
                    assembly_mode=assembly_mode,
                    working_mode=working_mode,
                    named_poses=poses,
                    thresholds=_parse_thresholds(data, scale),
                    name=name,
                    b3_height=links['b3_height'] * scale if 'b3_height' in links else None,
                    destinations=tuple(destinations))


def load_geometry(name_or_path: str) -> Geometry:
    """Load a geometry: a shipped name ('paper_example', 'sorting_cell') or a YAML path."""
    import yaml   # only the loader needs it; the solvers stay numpy-only

    from ppm_driver.config_paths import resolve_named_or_path
    try:
        path = resolve_named_or_path(str(name_or_path), 'geometry')
    except FileNotFoundError as error:
        raise GeometryError(str(error), source=str(name_or_path)) from None
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise GeometryError(f'cannot read YAML: {" ".join(str(error).split())}',
                            source=str(path)) from None
    return geometry_from_mapping(data, source=str(path))
