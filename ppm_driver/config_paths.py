"""Find the configuration files shipped with ppm_driver (usable by every layer).

Config, geometry and EDS files live in ``config/`` of the source tree and are installed into
the package's share directory (``data_files`` in setup.py). A shipped file is looked up in:

1. the directory named by the environment variable ``PPM_DRIVER_CONFIG_DIR`` (when set, it
   must exist);
2. ``config/`` of the source tree, when this module is imported from a checkout (development,
   ``pip install -e``, ``colcon build --symlink-install``);
3. ``config/`` of the package's share directory in the ament index,
   ``get_package_share_directory('ppm_driver')`` (a colcon install: the first prefix of
   ``AMENT_PREFIX_PATH`` that has the package);
4. ``<sys.prefix>/share/ppm_driver/config`` (``pip install`` into a venv without an index).

``ament_index_python`` comes with rclpy; without it, or without ``AMENT_PREFIX_PATH``, step 3
is skipped and the error of a file not found says why.
"""

import os
import pathlib
import sys
from typing import List, Optional, Tuple

PACKAGE = 'ppm_driver'
CONFIG_DIR_ENV = 'PPM_DRIVER_CONFIG_DIR'
_SOURCE_ROOT = pathlib.Path(__file__).resolve().parent.parent


class ConfigNotFoundError(FileNotFoundError):
    """A shipped config file was not found; the message names every place searched."""


def _source_config() -> Optional[pathlib.Path]:
    """Return ``config/`` of the checkout this module is imported from, if it is one."""
    if (_SOURCE_ROOT / 'package.xml').is_file() and (_SOURCE_ROOT / 'setup.py').is_file():
        return _SOURCE_ROOT / 'config'
    return None


def _ament_share_config() -> pathlib.Path:
    """Return ``config/`` of the package's share directory in the ament index.

    Raises LookupError saying why there is none (no ament_index_python, no
    AMENT_PREFIX_PATH, the package not in the index).
    """
    try:
        from ament_index_python.packages import (get_package_share_directory,
                                                 PackageNotFoundError)
    except ImportError:
        raise LookupError('ament index: ament_index_python is not installed') from None
    try:
        return pathlib.Path(get_package_share_directory(PACKAGE)) / 'config'
    except PackageNotFoundError:
        prefixes = os.environ.get('AMENT_PREFIX_PATH', '')
        raise LookupError(f'ament index: no {PACKAGE} in AMENT_PREFIX_PATH={prefixes}') from None
    except OSError:    # ament_index_python: AMENT_PREFIX_PATH not set or empty
        raise LookupError('ament index: AMENT_PREFIX_PATH is not set') from None


def _places() -> List[Tuple[Optional[pathlib.Path], str]]:
    """Return (directory or None, how it is named) of every place, in search order."""
    places: List[Tuple[Optional[pathlib.Path], str]] = []
    override = os.environ.get(CONFIG_DIR_ENV)
    if override:
        places.append((pathlib.Path(override), f'{override} ({CONFIG_DIR_ENV})'))
    source = _source_config()
    places.append((source, str(source) if source else f'{_SOURCE_ROOT} (not a source tree)'))
    try:
        share = _ament_share_config()
        places.append((share, str(share)))
    except LookupError as reason:
        places.append((None, f'({reason})'))
    fallback = pathlib.Path(sys.prefix) / 'share' / PACKAGE / 'config'
    places.append((fallback, str(fallback)))
    return places


def search_places() -> List[str]:
    """Return every place a shipped file is searched, in order, with why any is not used."""
    return [name for _, name in _places()]


def config_dirs() -> List[pathlib.Path]:
    """Return the existing config directories in search order, without repeats.

    Raises ConfigNotFoundError when ``PPM_DRIVER_CONFIG_DIR`` is set to no directory: an
    explicit choice is never silently replaced by the shipped files.
    """
    override = os.environ.get(CONFIG_DIR_ENV)
    if override and not pathlib.Path(override).is_dir():
        raise ConfigNotFoundError(f'{CONFIG_DIR_ENV}={override} is not a directory')
    found, seen = [], set()
    for path, _ in _places():
        if path is not None and path.is_dir() and path.resolve() not in seen:
            seen.add(path.resolve())
            found.append(path)
    return found


def find_config(relative: str) -> Optional[pathlib.Path]:
    """Return the first shipped file ``relative`` (e.g. ``geometry/sorting_cell.yaml``)."""
    for directory in config_dirs():
        path = directory / relative
        if path.is_file():
            return path
    return None


def resolve_named_or_path(name_or_path: str, subdir: str, suffix: str = '.yaml') -> pathlib.Path:
    """Resolve a config given either as a path to a file or as a shipped name.

    ``resolve_named_or_path('sorting_cell', 'geometry')`` finds
    ``config/geometry/sorting_cell.yaml``; an existing path is returned as given.
    Raises ConfigNotFoundError (a FileNotFoundError) naming every place searched.
    """
    path = pathlib.Path(name_or_path)
    if path.is_file():
        return path
    relative = f'{subdir}/{name_or_path}{suffix}'
    found = find_config(relative)
    if found is None:
        raise ConfigNotFoundError(
            f'{name_or_path!r} is neither a file nor a shipped '
            f'{"config" if subdir in ("", ".") else subdir} name '
            f'(no {relative}; searched: ' + '; '.join(search_places()) + ')')
    return found
