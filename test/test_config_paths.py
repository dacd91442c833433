"""Shipped config files: found in the source tree, the ament index, the override; else named.

The installed layouts are real directory trees in tmp_path (an ament index marker and a share
directory, as colcon's install space has them) read by the real ament_index_python; only the
module's idea of where its source tree is, and sys.prefix, are pointed elsewhere.
"""

import pathlib
import sys

import pytest

from ppm_driver import config_paths
from ppm_driver.config_paths import (CONFIG_DIR_ENV, ConfigNotFoundError, config_dirs,
                                     find_config, resolve_named_or_path, search_places)
from ppm_driver.kinematics import GeometryError, load_geometry

REPO = pathlib.Path(__file__).resolve().parent.parent
GEOMETRY = 'geometry/sorting_cell.yaml'


def make_prefix(root: pathlib.Path, files=(GEOMETRY,)) -> pathlib.Path:
    """Create an install prefix with ppm_driver in its ament index and ``files`` in config/."""
    marker = root / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'ppm_driver'
    marker.parent.mkdir(parents=True)
    marker.write_text('')
    for relative in files:
        path = root / 'share' / 'ppm_driver' / 'config' / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text((REPO / 'config' / relative).read_text())
    return root


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """Make the module look imported from an install space: no source tree, empty sys.prefix."""
    site_packages = tmp_path / 'site-packages'
    site_packages.mkdir()
    monkeypatch.setattr(config_paths, '_SOURCE_ROOT', site_packages)
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'empty_prefix'))
    monkeypatch.delenv(CONFIG_DIR_ENV, raising=False)
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    return tmp_path


def test_the_source_tree_comes_first_in_a_checkout(monkeypatch):
    """From this checkout, config/ of the repository is the first directory."""
    monkeypatch.delenv(CONFIG_DIR_ENV, raising=False)
    assert config_dirs()[0] == REPO / 'config'
    assert find_config(GEOMETRY) == REPO / 'config' / GEOMETRY


def test_an_installed_package_finds_its_share_directory_through_the_index(
        installed, monkeypatch):
    """Installed: the file comes from <prefix>/share/ppm_driver/config of AMENT_PREFIX_PATH."""
    prefix = make_prefix(installed / 'install' / 'ppm_driver')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{installed / "other"}:{prefix}')
    assert config_dirs() == [prefix / 'share' / 'ppm_driver' / 'config']
    assert find_config(GEOMETRY) == prefix / 'share' / 'ppm_driver' / 'config' / GEOMETRY
    assert load_geometry('sorting_cell').name == load_geometry(REPO / 'config' / GEOMETRY).name


def test_the_first_prefix_with_the_package_wins(installed, monkeypatch):
    """An overlay's share directory shadows the underlay's, as ament's lookup does."""
    overlay = make_prefix(installed / 'overlay')
    underlay = make_prefix(installed / 'underlay', files=(GEOMETRY, 'motion.yaml'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{overlay}:{underlay}')
    assert find_config(GEOMETRY).is_relative_to(overlay)
    assert find_config('motion.yaml') is None   # the index gives one share directory


def test_not_found_names_every_place_searched(installed, monkeypatch):
    """Without AMENT_PREFIX_PATH the error says so, and names the other places."""
    with pytest.raises(ConfigNotFoundError) as error:
        resolve_named_or_path('sorting_cell', 'geometry')
    message = str(error.value)
    assert "'sorting_cell' is neither a file nor a shipped geometry name" in message
    assert 'AMENT_PREFIX_PATH is not set' in message
    assert f'{installed / "site-packages"} (not a source tree)' in message
    assert str(installed / 'empty_prefix' / 'share' / 'ppm_driver' / 'config') in message
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(installed))
    with pytest.raises(GeometryError, match=r'no ppm_driver in AMENT_PREFIX_PATH='):
        load_geometry('sorting_cell')


def test_without_ament_index_python_the_index_is_skipped_with_the_reason(
        installed, monkeypatch):
    """ament_index_python not importable: the other places still work, the reason is named."""
    monkeypatch.setitem(sys.modules, 'ament_index_python.packages', None)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(make_prefix(installed / 'prefix')))
    assert '(ament index: ament_index_python is not installed)' in search_places()
    assert config_dirs() == []
    fallback = make_prefix(installed / 'empty_prefix')
    assert find_config(GEOMETRY) == fallback / 'share' / 'ppm_driver' / 'config' / GEOMETRY


def test_the_override_directory_comes_first_and_must_exist(tmp_path, monkeypatch):
    """PPM_DRIVER_CONFIG_DIR shadows every shipped file; naming no directory is an error."""
    (tmp_path / 'geometry').mkdir()
    (tmp_path / GEOMETRY).write_text((REPO / 'config' / GEOMETRY).read_text())
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path))
    assert find_config(GEOMETRY) == tmp_path / GEOMETRY
    assert find_config('motion.yaml') == REPO / 'config' / 'motion.yaml'
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path / 'missing'))
    with pytest.raises(ConfigNotFoundError, match='PPM_DRIVER_CONFIG_DIR=.*missing is not a'):
        find_config(GEOMETRY)


def test_a_path_is_returned_as_given(tmp_path):
    """A path to an existing file is taken as it is, whatever the shipped names."""
    path = tmp_path / 'cell.yaml'
    path.write_text('x: 1\n')
    assert resolve_named_or_path(str(path), 'geometry') == path


def test_every_loader_names_a_missing_override_directory_in_its_own_error(monkeypatch):
    """Geometry, motion and servo loaders raise their layer's config error, not a traceback."""
    from ppm_driver.motion import load_motion_config, MotionConfigError
    from ppm_driver.servo import load_servo_config, ServoConfigError
    monkeypatch.setenv(CONFIG_DIR_ENV, '/nonexistent/ppm_config')
    for load, name, error in ((load_geometry, 'sorting_cell', GeometryError),
                              (load_motion_config, 'motion', MotionConfigError),
                              (load_servo_config, 'servo', ServoConfigError)):
        with pytest.raises(error, match='PPM_DRIVER_CONFIG_DIR=/nonexistent/ppm_config is not'):
            load(name)
