"""Drive presets: a vendor's documented units as axis keys a servo configuration selects.

``drive_preset: maxon_epos4`` at the top of a servo YAML merges the preset's
``axis_defaults`` under every axis: a key the axis gives itself wins.  A preset is a YAML file
with ``description`` and ``axis_defaults``; the shipped ones are ``config/drives/<name>.yaml``
(``maxon_epos4``, ``copley_accelnet``), and the key may also name a preset file by path
(absolute, or relative to the servo YAML).  A preset holds no motor data: revolution-based
units still need each axis's ``counts_per_revolution``.
"""

import pathlib
from typing import Any, Dict, Mapping

import yaml

from ppm_driver.config_paths import ConfigNotFoundError, config_dirs, find_config
from ppm_driver.servo.errors import ServoConfigError

#: Directory of the shipped presets below ``config/``.
PRESET_DIR = 'drives'
#: Keys of a preset file.
PRESET_KEYS = frozenset({'description', 'axis_defaults'})
#: Axis keys a preset may not set (they differ per axis).
PER_AXIS_KEYS = frozenset({'name', 'node_id', 'direction', 'lower_limit', 'upper_limit',
                           'homing_offset'})


def preset_path(name: str, source: str) -> pathlib.Path:
    """Resolve ``drive_preset``: a shipped name, or a path (absolute or beside ``source``)."""
    path = pathlib.Path(name)
    if path.suffix in ('.yaml', '.yml'):
        for candidate in (path, pathlib.Path(source).parent / path):
            if candidate.is_file():
                return candidate
        raise ServoConfigError(f'{source}: drive_preset: no file {name}')
    try:
        found = find_config(f'{PRESET_DIR}/{name}.yaml')
    except ConfigNotFoundError as exc:
        raise ServoConfigError(f'{source}: drive_preset: {exc}') from None
    if found is None:
        searched = ', '.join(str(d / PRESET_DIR) for d in config_dirs())
        raise ServoConfigError(f'{source}: drive_preset: no preset {name!r} (searched '
                               f'{searched})')
    return found


def load_axis_defaults(name: str, source: str, axis_keys: frozenset) -> Dict[str, Any]:
    """Return the ``axis_defaults`` of a preset; ServoConfigError naming the file and key."""
    path = preset_path(name, source)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ServoConfigError(f'{path}: cannot read: {" ".join(str(exc).split())}') from None
    if not isinstance(data, Mapping) or not isinstance(data.get('axis_defaults'), Mapping):
        raise ServoConfigError(f'{path}: a drive preset is a mapping with axis_defaults')
    unknown = sorted(str(key) for key in data if key not in PRESET_KEYS)
    if unknown:
        raise ServoConfigError(f'{path}: unknown key {unknown[0]} (known: '
                               f'{", ".join(sorted(PRESET_KEYS))})')
    defaults = dict(data['axis_defaults'])
    for key in sorted(defaults):
        if key not in axis_keys or key in PER_AXIS_KEYS:
            raise ServoConfigError(f'{path}: axis_defaults.{key} is not an axis key a preset '
                                   f'may set')
    return defaults


def merge_axis(defaults: Mapping[str, Any], axis: Any) -> Any:
    """Return the axis mapping with the preset's defaults under it (the axis's keys win)."""
    if not isinstance(axis, Mapping):
        return axis
    return {**defaults, **axis}
