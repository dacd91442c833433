"""Find the configuration files shipped with ppm_driver (stdlib only, usable by every layer).

Search order for a shipped file:

1. the directory named by the environment variable ``PPM_DRIVER_CONFIG_DIR``;
2. ``config/`` of the source tree (an editable install or a checkout);
3. ``<prefix>/share/ppm_driver/config`` (a colcon or pip install, ``data_files`` in setup.py).
"""

import os
import pathlib
import sys
from typing import List, Optional

CONFIG_DIR_ENV = 'PPM_DRIVER_CONFIG_DIR'
_SOURCE_CONFIG = pathlib.Path(__file__).resolve().parent.parent / 'config'


def config_dirs() -> List[pathlib.Path]:
    """Return the existing config directories, most specific first."""
    candidates = []
    override = os.environ.get(CONFIG_DIR_ENV)
    if override:
        candidates.append(pathlib.Path(override))
    candidates.append(_SOURCE_CONFIG)
    candidates.append(pathlib.Path(sys.prefix) / 'share' / 'ppm_driver' / 'config')
    return [path for path in candidates if path.is_dir()]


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
    Raises ``FileNotFoundError`` naming what was searched.
    """
    path = pathlib.Path(name_or_path)
    if path.is_file():
        return path
    found = find_config(f'{subdir}/{name_or_path}{suffix}')
    if found is not None:
        return found
    searched = ', '.join(str(d / subdir) for d in config_dirs()) or '(no config directory)'
    raise FileNotFoundError(
        f'{name_or_path!r} is neither a file nor a shipped {subdir} name (searched {searched})')
