"""Every rosdep key of both package.xml files resolves for Ubuntu 24.04 + Jazzy.

Checked offline with ``../shared/tools/rosdep-check`` (rosdep from PyPI against a snapshot of
ROS's rosdistro database), as ``rosdep install`` resolves them on a real Jazzy machine. The keys
that the database lacks come from the repository's own rules file, ``rosdep/ppm_driver.yaml``,
which docs/installation.md tells a user to add to ``/etc/ros/rosdep/sources.list.d/``. Skipped
where ``../shared`` is absent (a user's clone).
"""

import os
import pathlib
import subprocess
import xml.etree.ElementTree as ElementTree
from typing import List

import pytest
import yaml

REPO = pathlib.Path(__file__).resolve().parents[2]
ROSDEP_CHECK = REPO.parent / 'shared' / 'tools' / 'rosdep-check'
RULES_FILE = REPO / 'rosdep' / 'ppm_driver.yaml'
PACKAGE_PATHS = ('.', 'ppm_interfaces')
#: Where rosdep-check keeps its venv with rosdep (installed from PyPI on the first run).
ROSDEP_VENV = REPO / '.cache' / 'rosdep-check-venv'
#: Longest wait for one rosdep-check run [s] (the first one installs rosdep).
CHECK_TIMEOUT = 300.0
#: The dependency tags of package format 3 that rosdep resolves.
DEPENDENCY_TAGS = ('depend', 'build_depend', 'buildtool_depend', 'exec_depend',
                   'test_depend', 'build_export_depend', 'doc_depend')

pytestmark = pytest.mark.skipif(
    not ROSDEP_CHECK.is_file(),
    reason=f'{ROSDEP_CHECK} is absent (../shared exists on developers\' machines and CI only)')


def rosdep_check(*args: str) -> subprocess.CompletedProcess:
    """Run rosdep-check from the repository root; return its outcome (output on stdout).

    Without AMENT_PREFIX_PATH: ``rosdep keys --ignore-src`` would skip every key that is a
    package of the venv's ament index (rclpy, std_msgs, ...) instead of resolving it.
    """
    environment = {name: value for name, value in os.environ.items()
                   if name not in ('AMENT_PREFIX_PATH', 'ROS_PACKAGE_PATH', 'CMAKE_PREFIX_PATH')}
    environment['ROSDEP_CHECK_VENV'] = str(ROSDEP_VENV)
    return subprocess.run(
        ['bash', str(ROSDEP_CHECK), *args], cwd=REPO, stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=CHECK_TIMEOUT,
        env=environment)


def package_keys(package_xml: pathlib.Path) -> List[str]:
    """Return the dependency keys of a package.xml, in file order."""
    root = ElementTree.parse(package_xml).getroot()
    return [element.text.strip() for tag in DEPENDENCY_TAGS for element in root.iter(tag)]


def rules_keys() -> List[str]:
    """Return the keys the repository's rules file defines."""
    return list(yaml.safe_load(RULES_FILE.read_text(encoding='utf-8')))


def test_every_key_of_both_packages_resolves_with_the_rules_file():
    """rosdep-check with the rules file: every key resolves, and each key shows up as ok."""
    result = rosdep_check('--source', str(RULES_FILE), *PACKAGE_PATHS)
    assert result.returncode == 0, result.stdout
    assert 'every key resolves' in result.stdout, result.stdout
    own_packages = {'ppm_driver', 'ppm_interfaces'}
    for path in PACKAGE_PATHS:
        for key in package_keys(REPO / path / 'package.xml'):
            if key not in own_packages:
                assert f'ok   {key} ->' in result.stdout, f'{key} not resolved:\n{result.stdout}'


def test_without_the_rules_file_only_its_keys_fail():
    """Without the rules file exactly the keys it defines (and package.xml uses) fail."""
    result = rosdep_check(*PACKAGE_PATHS)
    assert result.returncode == 1, result.stdout
    failed = {line.split()[1].rstrip(':') for line in result.stdout.splitlines()
              if line.startswith('FAIL ')}
    used = {key for path in PACKAGE_PATHS for key in package_keys(REPO / path / 'package.xml')}
    assert failed == set(rules_keys()) & used, result.stdout
    assert 'python3-ruckig-pip' in failed


def test_every_rule_of_the_file_resolves(tmp_path: pathlib.Path):
    """Each rule of the file resolves to a PyPI package, also those no package.xml uses yet."""
    keys = rules_keys()
    assert keys, f'{RULES_FILE} defines no key'
    package = tmp_path / 'rules_probe'
    package.mkdir()
    depends = '\n'.join(f'  <exec_depend>{key}</exec_depend>' for key in keys)
    (package / 'package.xml').write_text(
        '<?xml version="1.0"?>\n<package format="3">\n  <name>rules_probe</name>\n'
        '  <version>0.0.0</version>\n  <description>probe</description>\n'
        '  <maintainer email="probe@example.invalid">probe</maintainer>\n'
        f'  <license>Apache-2.0</license>\n{depends}\n</package>\n')
    result = rosdep_check('--source', str(RULES_FILE), str(package))
    assert result.returncode == 0, result.stdout
    for key in keys:
        assert f'ok   {key} ->' in result.stdout, result.stdout
