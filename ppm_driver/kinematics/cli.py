"""Command-line tool ``ppm-kinematics``: IK, FK, workspace map and the sorting-cell check.

Usage::

    ppm-kinematics ik --geometry NAME|PATH [--units m|mm] --y Y --z Z --beta B [--all] [--json]
    ppm-kinematics fk --geometry NAME|PATH [--units m|mm] --y1 A --y2 B --y3 C [--all] [--json]
    ppm-kinematics ik|fk ... --batch FILE     (CSV with header y,z,beta or y1,y2,y3; '-' = stdin)
    ppm-kinematics workspace --geometry NAME [--beta B [B ...]] --out FILE.png [--units m|mm]
    ppm-kinematics sorting-check [--geometry NAME [--geometry NAME ...]] [--json]

Lengths are metres, or millimetres with ``--units mm`` (input and output); angles radians.
``--json`` prints one JSON object per line. Without ``--all`` only the configured mode is shown,
and ``ik`` answers only poses that the configured assembly mode gives back from the joints
(solve_inverse_checked). ``workspace`` draws beta = -45, 0 and +45 deg unless told otherwise;
``sorting-check`` reports sorting_cell and sorting_cell_as_printed unless told otherwise.

Exit status: 0 success; 1 a single pose (or joint vector) has no real solution in the
configured modes (reason on stderr); 2 bad arguments, values (also coordinates far outside the
mechanism), CSV or geometry file.
"""

import argparse
import csv
import io
import json
import math
import sys
from typing import Dict, List, Optional, Sequence

from ppm_driver.kinematics.errors import KinematicsError, UnreachableError
from ppm_driver.kinematics.geometry import Geometry
from ppm_driver.kinematics.geometry_file import load_geometry
from ppm_driver.kinematics.solvers import (solve_forward, solve_forward_all, solve_inverse_all,
                                           solve_inverse_checked)
from ppm_driver.kinematics.types import Joints, Pose

PROG = 'ppm-kinematics'
EXIT_OK, EXIT_UNREACHABLE, EXIT_USAGE = 0, 1, 2
UNIT_SCALE = {'m': 1.0, 'mm': 1e-3}     # metres per unit
IK_COLUMNS = ('y', 'z', 'beta')
FK_COLUMNS = ('y1', 'y2', 'y3')
ANGLES = frozenset({'beta'})
#: [rad] default tilts of the workspace map: the paper's task, -45, 0 and +45 deg.
WORKSPACE_BETAS = (-math.pi / 4, 0.0, math.pi / 4)


class UsageError(Exception):
    """A bad value in a batch file or an inconsistent flag combination (exit status 2)."""


def finite_float(text: str) -> float:
    """Parse a finite float for argparse (NaN, inf and text are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be finite, got {text!r}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ppm-kinematics."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def common(sub: argparse.ArgumentParser) -> None:
        sub.add_argument('--geometry', required=True,
                         help="shipped geometry name ('paper_example', 'sorting_cell', "
                              "'sorting_cell_as_printed') or path to a geometry YAML file")

    def units(sub: argparse.ArgumentParser) -> None:
        sub.add_argument('--units', choices=tuple(UNIT_SCALE), default='m',
                         help='length unit of inputs and outputs (default: m)')

    ik = commands.add_parser('ik', help='inverse kinematics, Eqs. (14)-(17)')
    fk = commands.add_parser('fk', help='direct kinematics, Eqs. (9)-(12)')
    for sub, columns, what in ((ik, IK_COLUMNS, 'pose'), (fk, FK_COLUMNS, 'joint vector')):
        common(sub)
        units(sub)
        for name in columns:
            unit = 'rad' if name in ANGLES else 'length unit'
            sub.add_argument(f'--{name}', type=finite_float, help=f'{name} [{unit}]')
        sub.add_argument('--batch', metavar='FILE',
                         help=f"CSV file with header {','.join(columns)} ('-' = stdin), "
                              f'one {what} per row, instead of the single-value flags')
        sub.add_argument('--all', action='store_true', help='show all 8 modes')
        sub.add_argument('--json', action='store_true', help='one JSON object per line')

    workspace = commands.add_parser('workspace', help='PNG map of the usable (y, z) region')
    common(workspace)
    units(workspace)
    workspace.add_argument('--beta', type=finite_float, nargs='+', default=WORKSPACE_BETAS,
                           help='platform tilt(s) [rad], one map panel each (default: -45, '
                                '0 and +45 deg)')
    workspace.add_argument('--out', required=True, help='output PNG file')
    workspace.add_argument('--resolution', type=int, default=200,
                           help='grid points per axis (10..2000, default 200)')

    sorting = commands.add_parser('sorting-check',
                                  help="Section 6's sorting task: +/-45 deg singularity-free?")
    sorting.add_argument('--geometry', action='append',
                         help='geometry name or YAML path; repeat for several (default: '
                              'sorting_cell and sorting_cell_as_printed)')
    sorting.add_argument('--json', action='store_true',
                         help='print each report as one JSON object per line')
    return parser


# ---------------------------------------------------------------------------------------------
# Formatting
# ---------------------------------------------------------------------------------------------

def _to_unit(name: str, value: float, unit: str) -> float:
    return value if name in ANGLES else value / UNIT_SCALE[unit]


def _from_unit(name: str, value: float, unit: str) -> float:
    return value if name in ANGLES else value * UNIT_SCALE[unit]


def _values(obj, names: Sequence[str], unit: str) -> Dict[str, float]:
    return {name: _to_unit(name, getattr(obj, name), unit) for name in names}


def _mode_label(mode) -> str:
    return '(' + ', '.join(f'{value:+d}' for value in mode.as_dict().values()) + ')'


class _Entry:
    """A solution to print: mode, result (Joints or Pose, None when not real) and real flag."""

    def __init__(self, mode, result, real: bool = True) -> None:
        self.mode = mode
        self.result = result
        self.real = real


def _entries(geometry: Geometry, command: str, value, show_all: bool) -> List[_Entry]:
    """Return the solutions to show; UnreachableError when the configured mode has none."""
    if command == 'ik':
        if show_all:
            return [_Entry(s.mode, s.joints, s.real) for s in solve_inverse_all(geometry, value)]
        return [_Entry(geometry.working_mode, solve_inverse_checked(geometry, value))]
    if show_all:
        return [_Entry(s.mode, s.pose, s.real) for s in solve_forward_all(geometry, value)]
    return [_Entry(geometry.assembly_mode, solve_forward(geometry, value))]


def _json_line(command: str, inputs: Dict[str, float], entries: Optional[List[_Entry]],
               unit: str, error: Optional[str] = None) -> str:
    record: Dict[str, object] = {'input': inputs}
    if error is not None:
        record['error'] = error
    else:
        names = FK_COLUMNS if command == 'ik' else IK_COLUMNS
        key = 'joints' if command == 'ik' else 'pose'
        record['solutions'] = [
            {'mode': entry.mode.as_dict(),
             key: (_values(entry.result, names, unit) if entry.real
                   else {name: None for name in names}),
             'real': bool(entry.real)}
            for entry in entries]
    return json.dumps(record, allow_nan=False)


def _table_header(command: str, unit: str, show_all: bool, geometry: Geometry) -> str:
    inputs = IK_COLUMNS if command == 'ik' else FK_COLUMNS
    outputs = FK_COLUMNS if command == 'ik' else IK_COLUMNS
    mode_names = 'u,w,v' if command == 'ik' else 'm,n,q'
    head = ' '.join(f'{_heading(name, unit):>12s}' for name in inputs)
    tail = ' '.join(f'{_heading(name, unit):>12s}' for name in outputs)
    configured = geometry.working_mode if command == 'ik' else geometry.assembly_mode
    note = '' if show_all else f'  (configured mode {_mode_label(configured)})'
    return f'{head} | {"mode (" + mode_names + ")":>14s} {"real":>5s} {tail}{note}'


def _heading(name: str, unit: str) -> str:
    return f'{name} [{"rad" if name in ANGLES else unit}]'


def _table_rows(command: str, inputs: Dict[str, float], entries: Optional[List[_Entry]],
                unit: str, error: Optional[str] = None) -> List[str]:
    head = ' '.join(f'{value:12.6f}' for value in inputs.values())
    if error is not None:
        return [f'{head} | error: {error}']
    names = FK_COLUMNS if command == 'ik' else IK_COLUMNS
    rows = []
    for index, entry in enumerate(entries):
        prefix = head if index == 0 else ' ' * len(head)
        if entry.real:
            values = ' '.join(f'{v:12.6f}' for v in _values(entry.result, names, unit).values())
        else:
            values = ' '.join(f'{"-":>12s}' for _ in names)
        rows.append(f'{prefix} | {_mode_label(entry.mode):>14s} '
                    f'{"yes" if entry.real else "no":>5s} {values}')
    return rows


# ---------------------------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------------------------

def _read_batch(path: str, columns: Sequence[str]) -> List[Dict[str, float]]:
    """Read and validate the whole CSV before anything is computed or printed."""
    try:
        if path == '-':
            text = sys.stdin.read()
        else:
            with open(path, newline='', encoding='utf-8') as stream:
                text = stream.read()
    except (OSError, UnicodeDecodeError) as error:
        raise UsageError(f'cannot read batch file {path}: {error}') from None
    reader = csv.DictReader(io.StringIO(text))
    fields = [name.strip() for name in (reader.fieldnames or [])]
    if sorted(fields) != sorted(columns):
        raise UsageError(f'{path}: header must be {",".join(columns)}, got '
                         f'{",".join(fields) or "(empty file)"}')
    reader.fieldnames = fields
    rows = []
    for record in reader:
        if None in record:
            raise UsageError(f'{path}: line {reader.line_num}: too many columns')
        if all((value or '').strip() == '' for value in record.values()):
            continue
        row = {}
        for name in columns:
            try:
                row[name] = finite_float((record.get(name) or '').strip())
            except argparse.ArgumentTypeError as error:
                raise UsageError(
                    f'{path}: line {reader.line_num}: column {name}: {error}') from None
        rows.append(row)
    return rows


def _solve_command(args: argparse.Namespace, geometry: Geometry) -> int:
    command = args.command
    columns = IK_COLUMNS if command == 'ik' else FK_COLUMNS
    given = [name for name in columns if getattr(args, name) is not None]
    if args.batch is not None:
        if given:
            raise UsageError(f'--batch cannot be combined with --{", --".join(given)}')
        rows = _read_batch(args.batch, columns)
    else:
        missing = [f'--{name}' for name in columns if getattr(args, name) is None]
        if missing:
            raise UsageError(f'missing {", ".join(missing)} (or use --batch FILE)')
        rows = [{name: getattr(args, name) for name in columns}]
    make = Pose if command == 'ik' else Joints
    outputs = []
    for row in rows:
        value = make(*(_from_unit(name, row[name], args.units) for name in columns))
        try:
            entries = _entries(geometry, command, value, args.all)
            error = None
        except UnreachableError as failure:
            if args.batch is None:
                print(f'{PROG}: {failure}', file=sys.stderr)
                return EXIT_UNREACHABLE
            entries, error = None, str(failure)
        outputs.append((row, entries, error))
    if not args.json:
        print(_table_header(command, args.units, args.all, geometry))
    for row, entries, error in outputs:
        if args.json:
            print(_json_line(command, row, entries, args.units, error))
        else:
            print('\n'.join(_table_rows(command, row, entries, args.units, error)))
    return EXIT_OK


def _workspace_command(args: argparse.Namespace, geometry: Geometry) -> int:
    from ppm_driver.kinematics.workspace import render_workspace_map
    slices = render_workspace_map(geometry, args.beta, args.out, units=args.units,
                                  resolution=args.resolution)
    for piece in slices:
        print(f'beta = {piece.beta:+.6g} rad: {100 * piece.usable_fraction:.1f}% of the '
              'grid usable')
    print(f'wrote {args.out}')
    return EXIT_OK


def _sorting_command(args: argparse.Namespace) -> int:
    from ppm_driver.kinematics.sorting_check import (format_report, run_sorting_check,
                                                     SORTING_GEOMETRIES)
    geometries = [load_geometry(name) for name in args.geometry or SORTING_GEOMETRIES]
    reports = [run_sorting_check(geometry) for geometry in geometries]
    if args.json:
        print('\n'.join(json.dumps(report, allow_nan=False) for report in reports))
    else:
        print('\n\n'.join(format_report(report) for report in reports))
    return EXIT_OK


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ppm-kinematics with ``argv`` (default: sys.argv[1:]); return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:       # argparse already printed the usage message
        return int(stop.code or 0)
    try:
        if args.command == 'sorting-check':
            return _sorting_command(args)
        geometry = load_geometry(args.geometry)
        if args.command in ('ik', 'fk'):
            return _solve_command(args, geometry)
        return _workspace_command(args, geometry)
    except (UsageError, KinematicsError, OSError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return EXIT_USAGE


if __name__ == '__main__':
    sys.exit(main())
