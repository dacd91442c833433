"""The package's layers import one way, read from the source with ``ast`` (nothing is imported).

The layers, lowest first, and what each may import from the package, are the table
``MAY_IMPORT`` below (docs/architecture.md draws it). Each rule is one checker that returns
the offending imports as text, and one test; ``test_each_checker_catches_a_bad_example`` feeds
every checker a small tree with one violation, so a checker that finds nothing is caught too.
"""

import ast
import pathlib
import re
import sys
from typing import Callable, Dict, FrozenSet, Iterator, List, NamedTuple, Set, Tuple

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = 'ppm_driver'

#: The layers of the package, lowest first: the first part of a module's name below the package.
LAYER_ORDER = ('config_paths', 'rt', 'child_process', 'cia402', 'canbus', 'device_file',
               'kinematics', 'motion', 'servo', 'fake_drives', 'cell', 'nodes')

#: The layers each layer may import (its own always); every entry lies lower in LAYER_ORDER.
MAY_IMPORT: Dict[str, FrozenSet[str]] = {
    'config_paths': frozenset(),
    'rt': frozenset(),
    'child_process': frozenset({'rt'}),
    'cia402': frozenset(),
    'canbus': frozenset({'config_paths', 'rt', 'child_process'}),
    'device_file': frozenset({'cia402'}),
    'kinematics': frozenset({'config_paths'}),
    'motion': frozenset({'config_paths', 'rt', 'kinematics'}),
    'servo': frozenset({'config_paths', 'rt', 'child_process', 'cia402', 'canbus',
                        'device_file'}),
    'fake_drives': frozenset({'config_paths', 'rt', 'child_process', 'cia402', 'canbus',
                              'device_file'}),
    'cell': frozenset({'config_paths', 'rt', 'cia402', 'kinematics', 'motion', 'servo'}),
    'nodes': frozenset(LAYER_ORDER[:-1]),
}

#: Top-level names of ROS client libraries and generated interfaces (only nodes/ imports them).
ROS_MODULE = re.compile(r'^(rclpy|rcl_interfaces|ppm_interfaces|rosidl\w*|\w+_msgs|\w+_srvs)$')

#: Third-party packages the CiA 402 profile must not need (it is tables, without a bus).
BUS_LIBRARIES = frozenset({'can', 'canopen'})

#: Third-party packages kinematics may import (besides the standard library), and where.
KINEMATICS_THIRD_PARTY: Dict[str, FrozenSet[str]] = {
    'numpy': frozenset({'*'}),
    'yaml': frozenset({'ppm_driver.kinematics.geometry_file'}),
    'matplotlib': frozenset({'ppm_driver.kinematics.workspace'}),
}

#: When an import runs: loading the module, calling a function, or never (type checkers only).
LOAD, CALL, TYPING = 'load', 'call', 'typing'

#: The trees outside the package whose imports must use public names only.
OUTSIDE_TREES = ('test', 'tools', 'bench')


class Import(NamedTuple):
    """One import of a module: the importing module, the imported module and how it is done."""

    importer: str
    target: str
    names: Tuple[str, ...]
    line: int
    when: str
    path: pathlib.Path

    def __str__(self) -> str:
        """Return ``importer:line -> target`` for messages."""
        imported = f' ({", ".join(self.names)})' if self.names else ''
        return f'{self.importer}:{self.line} -> {self.target}{imported}'


def module_name(path: pathlib.Path, root: pathlib.Path) -> str:
    """Return the dotted name of the module at ``path`` below ``root``."""
    parts = list(path.relative_to(root).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def is_type_checking(test: ast.expr) -> bool:
    """Return whether an ``if`` condition is ``TYPE_CHECKING`` (or ``typing.TYPE_CHECKING``)."""
    return ((isinstance(test, ast.Name) and test.id == 'TYPE_CHECKING')
            or (isinstance(test, ast.Attribute) and test.attr == 'TYPE_CHECKING'))


def import_nodes(tree: ast.AST, when: str = LOAD) -> Iterator[Tuple[ast.stmt, str]]:
    """Yield each import statement of a tree, and when it runs (LOAD, CALL or TYPING).

    Imports in class bodies, ``try`` and ``if`` blocks run when the module is loaded; those in
    a function body when it is called; those under ``if TYPE_CHECKING:`` for type checkers only.
    """
    for child in ast.iter_child_nodes(tree):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child, when
        elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            yield from import_nodes(child, TYPING if when == TYPING else CALL)
        elif isinstance(child, ast.If) and is_type_checking(child.test):
            for statement in child.body:
                yield from import_nodes(ast.Module(body=[statement], type_ignores=[]), TYPING)
            for statement in child.orelse:
                yield from import_nodes(ast.Module(body=[statement], type_ignores=[]), when)
        else:
            yield from import_nodes(child, when)


def imports_of(path: pathlib.Path, root: pathlib.Path) -> List[Import]:
    """Return the imports of one source file (relative imports resolved) below ``root``.

    ``from a import b`` is an import of the module ``a.b`` where ``b`` is a module or package
    of the tree, else of ``a`` (with the name ``b``).
    """
    importer = module_name(path, root)
    package = importer if path.name == '__init__.py' else importer.rpartition('.')[0]
    found = []
    for node, when in import_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.extend(Import(importer, alias.name, (), node.lineno, when, path)
                         for alias in node.names)
            continue
        base = node.module or ''
        if node.level:
            anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
            base = '.'.join(anchor + ([node.module] if node.module else []))
        for alias in node.names:
            candidate = root.joinpath(*f'{base}.{alias.name}'.split('.'))
            if candidate.with_suffix('.py').is_file() or (candidate / '__init__.py').is_file():
                found.append(Import(importer, f'{base}.{alias.name}', (), node.lineno, when,
                                    path))
            else:
                found.append(Import(importer, base, (alias.name,), node.lineno, when, path))
    return found


def package_imports(root: pathlib.Path) -> List[Import]:
    """Return every import (module level or not) of every module of the package below root."""
    return [found for path in sorted((root / PACKAGE).rglob('*.py'))
            for found in imports_of(path, root)]


def layer_of(module: str) -> str:
    """Return the layer of a module of the package ('' for the package's own ``__init__``)."""
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else ''


def top_level(module: str) -> str:
    """Return the top-level package of a dotted module name."""
    return module.split('.')[0]


def check_imports_point_down(root: pathlib.Path) -> List[str]:
    """Return each import of the package that reaches a layer MAY_IMPORT does not allow."""
    offending = []
    for found in package_imports(root):
        source, target = layer_of(found.importer), layer_of(found.target)
        if top_level(found.target) != PACKAGE or not source or not target or source == target:
            continue
        if source not in MAY_IMPORT:
            offending.append(f'{found}: {source!r} is no layer of LAYER_ORDER')
        elif target not in MAY_IMPORT[source]:
            offending.append(f'{found}: {source} may not import {target}')
    return offending


def check_no_ros_below_nodes(root: pathlib.Path) -> List[str]:
    """Return each import of a ROS client library or interface outside ``nodes/``."""
    return [str(found) for found in package_imports(root)
            if layer_of(found.importer) != 'nodes' and ROS_MODULE.match(top_level(found.target))]


def check_cia402_needs_no_bus(root: pathlib.Path) -> List[str]:
    """Return each import of python-can or canopen in ``cia402/``."""
    return [str(found) for found in package_imports(root)
            if layer_of(found.importer) == 'cia402' and top_level(found.target) in BUS_LIBRARIES]


def check_kinematics_third_party(root: pathlib.Path) -> List[str]:
    """Return each import in ``kinematics/`` of a package other than stdlib and the allowed."""
    offending = []
    for found in package_imports(root):
        name = top_level(found.target)
        if (layer_of(found.importer) != 'kinematics' or name == PACKAGE
                or name in sys.stdlib_module_names):
            continue
        where = KINEMATICS_THIRD_PARTY.get(name, frozenset())
        if '*' not in where and found.importer not in where:
            offending.append(f'{found}: kinematics may import {sorted(KINEMATICS_THIRD_PARTY)} '
                             'and the standard library only (each where the table says)')
    return offending


def is_private(name: str) -> bool:
    """Return whether a name is private to its module (a leading underscore, not a dunder)."""
    return name.startswith('_') and not (name.startswith('__') and name.endswith('__'))


def check_outside_uses_public_names(root: pathlib.Path) -> List[str]:
    """Return each import under test/, tools/, bench/ of an underscore name of the package."""
    offending = []
    for tree in OUTSIDE_TREES:
        for path in sorted((root / tree).rglob('*.py')):
            for found in imports_of(path, root):
                if top_level(found.target) != PACKAGE:
                    continue
                private = [part for part in found.target.split('.') + list(found.names)
                           if is_private(part)]
                if private:
                    offending.append(f'{path.relative_to(root)}:{found.line}: '
                                     f'{found.target} {", ".join(found.names)}'.rstrip())
    return offending


def import_graph(root: pathlib.Path, counted: FrozenSet[str]) -> Dict[str, Set[str]]:
    """Return, per module of the package, the package's modules it imports (``counted`` kinds)."""
    graph: Dict[str, Set[str]] = {}
    for path in sorted((root / PACKAGE).rglob('*.py')):
        graph.setdefault(module_name(path, root), set())
    for found in package_imports(root):
        if found.when in counted and found.target in graph and found.target != found.importer:
            graph[found.importer].add(found.target)
    return graph


def import_circles(graph: Dict[str, Set[str]]) -> List[List[str]]:
    """Return the strongly connected groups of more than one module (Tarjan), each sorted."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    on_stack: Set[str] = set()
    circles = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        on_stack.add(module)
        for imported in sorted(graph[module]):
            if imported not in index:
                visit(imported)
                low[module] = min(low[module], low[imported])
            elif imported in on_stack:
                low[module] = min(low[module], index[imported])
        if low[module] == index[module]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == module:
                    break
            if len(group) > 1:
                circles.append(sorted(group))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return sorted(circles)


def check_no_import_circles(root: pathlib.Path) -> List[str]:
    """Return each group of package modules that import each other in a circle when loaded."""
    return [' <-> '.join(group)
            for group in import_circles(import_graph(root, frozenset({LOAD})))]


def check_no_deferred_import_circles(root: pathlib.Path) -> List[str]:
    """Return each circle closed by an import in a function (one that hides a load-time circle).

    Imports under ``if TYPE_CHECKING:`` do not count: a type hint in both directions is no
    dependency at run time.
    """
    load_time = {tuple(group) for group in import_circles(import_graph(root, frozenset({LOAD})))}
    return [' <-> '.join(group)
            for group in import_circles(import_graph(root, frozenset({LOAD, CALL})))
            if tuple(group) not in load_time]


CHECKERS: Dict[str, Callable[[pathlib.Path], List[str]]] = {
    'imports point down': check_imports_point_down,
    'no ROS below nodes': check_no_ros_below_nodes,
    'cia402 needs no bus': check_cia402_needs_no_bus,
    'kinematics third party': check_kinematics_third_party,
    'public names outside': check_outside_uses_public_names,
    'no import circles': check_no_import_circles,
    'no deferred import circles': check_no_deferred_import_circles,
}


def test_the_layer_table_points_down() -> None:
    """Every layer is in the table, and each may import only layers below it."""
    assert set(MAY_IMPORT) == set(LAYER_ORDER)
    for layer, allowed in MAY_IMPORT.items():
        below = set(LAYER_ORDER[:LAYER_ORDER.index(layer)])
        assert allowed <= below, f'{layer} may import {sorted(allowed - below)} above it'


def test_every_module_of_the_package_is_in_a_layer() -> None:
    """Each module below ppm_driver/ belongs to a layer of LAYER_ORDER."""
    modules = [module_name(path, REPO) for path in (REPO / PACKAGE).rglob('*.py')]
    outside = sorted(module for module in modules
                     if layer_of(module) and layer_of(module) not in MAY_IMPORT)
    assert not outside, outside


def test_imports_point_down() -> None:
    """No module imports a layer above it or beside it (MAY_IMPORT), functions' imports too."""
    offending = check_imports_point_down(REPO)
    assert not offending, '\n'.join(offending)


def test_no_ros_below_nodes() -> None:
    """Outside nodes/ no module imports rclpy, ppm_interfaces, *_msgs, *_srvs or rosidl."""
    offending = check_no_ros_below_nodes(REPO)
    assert not offending, '\n'.join(offending)


def test_cia402_needs_no_bus() -> None:
    """The CiA 402 profile imports neither python-can nor canopen."""
    offending = check_cia402_needs_no_bus(REPO)
    assert not offending, '\n'.join(offending)


def test_kinematics_imports_numpy_and_the_standard_library() -> None:
    """Kinematics imports numpy, yaml to read geometry files and matplotlib to draw maps."""
    offending = check_kinematics_third_party(REPO)
    assert not offending, '\n'.join(offending)


def test_tests_tools_and_benchmarks_import_public_names() -> None:
    """Nothing under test/, tools/ or bench/ imports an underscore name of the package."""
    offending = check_outside_uses_public_names(REPO)
    assert not offending, '\n'.join(offending)


def test_no_import_circles() -> None:
    """No modules of the package import each other in a circle when they are loaded."""
    offending = check_no_import_circles(REPO)
    assert not offending, '\n'.join(offending)


def test_no_import_circles_through_function_imports() -> None:
    """No import inside a function closes a circle (it would only hide one from load time)."""
    offending = check_no_deferred_import_circles(REPO)
    assert not offending, '\n'.join(offending)


#: For each checker, small trees (path -> source) of one violation each.
BAD_EXAMPLES: List[Tuple[str, Dict[str, str]]] = [
    ('imports point down', {
        'ppm_driver/servo/drive.py': 'from ppm_driver.motion import axes\n',
        'ppm_driver/motion/axes.py': '',
    }),
    ('imports point down', {
        'ppm_driver/fake_drives/drive.py': 'from ppm_driver.servo.system import DriveSystem\n',
    }),
    ('imports point down', {
        'ppm_driver/cell/hub.py': 'def convert():\n    from ..nodes import convert\n',
        'ppm_driver/nodes/convert.py': '',
    }),
    ('no ROS below nodes', {
        'ppm_driver/cell/hub.py': 'def publish():\n    import std_msgs.msg\n',
    }),
    ('no ROS below nodes', {
        'ppm_driver/motion/streamer.py': 'from rclpy.node import Node\n',
    }),
    ('cia402 needs no bus', {
        'ppm_driver/cia402/emcy.py': 'from canopen.emcy import EmcyError\n',
    }),
    ('kinematics third party', {
        'ppm_driver/kinematics/solvers.py': 'import numpy\nimport ruckig\n',
    }),
    ('kinematics third party', {
        'ppm_driver/kinematics/solvers.py': 'import yaml\n',
    }),
    ('public names outside', {
        'test/nodes/test_runner.py': 'from ppm_driver.nodes.runtime.runner import _Runner\n',
    }),
    ('public names outside', {
        'tools/gen.py': 'import ppm_driver.nodes._params\n',
    }),
    ('no import circles', {
        'ppm_driver/kinematics/geometry.py': 'from . import solvers\n',
        'ppm_driver/kinematics/solvers.py': 'from .geometry import Geometry\n',
    }),
    ('no deferred import circles', {
        'ppm_driver/kinematics/geometry.py': 'def load():\n    from . import geometry_file\n',
        'ppm_driver/kinematics/geometry_file.py': 'from .geometry import Geometry\n',
    }),
]


def fake_tree(root: pathlib.Path, files: Dict[str, str]) -> pathlib.Path:
    """Write a small source tree (path -> text, packages get an ``__init__.py``) below root."""
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for directory in [root / PACKAGE] + list((root / PACKAGE).rglob('*')):
        if directory.is_dir() and not (directory / '__init__.py').exists():
            (directory / '__init__.py').write_text('')
    return root


@pytest.mark.parametrize('rule, files', BAD_EXAMPLES,
                         ids=[f'{rule}-{index}' for index, (rule, _) in enumerate(BAD_EXAMPLES)])
def test_each_checker_catches_a_bad_example(rule: str, files: Dict[str, str],
                                            tmp_path: pathlib.Path) -> None:
    """Each checker reports its bad example, and passes the same tree without the imports."""
    assert CHECKERS[rule](fake_tree(tmp_path / 'bad', files)), f'{rule}: the bad example passed'
    emptied = {path: '' for path in files}
    assert CHECKERS[rule](fake_tree(tmp_path / 'good', emptied)) == []


def test_every_checker_has_a_bad_example() -> None:
    """No checker goes without an example it must reject."""
    assert {rule for rule, _ in BAD_EXAMPLES} == set(CHECKERS)


def test_type_checking_imports_make_no_circle(tmp_path: pathlib.Path) -> None:
    """A circle closed only under ``if TYPE_CHECKING:`` is none, at load time or later."""
    root = fake_tree(tmp_path, {
        'ppm_driver/kinematics/geometry.py': 'from . import solvers\n',
        'ppm_driver/kinematics/solvers.py': (
            'from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
            '    from .geometry import Geometry\n'),
    })
    assert check_no_import_circles(root) == []
    assert check_no_deferred_import_circles(root) == []
