"""``ppm-fake-drive``: fake CiA 402 drives in their own process (e.g. on vcan0).

Example::

    ppm-fake-drive --interface socketcan --channel vcan0 --node-id 1 --node-id 2 --node-id 3

``--profile NAME`` chooses how strictly the drives behave (default ``strict``; see
:mod:`ppm_driver.fake_drives.profiles`, ``--list-profiles`` prints them).

``--drive-file PATH`` builds the drives from a vendor's EDS/DCF file: its objects, access,
limits, PDOs, supported modes and velocity unit (0x60A9), the profile's behaviour otherwise
(:mod:`ppm_driver.fake_drives.drive_file`).  Units the file does not state come from the
vendor's manual: ``--velocity-unit-counts`` (counts/s in one velocity unit, e.g. 0.1),
``--acceleration-unit-counts`` (counts/s^2 in one acceleration unit, e.g. 10) and
``--counts-per-revolution`` (for revolution-based units such as rpm).

It prints one ready line, ``ppm-fake-drive ready: nodes 1,2,3 on socketcan/vcan0``, then runs
until SIGTERM or SIGINT (or ``--duration``) and prints ``ppm-fake-drive stopped``.

Fault injection into the running process:

* ``--fault-at SECONDS:KIND:NODE[:KEY=VALUE,...]`` (repeatable): inject KIND (a
  :class:`~ppm_driver.fake_drives.FaultKind` value such as ``emcy_fault``, ``emcy_warning``,
  ``following_error``, ``heartbeat_stop``, ``refuse_enable``, ``local_control``,
  ``slow_boot``, ``silent``, ``bus_error``) into NODE that many seconds after start; keys:
  ``code`` (EMCY code, e.g. ``0x2310``), ``amount`` (counts), ``delay`` / ``duration``
  (seconds).
* ``--stdin-control``: read commands from stdin, one per line, answered with one JSON line:
  ``fault KIND NODE [KEY=VALUE ...]``, ``clear KIND NODE``, ``status``, ``positions``,
  ``quit``; a command may start with ``#N`` (a number the reply carries as ``"id"``).  The
  process ends when its stdin closes (``quit``, or the parent gone, even killed):
  :class:`~ppm_driver.fake_drives.process.FakeDriveProcess` runs it that way.

``--stroke LOW:HIGH`` sets the mechanical end stops [counts] of every slider.
"""

import argparse
import dataclasses
import json
import os
import signal
import sys
import threading
from typing import Dict, List, Optional, Sequence, Tuple

from ppm_driver.fake_drives.drive_set import FakeDriveSet
from ppm_driver.fake_drives.errors import FakeDriveError
from ppm_driver.fake_drives.model import DEFAULT_STROKE_COUNTS
from ppm_driver.fake_drives.faults import FaultKind
from ppm_driver.fake_drives.profiles import DEFAULT_PROFILE, DriveProfile, PROFILES

_INT_KEYS = ('code', 'amount')
_FLOAT_KEYS = ('delay', 'duration')


def parse_fault_options(text: str) -> Dict[str, object]:
    """Parse ``code=0x2310,duration=0.5`` (comma or space separated) into keyword arguments."""
    options: Dict[str, object] = {}
    for item in text.replace(',', ' ').split():
        key, sep, value = item.partition('=')
        if not sep:
            raise ValueError(f'fault option {item!r} is not KEY=VALUE')
        if key in _INT_KEYS:
            options[key] = int(value, 0)
        elif key in _FLOAT_KEYS:
            options[key] = float(value)
        else:
            raise ValueError(f'unknown fault option {key!r} (known: '
                             f'{", ".join(_INT_KEYS + _FLOAT_KEYS)})')
    return options


def parse_fault_at(text: str) -> Tuple[float, FaultKind, int, Dict[str, object]]:
    """Parse ``SECONDS:KIND:NODE[:OPTIONS]`` of ``--fault-at``."""
    parts = text.split(':', 3)
    if len(parts) < 3:
        raise argparse.ArgumentTypeError(f'{text!r}: expected SECONDS:KIND:NODE[:KEY=VALUE]')
    try:
        return (float(parts[0]), FaultKind(parts[1]), int(parts[2]),
                parse_fault_options(parts[3]) if len(parts) > 3 else {})
    except ValueError as exc:
        kinds = ', '.join(kind.value for kind in FaultKind)
        raise argparse.ArgumentTypeError(f'{text!r}: {exc} (kinds: {kinds})') from exc


def parse_node_value(text: str) -> Tuple[int, float]:
    """Parse ``NODE:VALUE``."""
    node, sep, value = text.partition(':')
    try:
        if not sep:
            raise ValueError('missing ":"')
        return int(node), float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'{text!r}: expected NODE:VALUE ({exc})') from exc


def parse_stroke(text: str) -> Tuple[int, int]:
    """Parse ``LOW:HIGH`` [counts] of ``--stroke``."""
    low, sep, high = text.partition(':')
    try:
        if not sep:
            raise ValueError('missing ":"')
        stroke = int(low), int(high)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'{text!r}: expected LOW:HIGH counts ({exc})') from exc
    if stroke[0] >= stroke[1]:
        raise argparse.ArgumentTypeError(f'{text!r}: LOW must be below HIGH')
    return stroke


def positive_float(text: str) -> float:
    """Parse a number above zero."""
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not value > 0:
        raise argparse.ArgumentTypeError(f'{text!r}: expected a number above 0')
    return value


def profile_from_arguments(args: argparse.Namespace) -> DriveProfile:
    """Return the named profile with the units given on the command line."""
    units = {name: value for name, value in (
        ('velocity_unit_counts', args.velocity_unit_counts),
        ('acceleration_unit_counts', args.acceleration_unit_counts),
        ('counts_per_revolution', args.counts_per_revolution)) if value is not None}
    return dataclasses.replace(PROFILES[args.profile], **units)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``ppm-fake-drive``."""
    parser = argparse.ArgumentParser(prog='ppm-fake-drive', description='Fake CiA 402 slider '
                                     'drives (CANopen) for simulation and tests.')
    parser.add_argument('--interface', default='socketcan', help='python-can interface')
    parser.add_argument('--channel', default='vcan0', help='CAN channel')
    parser.add_argument('--node-id', type=int, action='append',
                        help='node ID of a drive (repeat for several drives)')
    parser.add_argument('--profile', choices=sorted(PROFILES), default=DEFAULT_PROFILE,
                        help=f'how strictly the drives behave (default {DEFAULT_PROFILE})')
    parser.add_argument('--list-profiles', action='store_true',
                        help='print the drive profiles and exit')
    parser.add_argument('--drive-file', default=None, metavar='PATH',
                        help='build the drives from a vendor\'s EDS/DCF file')
    parser.add_argument('--velocity-unit-counts', type=positive_float, default=None,
                        metavar='COUNTS_PER_S', help='counts/s in one velocity unit of the '
                        'drives (default 1; rpm where the file says so)')
    parser.add_argument('--acceleration-unit-counts', type=positive_float, default=None,
                        metavar='COUNTS_PER_S2', help='counts/s^2 in one acceleration unit')
    parser.add_argument('--counts-per-revolution', type=int, default=None, metavar='COUNTS',
                        help='encoder counts per motor revolution (revolution-based units)')
    parser.add_argument('--boot-delay', type=parse_node_value, action='append', default=[],
                        metavar='NODE:SECONDS', help='boot-up message this late')
    parser.add_argument('--initial-position', type=parse_node_value, action='append',
                        default=[], metavar='NODE:COUNTS', help='physical start position')
    parser.add_argument('--stroke', type=parse_stroke, default=DEFAULT_STROKE_COUNTS,
                        metavar='LOW:HIGH', help='mechanical end stops [counts] (default '
                        f'{DEFAULT_STROKE_COUNTS[0]}:{DEFAULT_STROKE_COUNTS[1]})')
    parser.add_argument('--fault-at', type=parse_fault_at, action='append', default=[],
                        metavar='SECONDS:KIND:NODE[:KEY=VALUE,...]', help='inject a fault')
    parser.add_argument('--stdin-control', action='store_true',
                        help='read fault/clear/status/quit commands from stdin')
    parser.add_argument('--priority', type=int, default=0, choices=range(0, 100),
                        metavar='0..99', help='SCHED_FIFO priority of the drives\' threads '
                        '(0: the normal scheduler; needs CAP_SYS_NICE, else a warning)')
    parser.add_argument('--duration', type=float, default=None,
                        help='exit after this many seconds (default: run until signalled)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``ppm-fake-drive``; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list_profiles:
        for name, profile in PROFILES.items():
            print(f'{name:16} {profile.summary}')
        return 0
    if not args.node_id:
        parser.error('--node-id is required')
    for node_id in args.node_id:
        if not 1 <= node_id <= 127:
            print(f'ppm-fake-drive: node ID {node_id} outside 1..127', file=sys.stderr)
            return 2
    if args.priority:
        try:   # before any thread starts: they inherit it (the firmware of a drive is real time)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
        except (AttributeError, OSError) as exc:
            print(f'ppm-fake-drive: warning: no SCHED_FIFO priority {args.priority} ({exc}); '
                  f'normal scheduler', file=sys.stderr)
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda *_: stop.set())
    try:
        fakes = FakeDriveSet(
            args.channel, args.node_id, interface=args.interface,
            boot_delays={node: value for node, value in args.boot_delay},
            initial_positions={node: round(value) for node, value in args.initial_position},
            stroke=args.stroke, profile=profile_from_arguments(args),
            drive_file=args.drive_file)
    except FakeDriveError as exc:
        print(f'ppm-fake-drive: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    try:
        for at, kind, node_id, options in args.fault_at:
            fakes.schedule_fault(at, node_id, kind, **options)
        print(f'ppm-fake-drive ready: nodes {",".join(map(str, args.node_id))} on '
              f'{args.interface}/{args.channel}, profile {fakes.profile.name}', flush=True)
        if args.stdin_control:
            threading.Thread(target=_control_loop, args=(fakes, stop), daemon=True).start()
        stop.wait(args.duration)
    except FakeDriveError as exc:
        print(f'ppm-fake-drive: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    finally:
        fakes.close()
    print('ppm-fake-drive stopped', flush=True)
    return 0


def _control_loop(fakes: FakeDriveSet, stop: threading.Event) -> None:
    for line in sys.stdin:
        words = line.split()
        number = None
        if words and words[0].startswith('#') and words[0][1:].isdigit():
            number, words = int(words[0][1:]), words[1:]
        if not words:
            continue
        reply = handle_command(fakes, words)
        if number is not None:
            reply['id'] = number
        print(json.dumps(reply), flush=True)
        if words[0] == 'quit':
            break
    stop.set()                         # quit, or stdin closed: the parent is gone


def handle_command(fakes: FakeDriveSet, words: List[str]) -> Dict[str, object]:
    """Execute one control command; return the JSON-able reply (``ok`` true or false)."""
    command = words[0]
    try:
        if command in ('fault', 'clear') and len(words) >= 3:
            kind, node_id = FaultKind(words[1]), int(words[2])
            if node_id not in fakes.drives:
                raise ValueError(f'no fake drive with node ID {node_id}')
            if command == 'fault':
                fakes.inject_fault(node_id, kind, **parse_fault_options(' '.join(words[3:])))
            else:
                fakes[node_id].clear_fault(kind)
            return {'ok': True, 'command': command, 'kind': kind.value, 'node': node_id}
        if command == 'status':
            drives = {str(drive.node_id): {
                'state': drive.state.value, 'nmt': drive.nmt_state, 'position': drive.position,
                'online': drive.online, 'error_code': drive.error_code,
                'statusword': drive.statusword, 'mode': drive.mode_display,
                'controlword': drive.controlword} for drive in fakes}
            return {'ok': True, 'command': 'status', 'profile': fakes.profile.name,
                    'counts_per_velocity_unit': fakes.profile.counts_per_velocity_unit,
                    'counts_per_acceleration_unit': fakes.profile.counts_per_acceleration_unit,
                    'drives': drives}
        if command == 'positions':
            return {'ok': True, 'command': 'positions',
                    'positions': {str(drive.node_id): drive.position for drive in fakes}}
        if command == 'quit':
            return {'ok': True, 'command': 'quit'}
        raise ValueError('expected: fault KIND NODE [KEY=VALUE ...] | clear KIND NODE | '
                         'status | positions | quit')
    except (ValueError, KeyError) as exc:
        return {'ok': False, 'command': command, 'error': str(exc)}


if __name__ == '__main__':
    sys.exit(main())
