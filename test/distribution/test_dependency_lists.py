"""The package's dependencies are listed alike in package.xml, setup.py and the requirements.

Every module ppm_driver imports is the standard library's, the package's own, a ROS package
that package.xml names (rosdep key = package name), or a PyPI project that setup.py's
install_requires, tools/requirements.txt and package.xml (through its rosdep key) all list.
"""

import ast
import re
import sys
import xml.etree.ElementTree as ElementTree
from typing import Set

from .packaging_helpers import REPO

#: Import name -> (PyPI project, rosdep key) of the non-ROS dependencies.
PYPI_DEPENDENCIES = {
    'numpy': ('numpy', 'python3-numpy'),
    'yaml': ('pyyaml', 'python3-yaml'),
    'ruckig': ('ruckig', 'python3-ruckig-pip'),
    'can': ('python-can', 'python3-can'),
    'canopen': ('canopen', 'canopen-pip'),
    'matplotlib': ('matplotlib', 'python3-matplotlib'),
}


def imported_top_level_modules() -> Set[str]:
    """Return the top-level names of every module the package's sources import."""
    names = set()
    for path in (REPO / 'ppm_driver').rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - {'ppm_driver'}


def exec_dependencies() -> Set[str]:
    """Return the exec_depend and depend keys of the root package.xml."""
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    return {element.text.strip() for tag in ('exec_depend', 'depend') for element in
            root.iter(tag)}


def install_requires() -> Set[str]:
    """Return the requirements setup.py installs (read from its source, not by running it)."""
    tree = ast.parse((REPO / 'setup.py').read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'install_requires':
            return set(ast.literal_eval(node.value))
    raise AssertionError('setup.py has no install_requires')


def requirements() -> Set[str]:
    """Return the project names of tools/requirements.txt (extras and versions removed)."""
    lines = (REPO / 'tools' / 'requirements.txt').read_text(encoding='utf-8').splitlines()
    return {re.split(r'[\[<>=;\s]', line.strip())[0] for line in lines
            if line.strip() and not line.startswith('#')}


def test_every_imported_module_is_a_declared_dependency():
    """Each third-party import is a ROS package of package.xml or a known PyPI dependency."""
    imported = imported_top_level_modules()
    assert {'rclpy', 'numpy', 'ruckig', 'canopen'} <= imported, imported
    keys = exec_dependencies()
    for module in sorted(imported):
        if module in PYPI_DEPENDENCIES:
            continue
        assert module in keys, f'ppm_driver imports {module}: package.xml has no key for it'


def test_each_pypi_dependency_is_in_all_three_lists():
    """setup.py, tools/requirements.txt and package.xml name the same PyPI dependencies."""
    keys, required, listed = exec_dependencies(), install_requires(), requirements()
    for module, (project, key) in PYPI_DEPENDENCIES.items():
        assert project in required, f'{project} ({module}) missing from install_requires'
        assert project in listed, f'{project} ({module}) missing from tools/requirements.txt'
        assert key in keys, f'{key} ({module}) missing from package.xml'
    assert required - {'setuptools'} == {project for project, _ in PYPI_DEPENDENCIES.values()}
