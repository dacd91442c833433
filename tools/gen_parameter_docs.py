"""Write docs/parameters.md from the parameters the nodes declare (ppm_driver.nodes.params).

::

    .venv/bin/python tools/gen_parameter_docs.py           # rewrite docs/parameters.md
    .venv/bin/python tools/gen_parameter_docs.py --check   # exit 1 when the page is stale

Everything above :data:`MARKER` in the page is hand-written and kept; everything below it is
generated: one table per node (name, type, unit, default, range, read-only, the value in the
shipped config/ppm_driver.yaml, description). The unit is the ``[unit]`` the description
states (``[m/s]``, ``[Hz]``; several for a mixed array, ``-`` for none). Defaults whose source
is a file are those of the shipped files: motion limits from config/motion.yaml, named poses
from the default geometry.
"""

import argparse
import pathlib
import re
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import yaml

REPO = pathlib.Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:       # run as a script from anywhere: the source tree's package
    sys.path.insert(0, str(REPO))

from ppm_driver import kinematics  # noqa: E402
from ppm_driver.nodes.params.catalog import parameters_by_node  # noqa: E402
from ppm_driver.nodes.params.spec import GEOMETRY, PARAMETER_FILE, ParamSpec  # noqa: E402

PAGE = REPO / 'docs' / 'parameters.md'
COMMAND = '.venv/bin/python tools/gen_parameter_docs.py'
MARKER = ('<!-- Generated below this line by tools/gen_parameter_docs.py from the nodes\' '
          'ParamSpec declarations; do not edit by hand. -->')
#: A unit as descriptions write it: ``[m]``, ``[m/s^2]``, ``[bit/s]``, ``[Hz]``, ``[1]``.
UNIT = re.compile(r'\[([A-Za-z0-9/^*%]+)\]')
DEFAULT_INTRO = '# Parameters\n\n'
COLUMNS = ('parameter', 'type', 'unit', 'default', 'range', 'read-only', PARAMETER_FILE,
           'description')


class StalePageError(Exception):
    """The page has no marker below which to generate the tables."""


def node_parameters() -> Dict[str, Tuple[ParamSpec, ...]]:
    """Return every node's declared parameters, by node name, in declaration order.

    The named poses are those of the default geometry.
    """
    return parameters_by_node(kinematics.load_geometry(GEOMETRY.default))


def parameter_file_values(path: pathlib.Path) -> Dict[str, Any]:
    """Return the values a ROS 2 parameter file sets for every node (``/**``), flattened."""
    document = yaml.safe_load(path.read_text(encoding='utf-8'))
    values: Dict[str, Any] = {}

    def flatten(mapping: Dict[str, Any], prefix: str) -> None:
        for key, value in mapping.items():
            if isinstance(value, dict):
                flatten(value, f'{prefix}{key}.')
            else:
                values[f'{prefix}{key}'] = value

    flatten(document['/**']['ros__parameters'], '')
    return values


def type_name(spec: ParamSpec) -> str:
    """Return the ROS type as ``ros2 param describe`` names it; arrays with their length."""
    element = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}[spec.element_type]
    if spec.is_array:
        return f'{element}[{spec.length or ""}]'
    return element


def unit(spec: ParamSpec) -> str:
    """Return the units the description states in brackets, ``-`` for none."""
    return ', '.join(UNIT.findall(spec.description)) or '-'


def format_value(value: Any) -> str:
    """Return a value as YAML writes it (``true``, ``''``, ``[0.45, 0.45, 0.45]``)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(element) for element in value) + ']'
    if isinstance(value, float):     # 12 significant digits: 0.7, not 0.7000000000000001
        return repr(float(f'{value:.12g}'))
    if value == '':
        return "''"
    return str(value)


def value_range(spec: ParamSpec) -> str:
    """Return the constraints the descriptor states (range, length, choices), ``-`` for none."""
    return spec.descriptor().additional_constraints or '-'


def cell(text: str) -> str:
    """Return ``text`` safe inside a Markdown table cell."""
    return text.replace('|', '\\|').replace('\n', ' ')


def render_tables(nodes: Dict[str, Sequence[ParamSpec]],
                  shipped: Dict[str, Any]) -> str:
    """Return the generated part of the page: one table per node."""
    lines: List[str] = []
    for node, specs in nodes.items():
        lines += ['', f'## {node}', '', '| ' + ' | '.join(COLUMNS) + ' |',
                  '|' + '---|' * len(COLUMNS)]
        for spec in specs:
            in_file = format_value(shipped[spec.name]) if spec.name in shipped else '-'
            row = (f'`{spec.name}`', type_name(spec), unit(spec),
                   f'`{format_value(spec.default)}`', value_range(spec),
                   'yes' if spec.read_only else 'no', in_file, spec.description)
            lines.append('| ' + ' | '.join(cell(text) for text in row) + ' |')
    return '\n'.join(lines) + '\n'


def render(page_text: Optional[str]) -> str:
    """Return the whole page: the hand-written part of ``page_text``, then the tables."""
    if page_text is None:
        intro = DEFAULT_INTRO
    elif MARKER in page_text:
        intro = page_text.split(MARKER)[0]
    else:
        raise StalePageError(f'{PAGE} has no line {MARKER!r} to generate below')
    shipped = parameter_file_values(REPO / 'config' / PARAMETER_FILE)
    return intro + MARKER + '\n' + render_tables(node_parameters(), shipped)


def main(argv: Optional[List[str]] = None) -> int:
    """Write the page, or with ``--check`` compare it; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='do not write; exit 1 when the page differs from the code')
    args = parser.parse_args(argv)
    current = PAGE.read_text(encoding='utf-8') if PAGE.is_file() else None
    try:
        wanted = render(current)
    except StalePageError as error:
        print(f'error: {error}', file=sys.stderr)
        return 1
    if args.check:
        if wanted != current:
            print(f'{PAGE} is stale: run `{COMMAND}`', file=sys.stderr)
            return 1
        return 0
    if wanted != current:
        PAGE.write_text(wanted, encoding='utf-8')
        print(f'wrote {PAGE}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
